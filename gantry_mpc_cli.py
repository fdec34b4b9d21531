"""The ``gantry-mpc`` command line: the simulator's, the gateway's and the benchmarks' subcommands.

``gantry-mpc stability|simulate|scenarios|operation ...`` (`sim.cli`), ``gantry-mpc serve ...``
(`gateway.cli`; it needs the ``opcua`` extra only when it runs) and ``gantry-mpc bench NAME
...`` (``benchmarks.NAME.main``, the same as ``python -m benchmarks.NAME``, from any folder).
Each package builds its own subcommands; this module only composes them. The exit codes are
`sim.cli.EXIT_CODES`.

It is a top-level module, not a module of one of the packages, because the command line sits
above all of them: imports flow ``gateway -> sim -> controller -> ship_model``, and the
composition has to import ``gateway`` and ``benchmarks``, which ``sim`` must not. A single
module is enough for a parser and a ``main``; a package would hold nothing else.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import inspect
import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from gateway.cli import add_serve_parser
from sim.cli import (
    EXIT_CODES,
    HelpFormatter,
    add_operation_parser,
    add_scenarios_parser,
    add_simulate_parser,
    add_stability_parser,
    run_command,
)

__all__ = ["BENCH_COMMANDS", "benchmark_names", "build_parser", "main", "version_text"]

#: Benchmarks that are also top-level subcommands (``gantry-mpc NAME ...`` is ``gantry-mpc bench
#: NAME ...``), each with its one-line help; registered when the module is installed.
BENCH_COMMANDS: dict[str, str] = {
    "sweep": "Monte-Carlo landings over a grid of controller settings (benchmarks.sweep)",
}

#: Modules of ``benchmarks`` that are helpers, not benchmarks.
_BENCH_HELPERS = frozenset({"common", "peers", "floor"})


def version_text() -> str:
    """``gantry-mpc X.Y.Z``, with the git commit when run from a checkout."""
    try:
        version = metadata.version("gantry-mpc")
    except metadata.PackageNotFoundError:
        version = "(not installed)"
    text = f"gantry-mpc {version}"
    root = Path(__file__).resolve().parent
    if (root / ".git").exists():  # a checkout (a folder, or a file for a worktree)
        try:
            out = subprocess.run(
                ["git", "describe", "--always", "--dirty", "--abbrev=12"],
                cwd=root,
                capture_output=True,
                text=True,
                timeout=5,
                check=True,
            )
            text += f" (git {out.stdout.strip()})"
        except (OSError, subprocess.SubprocessError):
            pass
    return text


class _VersionAction(argparse.Action):
    """``--version``: print `version_text` (run git only when asked) and exit."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_args: Any, **_kwargs: Any) -> None:
        print(version_text())
        parser.exit()


def benchmark_names() -> list[str]:
    """The benchmark modules of ``benchmarks`` (those with a ``main``), without importing them.

    Importing one caps the process's threads and pins it to two cores (`benchmarks.common`):
    only the benchmark that runs is imported.
    """
    spec = importlib.util.find_spec("benchmarks")
    if spec is None or not spec.submodule_search_locations:
        return []
    names = []
    for folder in spec.submodule_search_locations:
        for path in sorted(Path(folder).glob("*.py")):
            name = path.stem
            if name.startswith("_") or name in _BENCH_HELPERS:
                continue
            if "\ndef main(" in path.read_text(encoding="utf-8"):
                names.append(name)
    return sorted(set(names))


def _run_benchmark(name: str, argv: Sequence[str]) -> int:
    module = importlib.import_module(f"benchmarks.{name}")
    if "prog" in inspect.signature(module.main).parameters:  # its messages name the command
        prog = f"gantry-mpc {name}" if name in BENCH_COMMANDS else f"gantry-mpc bench {name}"
        rc = module.main(list(argv), prog=prog)
    else:
        rc = module.main(list(argv))
    return rc if isinstance(rc, int) else 0  # (a main may return its payload)


def _add_bench_parser(sub: Any, names: list[str]) -> None:
    p = sub.add_parser(
        "bench",
        help="run a benchmark (the same as python -m benchmarks.NAME)",
        description="Run one of the benchmarks, from any folder: gantry-mpc bench NAME [ARGS] "
        "is python -m benchmarks.NAME [ARGS]. Each writes its JSON (and Markdown tables) to "
        "the path of its --out, relative to the current folder. gantry-mpc bench NAME --help "
        "lists a benchmark's options.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument("name", choices=names, metavar="NAME", help=f"one of: {', '.join(names)}")
    p.add_argument(
        "args", nargs=argparse.REMAINDER, metavar="ARGS", help="the benchmark's own options"
    )
    p.set_defaults(func=lambda a: _run_benchmark(a.name, a.args))


def _add_bench_command(sub: Any, name: str, help_text: str) -> None:
    """List ``gantry-mpc NAME`` in the help; `main` runs it as ``gantry-mpc bench NAME``."""
    p = sub.add_parser(
        name,
        help=help_text,
        description=f"{help_text}; the same as gantry-mpc bench {name}.",
        formatter_class=HelpFormatter,
        add_help=False,
    )
    p.add_argument("args", nargs=argparse.REMAINDER, help="the benchmark's options")
    p.set_defaults(func=lambda a, n=name: _run_benchmark(n, a.args))


def _bench_alias(argv: list[str]) -> list[str]:
    """``argv`` with ``bench`` put before a `BENCH_COMMANDS` name given as the command (all
    the arguments after it, ``--help`` included, are the benchmark's)."""
    for i, arg in enumerate(argv):
        if not arg.startswith("-"):
            return [*argv[:i], "bench", *argv[i:]] if arg in BENCH_COMMANDS else argv
    return argv


def build_parser() -> argparse.ArgumentParser:
    """The ``gantry-mpc`` parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="gantry-mpc",
        description="Model-predictive hoist control for ship-to-shore container gantries: "
        "ship stability, closed-loop landing simulation, benchmarks and the PLC gateway. "
        "gantry-mpc COMMAND --help describes each command.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    parser.add_argument(
        "--version", action=_VersionAction, help="print the version (and git commit) and exit"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_stability_parser(sub)
    add_simulate_parser(sub)
    add_scenarios_parser(sub)
    add_operation_parser(sub)
    add_serve_parser(sub)
    names = benchmark_names()
    _add_bench_parser(sub, names)
    for name, help_text in BENCH_COMMANDS.items():
        if name in names:
            _add_bench_command(sub, name, help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gantry-mpc`` with ``argv`` (default: the process's); the exit code."""
    args = _bench_alias(list(sys.argv[1:] if argv is None else argv))
    return run_command(build_parser(), args)


if __name__ == "__main__":
    sys.exit(main())
