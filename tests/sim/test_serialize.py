"""`sim.json_safe`: results with nan, inf and numpy values become strict JSON."""

from __future__ import annotations

import json
import math
from types import MappingProxyType

import numpy as np

from sim import json_safe


def test_nan_inf_and_numpy_values_become_plain_json() -> None:
    value = {
        "a": math.nan,
        "b": (1, np.float64(2.5), np.int64(3), np.bool_(True)),
        "c": MappingProxyType({"inner": [math.inf, -math.inf, np.float32(0.5)]}),
        4: np.array([[1.0, np.nan], [3.0, 4.0]]),
        "d": np.float64(np.nan),
        "e": "text",
        "f": None,
    }
    out = json_safe(value)
    assert out == {
        "a": None,
        "b": [1, 2.5, 3, True],
        "c": {"inner": [None, None, 0.5]},
        "4": [[1.0, None], [3.0, 4.0]],
        "d": None,
        "e": "text",
        "f": None,
    }
    assert [type(v) for v in out["b"]] == [int, float, int, bool]
    json.dumps(out, allow_nan=False)


def test_infinities_may_be_kept_as_strings() -> None:
    out = json_safe([math.inf, -math.inf, math.nan, 1.0], infinity_as_string=True)
    assert out == ["inf", "-inf", None, 1.0]


def test_input_is_not_changed() -> None:
    value = {"x": [math.nan]}
    json_safe(value)
    assert math.isnan(value["x"][0])
