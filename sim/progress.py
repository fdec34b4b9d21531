"""Progress bars for long runs (a landing, a campaign of them), on stderr, with the time left.

The bars are tqdm's: on standard error, shown only when it is a terminal (``disable=None``),
so a log file, a pipe or a test's captured output gets none of them. While a bar is shown,
`progress` routes the ``logging`` handlers that write to a console through the bar
(``tqdm.contrib.logging.logging_redirect_tqdm``): a log message is printed above the bar, not
across it. Worker processes' log records come back to the parent through `WorkerLogs` and go
the same way.

::

    with progress(total=len(cases), desc="fault runs", unit="run") as bar:
        for case in cases:
            run(case)
            bar.update(1)
"""

from __future__ import annotations

import contextlib
import logging
import logging.handlers
import sys
from collections.abc import Iterator
from typing import Any

__all__ = ["WorkerLogs", "forward_worker_logs", "progress"]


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
    # Without a handler on the root logger, logging prints warnings through its last resort,
    # which the redirection cannot reach: a stderr handler like it stands in while the bar runs.
    stand_in = None
    if not bar.disable and not logging.root.handlers:
        stand_in = logging.StreamHandler(sys.stderr)
        stand_in.setLevel(logging.WARNING)
        logging.root.addHandler(stand_in)
    try:
        if bar.disable:
            yield bar
        else:
            with logging_redirect_tqdm(tqdm_class=tqdm):
                yield bar
    finally:
        bar.close()
        if stand_in is not None:
            logging.root.removeHandler(stand_in)


def forward_worker_logs(queue: Any) -> None:
    """A worker process's initializer: its log records go to ``queue`` (for `WorkerLogs`)."""
    root = logging.getLogger()
    root.handlers[:] = [logging.handlers.QueueHandler(queue)]
    root.setLevel(logging.INFO)


class WorkerLogs:
    """The log records of worker processes, handled by this process's loggers (so that a
    progress bar keeps them apart from itself).

    ::

        with WorkerLogs() as logs, ProcessPoolExecutor(
            initializer=forward_worker_logs, initargs=(logs.queue,)
        ) as pool:
            ...
    """

    def __init__(self) -> None:
        import multiprocessing

        self.queue: Any = multiprocessing.get_context().Queue()
        self._listener = logging.handlers.QueueListener(self.queue, _ToLogger())

    def __enter__(self) -> WorkerLogs:
        self._listener.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._listener.stop()


class _ToLogger(logging.Handler):
    """Hands a record to the logger of its name in this process."""

    def emit(self, record: logging.LogRecord) -> None:
        logger = logging.getLogger(record.name)
        if logger.isEnabledFor(record.levelno):
            logger.handle(record)
