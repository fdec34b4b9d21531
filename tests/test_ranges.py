"""The one range check (`ship_model.ranges`), and every range table held against its docstring.

Each dataclass with a ``_RANGES`` table states its ranges in the numpydoc Parameters section
(``in (0, 10]``, ``>= 0``; ``0 (off) or in [2, 60]`` for a range with a separate zero). The
test reads them and compares them with the table, so that the two cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import re
from dataclasses import dataclass
from typing import ClassVar

import pytest

from ship_model.errors import ConfigError
from ship_model.ranges import Interval, RangeTable, check_fields, interval

MODULES = [
    "ship_model.hull",
    "ship_model.roll",
    "ship_model.ship",
    "controller.config",
    "controller.deck_scan",
    "controller.landing_model",
    "sim.baselines",
    "sim.bayplan",
    "sim.deck_scanner",
    "sim.faults",
    "sim.scenario",
    "sim.sensors",
    "sim.task",
    "gateway.server",
]


def _classes_with_ranges() -> list[type]:
    out = []
    for name in MODULES:
        if name.startswith("gateway"):
            pytest.importorskip("asyncua")
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and obj.__module__ == name
                and dataclasses.is_dataclass(obj)
                and "_RANGES" in vars(obj)
            ):
                out.append(obj)
    return out


# ---------------------------------------------------------------------------- the docstrings
_ENDPOINT = r"-?[\w.+\-]+"
_INTERVAL = re.compile(rf"([\[(])\s*({_ENDPOINT})\s*,\s*({_ENDPOINT})\s*([\])])")
_HALF_LINE = re.compile(r"(>=?)\s*(-?\d[\d.e+\-]*)")
_MENTION = re.compile(r"``(\w+)``")
_OR_ZERO = re.compile(r"\b0 \([^)]*\) or in\s*$")
_AS_IN = re.compile(r"As in `(\w+)`")

Stated = tuple[float | None, float | None, bool, bool]  # None: a symbolic bound (another field)


def _parameters(cls: type) -> dict[str, tuple[str, list[str]]]:
    """Parameters entries of the class docstring: name -> (the entry's text, its names)."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    m = re.search(r"^Parameters\n-+\n(.*?)(?:\n\n\S[^\n]*\n-+\n|\Z)", doc, flags=re.S | re.M)
    entries: list[tuple[list[str], list[str]]] = []
    for line in m[1].splitlines() if m else []:
        if line and not line[0].isspace():
            names = line.split(" : ")[0]
            entries.append(([n.strip() for n in names.split(",") if n.strip()], []))
        elif entries:
            entries[-1][1].append(line.strip())
    return {n: (" ".join(text), names) for names, text in entries for n in names}


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _stated(name: str, text: str, names: list[str]) -> list[Stated]:
    """The ranges an entry's text states for ``name`` (one of the entry's ``names``)."""
    # literal spans other than a field name (``x_m``) hold formulas, not ranges
    text = re.sub(r"``(.*?)``", lambda m: m[0] if re.fullmatch(r"\w+", m[1]) else "", text)
    found: list[tuple[str | None, Stated]] = []
    last: str | None = None
    pos = 0
    tokens = sorted(
        [(m.start(), "mention", m) for m in _MENTION.finditer(text)]
        + [(m.start(), "interval", m) for m in _INTERVAL.finditer(text)]
        + [(m.start(), "half", m) for m in _HALF_LINE.finditer(text)],
        key=lambda t: t[0],
    )
    for start, kind, m in tokens:
        if start < pos:
            continue
        pos = m.end()
        if kind == "mention":
            last = m[1] if m[1] in names else last
            continue
        if kind == "interval":
            lo, hi = _number(m[2]), _number(m[3])
            if lo is None and hi is None:
                continue  # "(x, y)": a pair of names, not a range
            lo_inc, hi_inc = m[1] == "[", m[4] == "]"
            if _OR_ZERO.search(text[:start]):
                lo, lo_inc = 0.0, True
            found.append((last, (lo, hi, lo_inc, hi_inc)))
        else:
            found.append((last, (float(m[2]), math.inf, m[1] == ">=", False)))
    mine = [r for who, r in found if who == name]
    if mine:
        return mine
    free = [r for who, r in found if who is None]
    if len(free) > 1 and len(free) == len(names):
        return [free[names.index(name)]]
    return free


def _entry(cls: type, name: str) -> tuple[str, list[str]] | None:
    """The text of the Parameters entry naming ``name`` and the names it documents."""
    entry = _parameters(cls).get(name)
    if entry is not None and (ref := _AS_IN.search(entry[0])):
        other = getattr(importlib.import_module(cls.__module__), ref[1])
        return _entry(other, name)
    return entry


def _matches(rng: Interval, stated: Stated) -> bool:
    lo, hi, lo_inc, hi_inc = stated
    ok_lo = lo is None or (lo == rng.low and (lo_inc == rng.low_inclusive or math.isinf(lo)))
    ok_hi = hi is None or (hi == rng.high and (hi_inc == rng.high_inclusive or math.isinf(hi)))
    return ok_lo and ok_hi


def _inf_allowed(rng: Interval) -> bool:
    return (math.isinf(rng.high) and rng.high_inclusive) or (
        math.isinf(rng.low) and rng.low_inclusive
    )


CLASSES = _classes_with_ranges()


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: f"{c.__module__}.{c.__name__}")
def test_docstring_ranges_match_the_table(cls: type) -> None:
    table: RangeTable = cls._RANGES  # type: ignore[attr-defined]
    fields = {f.name for f in dataclasses.fields(cls)}
    assert set(table) <= fields, f"{cls.__name__}: table names no field {set(table) - fields}"
    for name, rng in table.items():
        unbounded = rng.low == -math.inf and rng.high == math.inf and not _inf_allowed(rng)
        entry = _entry(cls, name)
        assert entry is not None, f"{cls.__name__}.{name} is not in the Parameters section"
        stated = _stated(name, *entry)
        if unbounded:
            assert stated == [], f"{cls.__name__}.{name}: the table has no bounds, doc {stated}"
            continue
        assert len(stated) == 1, f"{cls.__name__}.{name}: doc states {stated}, table {rng}"
        assert _matches(rng, stated[0]), f"{cls.__name__}.{name}: doc {stated[0]}, table {rng}"


def test_every_module_has_a_table() -> None:
    assert {c.__module__ for c in CLASSES} == set(MODULES)


def test_the_docstring_reader_sees_the_forms_used() -> None:
    names = ["a_m", "b_m"]
    assert _stated("a_m", "Gap (m), in (0, 10]: more.", ["a_m"]) == [(0.0, 10.0, False, True)]
    assert _stated("a_m", "Count, >= 0.", ["a_m"]) == [(0.0, math.inf, True, False)]
    assert _stated("b_m", "``a_m`` in [-1, 0], ``b_m`` in (0, 1000]", names) == [
        (0.0, 1000.0, False, True)
    ]
    assert _stated("b_m", "Band, (0, 1) and (1, 10].", names) == [(1.0, 10.0, False, True)]
    assert _stated("a_m", "Period: 0 (none) or in [2, 60].", ["a_m"]) == [(0.0, 60.0, True, True)]
    assert _stated("a_m", "In (b_m, 1]; clipped to ``[1, b_m]``", ["a_m"]) == [
        (None, 1.0, False, True)
    ]


# ---------------------------------------------------------------------------- check_fields
@dataclass(frozen=True)
class _Example:
    """Parameters
    ----------
    speed_m_s : float
        in (0, 10].
    """

    speed_m_s: float = 1.0
    steps: int = 50
    mass_kg: float = 1000.0
    start_s: float = math.inf
    limit_s: float | None = None

    _RANGES: ClassVar[RangeTable] = {
        "speed_m_s": interval("(0, 10]", "m/s"),
        "steps": Interval(10, 400, unit="steps"),
        "mass_kg": interval("(0, 80]", "t", key="mass_t", scale=1000.0),
        "start_s": interval("[0, inf]", "s"),
        "limit_s": interval("(0, 2]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "ex", self._RANGES)


def test_check_fields_names_the_field_value_and_range() -> None:
    with pytest.raises(ConfigError, match=r"^ex.speed_m_s: 0 m/s is outside the allowed range "):
        _Example(speed_m_s=0.0)
    with pytest.raises(ConfigError, match=r"\(0, 10\] m/s$"):
        _Example(speed_m_s=11)
    with pytest.raises(ConfigError, match=r"^ex.steps: 5 steps is outside the allowed range"):
        _Example(steps=5)
    with pytest.raises(
        ConfigError, match=r"^ex.mass_t: 90 t is outside the allowed range \(0, 80\]"
    ):
        _Example(mass_kg=90e3)
    with pytest.raises(
        ConfigError, match=r"^ex.start_s: -1 s is outside the allowed range \[0, inf\)"
    ):
        _Example(start_s=-1.0)
    with pytest.raises(ConfigError, match=r"^ex.limit_s: 3 s is outside"):
        _Example(limit_s=3.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"speed_m_s": True}, r"ex.speed_m_s: expected a real number, got True"),
        ({"speed_m_s": "1"}, r"ex.speed_m_s: expected a real number, got '1'"),
        ({"speed_m_s": math.nan}, r"ex.speed_m_s: must be finite, got nan"),
        ({"speed_m_s": None}, r"ex.speed_m_s: expected a real number, got None"),
        ({"steps": 50.0}, r"ex.steps: expected an integer, got 50.0"),
        ({"steps": False}, r"ex.steps: expected an integer, got False"),
        ({"start_s": -math.inf}, r"ex.start_s: must be finite, got -inf"),
    ],
)
def test_check_fields_rejects_wrong_types_and_non_finite(changes, message) -> None:
    with pytest.raises(ConfigError, match=message):
        _Example(**changes)


def test_check_fields_stores_floats_and_ints_and_lets_optional_and_allowed_inf_pass() -> None:
    ex = _Example(speed_m_s=2, limit_s=1)
    assert type(ex.speed_m_s) is float and type(ex.limit_s) is float
    assert type(ex.steps) is int and ex.start_s == math.inf
    assert _Example().limit_s is None


def test_interval_notation() -> None:
    assert interval("[0, inf)") == Interval(0.0, math.inf, True, False)
    assert str(interval("(0, 1e6]")) == "(0, 1e+06]"
    for bad in ("0, 1", "[1, 0]", "[0, x]", "(0; 1)"):
        with pytest.raises(ValueError):
            interval(bad)
