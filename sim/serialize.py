"""Plain, strict-JSON values from results that hold nan, inf and numpy types."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_safe"]


def json_safe(obj: Any, *, infinity_as_string: bool = False) -> Any:
    """A copy of ``obj`` that ``json.dumps(..., allow_nan=False)`` accepts.

    Mappings become dicts with ``str`` keys, tuples, lists and arrays become lists, numpy
    scalars become Python scalars, paths become strings, ``nan`` becomes None; anything else is
    kept as it is.

    Parameters
    ----------
    obj
        The value (nested mappings and sequences of numbers, strings, None).
    infinity_as_string : bool
        Write ``inf`` and ``-inf`` as the strings ``"inf"`` and ``"-inf"`` (a value that means
        "never" or "unbounded", and that a reader can tell from a missing one); by default they
        become None like ``nan``.
    """
    if isinstance(obj, np.ndarray | np.generic):
        obj = obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v, infinity_as_string=infinity_as_string) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v, infinity_as_string=infinity_as_string) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        if math.isnan(obj) or not infinity_as_string:
            return None
        return "inf" if obj > 0 else "-inf"
    return obj
