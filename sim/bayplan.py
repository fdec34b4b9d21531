"""Bay plans: the cranes working a ship and the sequence of their moves (file format and loader).

A bay plan is a TOML file. TOML, not CSV, because a plan holds three kinds of record (the plan's
settings, the cranes, the moves) with typed values (numbers, names, ``"load"`` or
``"discharge"``) and comments, and the project's scenario and ship files are TOML already
(``tomllib`` reads it, no dependency): the moves are ``[sequence] moves``, an array with one
inline table a line (or ``[[sequence.moves]]`` tables: the same TOML). A CSV
would need a second file for the cranes and would carry every value as an unchecked string.

Tables (units SI except where the key says otherwise, ``_t``):

``[plan]``
    ``name`` (default: the file's stem), ``description``; ``scenario`` (a bundled scenario's
    name or a scenario TOML relative to the plan, default ``"paper"``): the ship, her initial
    condition, the container's height and descent height, the plant, sensors, hoist,
    controller and run settings of every landing (`sim.scenario`); ``hatch_cover_height_m``
    (tier 1's landing surface above the keel, default the scenario's
    ``container.surface_height_m``); ``max_tiers`` (6); ``inclinometer`` (true: the ship's
    inclinometer is fitted, so that each landing identifies the ship's condition,
    `controller.identification`); ``settle_s`` (how long a landing is simulated after the
    first contact, 25 s: the transfer, the release and the roll decay the identification fits).
``[[crane]]``
    ``name`` (unique), and its cycle legs (`Crane`): ``trolley_speed_m_s``, ``outreach_m``,
    ``hoist_speed_m_s``, ``lift_height_m``, ``quay_time_s``, ``lock_time_s``,
    ``gantry_speed_m_s``, ``lift_ramp_s``, ``start_x_m``.
``[sequence]``
    ``moves``: the moves in plan order (a crane makes its own in this order), each with
    ``crane`` (a crane's name), ``x_m`` (bay: the container's centre from the aft
    perpendicular, on the ship's length), ``y_m`` (row: + to port, on her breadth), ``tier``
    (1 on the hatch cover, up to ``max_tiers``), ``mass_t`` (in (0, 80] t), ``kind``
    (``"load"`` or ``"discharge"``), ``earliest_s`` (earliest start, >= 0 s, default 0);
    errors name a move by its index: ``move[3]``.

The landing surface of tier ``k`` is ``hatch_cover_height_m + (k - 1)*h`` above the keel and
the container's centre of gravity is ``h/2`` above it (``h`` the scenario's container height).
Every error names the record and the field: ``"move[3].y_m: 12.5 m is outside the allowed
range [-11, 11] m (the ship's breadth)"``.

The ship lies starboard side to the quay (the quay at ``-y``): a crane's trolley travels
``outreach_m + y_m`` between the quay lane and a row (`Crane.trolley_travel_s`).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ship_model.errors import ConfigError, require_range
from ship_model.ranges import RangeTable, check_fields, interval
from sim.scenario import Scenario, load_scenario

__all__ = ["MOVE_KINDS", "BayPlan", "Crane", "Move", "list_plans", "load_plan", "plan_from_dict"]

#: The values of a move's ``kind``.
MOVE_KINDS: tuple[str, ...] = ("load", "discharge")


@dataclass(frozen=True)
class Crane:
    """One STS crane and its timed cycle legs (everything but the landing, which is simulated).

    Parameters
    ----------
    name : str
        The crane's name, unique in the plan.
    trolley_speed_m_s : float
        Trolley speed of the travel legs, m/s, in (0, 10].
    outreach_m : float
        Trolley travel from the quay lane (pick-up and set-down) to the ship's centreline, m,
        in [0, 100].
    hoist_speed_m_s : float
        Hoist speed of the timed hoist legs (up from a landing or a lift-off, down to a box to
        discharge), m/s, in (0, 5].
    lift_height_m : float
        Hoist travel at the quay between the quay lane and the travel height, m, in [0, 60].
    quay_time_s : float
        Pick-up (load) or set-down (discharge) at the quay, s, in [0, 600].
    lock_time_s : float
        Landing the spreader on a box to discharge and locking its twistlocks, s, in [0, 600].
    gantry_speed_m_s : float
        Gantry travel along the quay between bays, m/s, in (0, 5].
    lift_ramp_s : float
        Time the weight of a discharged box takes to leave the ship, s, in [0, 60].
    start_x_m : float or None
        The crane's position along the ship at the start, m from the AP (None: at its first
        move's bay).
    """

    name: str
    trolley_speed_m_s: float = 4.0
    outreach_m: float = 30.0
    hoist_speed_m_s: float = 1.5
    lift_height_m: float = 20.0
    quay_time_s: float = 20.0
    lock_time_s: float = 10.0
    gantry_speed_m_s: float = 0.75
    lift_ramp_s: float = 2.0
    start_x_m: float | None = None

    _RANGES: ClassVar[RangeTable] = {
        "trolley_speed_m_s": interval("(0, 10]", "m/s"),
        "outreach_m": interval("[0, 100]", "m"),
        "hoist_speed_m_s": interval("(0, 5]", "m/s"),
        "lift_height_m": interval("[0, 60]", "m"),
        "quay_time_s": interval("[0, 600]", "s"),
        "lock_time_s": interval("[0, 600]", "s"),
        "gantry_speed_m_s": interval("(0, 5]", "m/s"),
        "lift_ramp_s": interval("[0, 60]", "s"),
        "start_x_m": interval("(-inf, inf)", "m"),
    }

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"crane.name: expected a non-empty string, got {self.name!r}")
        check_fields(self, "crane", self._RANGES)

    def trolley_travel_s(self, y_m: float) -> float:
        """One trolley leg between the quay lane and row ``y_m`` (starboard side to), s."""
        return max(0.0, self.outreach_m + y_m) / self.trolley_speed_m_s

    def gantry_travel_s(self, from_x_m: float, to_x_m: float) -> float:
        """Gantry travel between two bays, s."""
        return abs(to_x_m - from_x_m) / self.gantry_speed_m_s


@dataclass(frozen=True)
class Move:
    """One container move of the plan.

    Parameters
    ----------
    crane : str
        The crane that makes it.
    x_m, y_m : float
        Bay and row: the container's centre, from the AP and + to port, m (on the ship:
        checked by `BayPlan`).
    tier : int
        Tier, 1 on the hatch cover, in [1, 20] (and at most the plan's ``max_tiers``).
    mass_kg : float
        Container mass, kg; file key ``mass_t`` in (0, 80] t.
    kind : str
        ``"load"`` (landed by the crane's controller) or ``"discharge"`` (a timed lift).
    earliest_s : float
        Earliest start of the move's cycle, s, >= 0.
    """

    crane: str
    x_m: float
    y_m: float
    tier: int
    mass_kg: float
    kind: str = "load"
    earliest_s: float = 0.0

    _RANGES: ClassVar[RangeTable] = {
        "x_m": interval("(-inf, inf)", "m"),
        "y_m": interval("(-inf, inf)", "m"),
        "tier": interval("[1, 20]"),
        "mass_kg": interval("(0, 80]", "t", key="mass_t", scale=1000.0),
        "earliest_s": interval("[0, inf)", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "move", self._RANGES)
        if self.kind not in MOVE_KINDS:
            raise ConfigError(
                f"move.kind: {self.kind!r} is not one of {', '.join(map(repr, MOVE_KINDS))}"
            )

    @property
    def signed_mass_kg(self) -> float:
        """The mass the move adds to the ship, kg (negative for a discharge)."""
        return self.mass_kg if self.kind == "load" else -self.mass_kg


@dataclass(frozen=True)
class BayPlan:
    """A bay plan: the landings' base scenario, the cranes and the moves (SI).

    Parameters
    ----------
    name : str
        The plan's name.
    scenario : Scenario
        The base of every landing: the ship in her initial condition, the container's height
        and descent height, plant, sensors, hoist, controller, run settings.
    cranes : tuple of Crane
        Unique names.
    moves : tuple of Move
        In plan order (a crane makes its moves in this order).
    hatch_cover_height_m : float
        Tier 1's landing surface above the keel, m, in (0, 60].
    max_tiers : int
        Highest tier, in [1, 20].
    inclinometer : bool
        Whether the landings' sensors include the ship's inclinometer.
    settle_s : float
        Simulated time after a landing's first contact, s, in [1, 600].
    description : str
    source : str or None
        The file it was read from.

    Raises
    ------
    ConfigError
        Naming ``move[i].field`` (or ``crane[i].field``) and its allowed range: a bay off the
        ship's length, a row off her breadth, a tier above ``max_tiers`` or whose stack would
        not fit under the trolley, an unknown crane, a duplicate crane name.
    """

    name: str
    scenario: Scenario
    cranes: tuple[Crane, ...]
    moves: tuple[Move, ...]
    hatch_cover_height_m: float
    max_tiers: int = 6
    inclinometer: bool = True
    settle_s: float = 25.0
    description: str = ""
    source: str | None = None

    _RANGES: ClassVar[RangeTable] = {
        "hatch_cover_height_m": interval("(0, 60]", "m"),
        "max_tiers": interval("[1, 20]"),
        "settle_s": interval("[1, 600]", "s"),
    }

    def __post_init__(self) -> None:
        object.__setattr__(self, "cranes", tuple(self.cranes))
        object.__setattr__(self, "moves", tuple(self.moves))
        check_fields(self, "plan", self._RANGES)
        if not self.cranes:
            raise ConfigError("crane: a plan needs at least one [[crane]]")
        names = [c.name for c in self.cranes]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise ConfigError(f"crane[{i}].name: {n!r} is already the name of another crane")
        ship = self.scenario.ship
        half_b = 0.5 * ship.breadth_m
        for i, m in enumerate(self.moves):
            if m.crane not in names:
                raise ConfigError(
                    f"move[{i}].crane: {m.crane!r} is not a crane of the plan "
                    f"(cranes: {', '.join(names)})"
                )
            _on_ship(f"move[{i}].x_m", m.x_m, 0.0, ship.length_m, "the ship's length")
            _on_ship(f"move[{i}].y_m", m.y_m, -half_b, half_b, "the ship's breadth")
            require_range(f"move[{i}].tier", m.tier, 1, self.max_tiers)
            # the scenario's own checks (the container fits under the trolley) at this tier
            try:
                self.landing_scenario(m)
            except ConfigError as exc:
                raise ConfigError(f"move[{i}].tier: {m.tier} does not fit: {exc}") from exc

    # ------------------------------------------------------------------ derived
    @property
    def container_height_m(self) -> float:
        """The containers' height (the base scenario's), m."""
        return self.scenario.container.height_m

    def surface_height_m(self, tier: int) -> float:
        """Landing surface of ``tier`` above the keel, m."""
        return self.hatch_cover_height_m + (tier - 1) * self.container_height_m

    def cg_height_m(self, tier: int) -> float:
        """The centre of gravity of a container in ``tier`` above the keel, m."""
        return self.surface_height_m(tier) + 0.5 * self.container_height_m

    def crane(self, name: str) -> Crane:
        """The crane called ``name``."""
        return next(c for c in self.cranes if c.name == name)

    def landing_scenario(self, move: Move, ship: Any = None) -> Scenario:
        """The base scenario with the move's container at its slot (on ``ship``, default the
        scenario's), the plan's sensors, no other gantries."""
        sc = self.scenario
        container = dataclasses.replace(
            sc.container,
            mass_kg=move.mass_kg,
            x_m=move.x_m,
            y_m=move.y_m,
            surface_height_m=self.surface_height_m(move.tier),
        )
        sensors = dataclasses.replace(sc.sensors, inclinometer_enabled=self.inclinometer)
        return sc.replace(
            ship=sc.ship if ship is None else ship,
            container=container,
            sensors=sensors,
            gantries=(),
        )


def _on_ship(name: str, value: float, low: float, high: float, what: str) -> None:
    try:
        require_range(name, value, low, high, unit="m")
    except ConfigError as exc:
        raise ConfigError(f"{exc} ({what})") from None


# ---------------------------------------------------------------------------- the reader
_PLAN_KEYS = frozenset(
    {
        "name",
        "description",
        "scenario",
        "hatch_cover_height_m",
        "max_tiers",
        "inclinometer",
        "settle_s",
    }
)
_CRANE_KEYS = frozenset(f.name for f in dataclasses.fields(Crane))
_MOVE_KEYS = frozenset({"crane", "x_m", "y_m", "tier", "mass_t", "kind", "earliest_s"})
_MOVE_REQUIRED = ("crane", "x_m", "y_m", "tier", "mass_t")


def _records(doc: Mapping[str, Any], key: str, what: str) -> list[Mapping[str, Any]]:
    raw = doc.get(key, [])
    if isinstance(raw, Mapping):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(r, Mapping) for r in raw):
        raise ConfigError(f"{key}: expected an array of tables ({what})")
    return list(raw)


def _unknown(name: str, rec: Mapping[str, Any], allowed: frozenset[str]) -> None:
    unknown = sorted(set(rec) - allowed)
    if unknown:
        raise ConfigError(
            f"{name}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})"
        )


def _number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{name}: expected a number, got {v!r}")
    return float(v)


def _reprefix(exc: ConfigError, old: str, new: str) -> ConfigError:
    text = str(exc)
    return ConfigError(new + text[len(old) :] if text.startswith(old) else f"{new}: {text}")


def plan_from_dict(
    doc: Mapping[str, Any],
    *,
    name: str = "plan",
    base_dir: str | os.PathLike[str] | None = None,
) -> BayPlan:
    """Build a `BayPlan` from a parsed plan document (file units).

    Parameters
    ----------
    doc : Mapping
        The TOML document as a dict.
    name : str
        Name used when ``[plan]`` has none.
    base_dir : path-like, optional
        Directory a scenario path is relative to.

    Raises
    ------
    ConfigError
        Naming the table (``move[i]``, ``crane[i]``, ``plan``) and the key.
    """
    unknown = sorted(set(doc) - {"plan", "crane", "sequence"})
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown table (allowed: crane, plan, sequence)")
    seq = doc.get("sequence", {})
    if not isinstance(seq, Mapping):
        raise ConfigError("sequence: expected a table")
    _unknown("sequence", seq, frozenset({"moves"}))
    meta = doc.get("plan", {})
    if not isinstance(meta, Mapping):
        raise ConfigError("plan: expected a table")
    _unknown("plan", meta, _PLAN_KEYS)
    sc_ref = meta.get("scenario", "paper")
    if not isinstance(sc_ref, str):
        raise ConfigError(f"plan.scenario: expected a string, got {sc_ref!r}")
    p = Path(sc_ref)
    if ("/" in sc_ref or sc_ref.endswith(".toml")) and not p.is_absolute() and base_dir:
        sc_ref = str(Path(base_dir) / p)
    try:
        scenario = load_scenario(sc_ref)
    except ConfigError as exc:
        raise ConfigError(f"plan.scenario: {exc}") from exc

    cranes = []
    for i, rec in enumerate(_records(doc, "crane", "[[crane]]")):
        _unknown(f"crane[{i}]", rec, _CRANE_KEYS)
        if "name" not in rec:
            raise ConfigError(f"crane[{i}].name: required key missing")
        kwargs: dict[str, Any] = {"name": rec["name"]}
        for key, v in rec.items():
            if key != "name":
                kwargs[key] = _number(f"crane[{i}].{key}", v)
        try:
            cranes.append(Crane(**kwargs))
        except ConfigError as exc:
            raise _reprefix(exc, "crane.", f"crane[{i}].") from exc

    moves = []
    for i, rec in enumerate(_records(seq, "moves", "sequence.moves = [{...}, ...]")):
        _unknown(f"move[{i}]", rec, _MOVE_KEYS)
        for key in _MOVE_REQUIRED:
            if key not in rec:
                raise ConfigError(f"move[{i}].{key}: required key missing")
        tier = rec["tier"]
        if isinstance(tier, bool) or not isinstance(tier, int):
            raise ConfigError(f"move[{i}].tier: expected an integer, got {tier!r}")
        kind = rec.get("kind", "load")
        try:
            moves.append(
                Move(
                    crane=str(rec["crane"]),
                    x_m=_number(f"move[{i}].x_m", rec["x_m"]),
                    y_m=_number(f"move[{i}].y_m", rec["y_m"]),
                    tier=tier,
                    mass_kg=_number(f"move[{i}].mass_t", rec["mass_t"]) * 1000.0,
                    kind=kind,
                    earliest_s=_number(f"move[{i}].earliest_s", rec.get("earliest_s", 0.0)),
                )
            )
        except ConfigError as exc:
            raise _reprefix(exc, "move.", f"move[{i}].") from exc

    def get(key: str, default: Any) -> Any:
        return meta.get(key, default)

    inclinometer = get("inclinometer", True)
    if not isinstance(inclinometer, bool):
        raise ConfigError(f"plan.inclinometer: expected true or false, got {inclinometer!r}")
    max_tiers = get("max_tiers", 6)
    if isinstance(max_tiers, bool) or not isinstance(max_tiers, int):
        raise ConfigError(f"plan.max_tiers: expected an integer, got {max_tiers!r}")
    for key in ("name", "description"):
        if not isinstance(get(key, ""), str):
            raise ConfigError(f"plan.{key}: expected a string, got {get(key, '')!r}")
    return BayPlan(
        name=get("name", name),
        scenario=scenario,
        cranes=tuple(cranes),
        moves=tuple(moves),
        hatch_cover_height_m=_number(
            "plan.hatch_cover_height_m",
            get("hatch_cover_height_m", scenario.container.surface_height_m),
        ),
        max_tiers=max_tiers,
        inclinometer=inclinometer,
        settle_s=_number("plan.settle_s", get("settle_s", 25.0)),
        description=get("description", ""),
    )


def _bundled_dir() -> Any:
    return importlib.resources.files("sim.plans")


def list_plans() -> list[str]:
    """Names of the bundled plans (``sim/plans/*.toml``), sorted."""
    return sorted(
        p.name.removesuffix(".toml") for p in _bundled_dir().iterdir() if p.name.endswith(".toml")
    )


def load_plan(name_or_path: str | os.PathLike[str]) -> BayPlan:
    """Load a bundled plan by name or a plan TOML file.

    Raises
    ------
    ConfigError
        If there is no such plan or file, the TOML is malformed, or a record is bad; the
        message starts with the file's name.
    """
    s = os.fspath(name_or_path)
    bundled = _bundled_dir().joinpath(f"{s}.toml")
    if "/" not in s and os.sep not in s and bundled.is_file():
        text, source, stem, base = (
            bundled.read_text(encoding="utf-8"),
            f"sim/plans/{s}.toml",
            s,
            None,
        )
    else:
        path = Path(s)
        if not path.is_file():
            raise ConfigError(
                f"plan: {s!r} is neither a bundled plan ({', '.join(list_plans())}) nor a file"
            )
        text, source, stem, base = path.read_text(encoding="utf-8"), s, path.stem, path.parent
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    try:
        plan = plan_from_dict(doc, name=stem, base_dir=base)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return dataclasses.replace(plan, source=source)
