"""Shared scaffolding of the notebook generators ``tools/make_notebook_0N.py``.

Each generator holds only its cells, a list of ``(kind, source)`` pairs with ``kind`` either
``"md"`` (markdown) or ``"code"``, and calls `main` with them. This module turns the cells into an
unexecuted nbformat-4 notebook with stable cell ids (``cell-00``, ``cell-01``, ...; regenerating
gives a byte-identical file), validates it and writes it; CI executes the notebooks with nbmake.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

#: Where the notebooks live: ``<repo>/notebooks``.
NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"


def build(cells: Sequence[tuple[str, str]]) -> nbformat.NotebookNode:
    """The notebook object, cells in the given order.

    Parameters
    ----------
    cells
        ``(kind, source)`` pairs; ``kind == "md"`` gives a markdown cell, anything else a code
        cell.

    Returns
    -------
    nbformat.NotebookNode
        An unexecuted nbformat-4 notebook with a Python 3 kernelspec and cell ids
        ``cell-00``, ``cell-01``, ...
    """
    nb = new_notebook()
    nb.cells = [
        new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells
    ]
    for i, cell in enumerate(nb.cells):  # stable ids: regenerating gives the same file
        cell["id"] = f"cell-{i:02d}"
    nb.metadata["kernelspec"] = {
        "display_name": "Python 3",
        "language": "python",
        "name": "python3",
    }
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main(
    cells: Sequence[tuple[str, str]],
    filename: str,
    doc: str | None,
    argv: list[str] | None = None,
) -> None:
    """The command line of a generator: ``[--out PATH]``, then build, validate and write.

    Parameters
    ----------
    cells
        The generator's ``(kind, source)`` pairs (see `build`).
    filename
        The notebook's file name under ``notebooks/``, the default of ``--out``.
    doc
        The generator's module docstring; its first line is the ``--help`` description
        (none if ``None``).
    argv
        The arguments (without the program name); ``None`` reads ``sys.argv``.
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0] if doc else None)
    parser.add_argument("--out", type=Path, default=NOTEBOOKS_DIR / filename)
    args = parser.parse_args(argv)
    nb = build(cells)
    nbformat.validate(nb)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, args.out)
