"""The construction's Riccati equations and matrix exponentials, kept on their exact inputs.

A controller's construction solves the same equations more than once: the observer's filter and
the laser-drift monitor's reference filter are prepared from the same model, the primer
(``solver.prime_on_reset``, controller/README.md §5) is a second controller of the same config
and model, and a Monte-Carlo or a test builds many controllers of one ship. These are pure
functions of their inputs, so each result is kept, keyed on the inputs' shapes and bytes, and a
copy of it returned: the same bits as solving again (tested). At most `MAX_ENTRIES` results are
kept, the least recently used dropped first; a solve that raises is not kept. Never called in
a step.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = ["MAX_ENTRIES", "cache_info", "clear", "expm", "solve_discrete_are"]

#: Results kept (each a small matrix: a filter's or the QP's state dimension, at most 14).
MAX_ENTRIES = 512

_lock = threading.Lock()
_results: OrderedDict[tuple[Any, ...], NDArray[np.float64]] = OrderedDict()
_counts = {"hits": 0, "misses": 0}


def _key(name: str, *arrays: Any) -> tuple[Any, ...]:
    parts: list[Any] = [name]
    for a in arrays:
        if a is None:
            parts.append(None)
            continue
        arr = np.asarray(a)
        parts.append((arr.dtype.str, arr.shape, np.ascontiguousarray(arr).tobytes()))
    return tuple(parts)


def _kept(key: tuple[Any, ...], solve: Callable[[], Any]) -> NDArray[np.float64]:
    with _lock:
        hit = _results.get(key)
        if hit is not None:
            _results.move_to_end(key)
            _counts["hits"] += 1
            return hit.copy()
    value = np.array(solve())  # a solve that raises keeps nothing
    with _lock:
        _counts["misses"] += 1
        _results[key] = value.copy()
        while len(_results) > MAX_ENTRIES:
            _results.popitem(last=False)
    return value


def solve_discrete_are(a: Any, b: Any, q: Any, r: Any, s: Any = None) -> NDArray[np.float64]:
    """`scipy.linalg.solve_discrete_are` ``(a, b, q, r, s=s)``, kept (module docstring)."""
    return _kept(
        _key("dare", a, b, q, r, s),
        lambda: scipy.linalg.solve_discrete_are(a, b, q, r, s=s),
    )


def expm(m: Any) -> NDArray[np.float64]:
    """`scipy.linalg.expm` ``(m)``, kept (module docstring)."""
    return _kept(_key("expm", m), lambda: scipy.linalg.expm(m))


def cache_info() -> dict[str, int]:
    """Hits, misses and the results kept now."""
    with _lock:
        return {**_counts, "kept": len(_results)}


def clear() -> None:
    """Forget every kept result (and the counts)."""
    with _lock:
        _results.clear()
        _counts["hits"] = _counts["misses"] = 0
