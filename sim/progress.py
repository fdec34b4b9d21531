"""Progress bars for long runs (a landing, a campaign of them), on stderr, with the time left.

The bars are tqdm's: on standard error, shown only when it is a terminal (``disable=None``),
so a log file, a pipe or a test's captured output gets none of them. While a bar is shown,
`progress` routes the ``logging`` handlers that write to a console through the bar
(``tqdm.contrib.logging.logging_redirect_tqdm``): a log message is printed above the bar, not
across it.

::

    with progress(total=len(cases), desc="fault runs", unit="run") as bar:
        for case in cases:
            run(case)
            bar.update(1)
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

__all__ = ["progress"]


@contextlib.contextmanager
def progress(
    *, total: float, desc: str, unit: str = "it", enabled: bool | None = None
) -> Iterator[Any]:
    """A tqdm bar on stderr for ``total`` units of work, logging kept apart from it.

    Parameters
    ----------
    total : float
        Units of work in all (runs, or simulated seconds).
    desc : str
        Label in front of the bar.
    unit : str
        Name of one unit (``"run"``, ``"s"``).
    enabled : bool or None
        ``None`` (default): shown only when stderr is a terminal; ``False``: never shown
        (the bar's ``update`` still works and costs almost nothing).

    Yields
    ------
    tqdm.tqdm
        The bar: ``update(n)``, ``set_postfix_str(text)``.
    """
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    disable = None if enabled is None else not enabled
    bar = tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=disable,
        leave=False,
        dynamic_ncols=True,
    )
    try:
        if bar.disable:
            yield bar
        else:
            with logging_redirect_tqdm(tqdm_class=tqdm):
                yield bar
    finally:
        bar.close()
