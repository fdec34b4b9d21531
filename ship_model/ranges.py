"""Allowed ranges of numeric parameters, declared once per dataclass and checked by one function.

A frozen dataclass declares the range of each numeric field in a table and checks them all in
``__post_init__``::

    @dataclass(frozen=True)
    class HoistLimits:
        max_jerk_m_s3: float = 2.0
        drive_lag_s: float = 0.15

        _RANGES: ClassVar[RangeTable] = {
            "max_jerk_m_s3": interval("(0, 100]", "m/s^3"),
            "drive_lag_s": interval("[0.001, 5]", "s"),
        }

        def __post_init__(self) -> None:
            check_fields(self, "hoist", self._RANGES)

A bad value raises `ConfigError` naming the field with its section, the value and the range,
``"hoist.max_jerk_m_s3: -1 m/s^3 is outside the allowed range (0, 100] m/s^3"``. The docstrings'
stated ranges are held against the tables by ``tests/test_ranges.py``. Ranges whose bounds depend
on another field or on the ship are checked after the table, with `require_range`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ship_model.errors import ConfigError, require_range

__all__ = ["Interval", "RangeTable", "check_fields", "interval"]


@dataclass(frozen=True)
class Interval:
    """An interval of allowed values, with its unit and the name and scale of its file key.

    Parameters
    ----------
    low, high : float
        Bounds; ``-inf`` / ``inf`` for none on that side.
    low_inclusive, high_inclusive : bool
        Whether the bound itself is allowed. An infinite bound that is inclusive allows that
        infinity as a value (``[0, inf]``: a start time that may be "never").
    unit : str
        Unit of the value as checked (after ``scale``), shown in messages.
    key : str or None
        The name in messages when it differs from the field's: the file key of a field held in
        other units (``mass_t`` for ``mass_kg``).
    scale : float
        The field's value over the value checked (1000 for ``mass_kg`` checked in t).
    """

    low: float
    high: float
    low_inclusive: bool = True
    high_inclusive: bool = True
    unit: str = ""
    key: str | None = None
    scale: float = 1.0

    def __str__(self) -> str:
        lb = "[" if self.low_inclusive else "("
        hb = "]" if self.high_inclusive else ")"
        return f"{lb}{self.low:g}, {self.high:g}{hb}"

    def check(self, name: str, value: float) -> float:
        """Return ``value`` (in the checked units, as a float) or raise `ConfigError`."""
        v = value if self.scale == 1.0 else value / self.scale
        if isinstance(v, float) and math.isinf(v) and v in (self.high, self.low):
            if (v > 0 and self.high_inclusive) or (v < 0 and self.low_inclusive):
                return float(v)  # an infinity the interval allows
        return require_range(
            name,
            v,
            None if self.low == -math.inf else self.low,
            None if self.high == math.inf else self.high,
            low_inclusive=self.low_inclusive,
            high_inclusive=self.high_inclusive,
            unit=self.unit,
        )


#: A dataclass's ranges: field name -> `Interval`.
RangeTable = Mapping[str, Interval]

_NOTATION = re.compile(r"\s*([\[(])\s*([^,\s]+)\s*,\s*([^,\s\])]+)\s*([\])])\s*")


def interval(text: str, unit: str = "", *, key: str | None = None, scale: float = 1.0) -> Interval:
    """An `Interval` from its notation: ``"(0, 10]"``, ``"[0, inf)"``, ``"[0, inf]"``.

    Raises
    ------
    ValueError
        If ``text`` is not an interval with ``low <= high``.
    """
    m = _NOTATION.fullmatch(text)
    if m is None:
        raise ValueError(f"not an interval: {text!r}")
    low, high = float(m[2]), float(m[3])
    if not low <= high:
        raise ValueError(f"empty interval: {text!r}")
    return Interval(low, high, m[1] == "[", m[4] == "]", unit, key, scale)


def _kind(annotation: Any) -> tuple[bool, bool]:
    """``(is_int, is_optional)`` of a numeric field's annotation (``float``, ``int | None``...)."""
    text = annotation.__name__ if isinstance(annotation, type) else str(annotation)
    parts = {p.strip() for p in text.split("|")}
    return parts - {"None"} == {"int"}, "None" in parts


def check_fields(obj: Any, section: str, table: RangeTable) -> None:
    """Check the fields of the frozen dataclass ``obj`` that ``table`` names; store them clean.

    A field annotated ``int`` must hold an integer (not a bool) and is stored as ``int``; any
    other must hold a real number (not a bool) and is stored as ``float``. A field annotated
    ``... | None`` may be None (not checked).

    Parameters
    ----------
    obj
        The dataclass instance (called from its ``__post_init__``).
    section : str
        Prefix of the names in messages (``"hoist"`` gives ``hoist.max_jerk_m_s3``); ``""``
        for none.
    table : RangeTable
        Field name -> its `Interval`.

    Raises
    ------
    ConfigError
        Naming ``section.field`` (or the interval's ``key``), the value and the allowed range.
    """
    prefix = f"{section}." if section else ""
    for f in dataclasses.fields(obj):
        rng = table.get(f.name)
        if rng is None:
            continue
        value = getattr(obj, f.name)
        is_int, optional = _kind(f.type)
        if value is None and optional:
            continue
        name = prefix + (rng.key or f.name)
        if is_int:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ConfigError(f"{name}: expected an integer, got {value!r}")
            rng.check(name, float(value))
            object.__setattr__(obj, f.name, int(value))
        else:
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(f"{name}: expected a real number, got {value!r}")
            v = float(value)
            rng.check(name, v)
            object.__setattr__(obj, f.name, v)
