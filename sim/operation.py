"""A bay plan worked by its cranes on one ship: the timeline, each landing closed-loop, the ship's
condition tracked move by move (`run_operation`, `OperationResult`).

The timeline
------------
Each crane makes its moves in plan order. A move starts at ``max(earliest_s, ready)``, the
crane's ready time being the end of its previous move (0 before the first), and runs through
timed legs (`Crane`), with the landing of a load simulated:

* load: gantry travel to the bay, pick-up at the quay (``quay_time_s``), hoist up
  (``lift_height_m`` at ``hoist_speed_m_s``), trolley out (``outreach_m + y_m``), **the
  landing** (a closed loop, `sim.closed_loop.run`, from the scenario's descent height to the
  spreader's release; its leg lasts the release time), hoist up empty (the descent height),
  trolley back;
* discharge: gantry travel, trolley out, lower to the box (the descent height), lock
  (``lock_time_s``), **lift-off** (the box's weight leaves the ship over ``lift_ramp_s``),
  hoist up, trolley back, lower at the quay (``lift_height_m``), set-down (``quay_time_s``).

The moves are simulated one at a time, the next being the one that starts first of every
crane's next move (ties: plan order). Every move's weight transfer goes into a ledger (start,
ramp, signed mass, position): a landing's starts at its first contact and lasts the
simulated transfer (touchdown to the load on the ship), a discharge's is its lift-off.

Each landing
------------
Its `Scenario` is the plan's base scenario (`BayPlan.landing_scenario`) with

* the ship in her condition at the landing's start ``t0``: the initial condition with
  `Ship.add_mass` of every transfer of the ledger ended by ``t0``, and the done fraction of
  one under way (the ramps are linear);
* as ``[[gantry]]`` loads (`GantryLoad`), the rest of the ledger's transfers that fall in the
  landing's window ``[t0, t0 + sim.duration_s]``, at their times relative to ``t0``;
* the roll at rest at the static heel of that condition (``roll.initial_heel_deg`` unset).
* the plant's GM error (``[plant] gm_factor`` of the base scenario) as a KG error of the
  ship's own mass, set on the initial condition and carried as her displacement changes
  (`plant_gm_m`): each landing's plant has the GM the operation reports as true.

The GM tracked
--------------
Every move records the GM on the condition after it (`MoveRecord.gm`): booked, the plant's
(`plant_gm_m`) and what the move's crane holds (its landings' identifications merged and
rebased on that condition, the prior its next landing would take). The summary's
``gm_error`` is ``|identified - true| / true`` over the moves (p50, p95, max; per crane) and
of each landing's own fit (``gm_fit_m``, taken or not), and ``fits`` counts the landings'
fits by their fate in `controller.identification.merge_identified`: ``taken``,
``implausible`` (outside the plausible range of the booked GM) or ``disagrees`` (kept out by
the merge gate; each landing's ``gm_rejection``).

Isolated (``isolated=True``, ``gantry-mpc operation --isolated``): no gantry loads, each
landing as if its crane worked the ship alone (the condition at its start still holds every
transfer ended by then): the bound of what coordination can buy, since a coordinated
landing's plant still has the other cranes' moments, only known.

Coordinated (``coordinated=True``, ``gantry-mpc operation --coordinated``): those gantry
loads are ``announced``, so the landing's MPC takes their heeling moment as known
(`controller.ship_state`, `sim.closed_loop.announced_moments`: the cranes sharing one ship
state) and its identification subtracts the heel they cause. Uncoordinated (the default):
the controller is not told.

Its controller (``"mpc"``, ``"static"`` or ``"reactive"``, `sim.closed_loop.make_controller`)
is built on that ship; the MPC of a crane's second and later landings takes as prior what
its earlier landings identified (``LandingMPC.identified``, merged by
`controller.identification.merge_identified`), rebased on the new condition: the identified
KG error is the ship's own mass's, so ``dKG`` scales as ``Delta_then/Delta_now`` and the prior's
GM is the new booked GM minus it; the period, inertia and damping are carried as identified.
A swell found (``swell_time_s``, on the landing's clock, which starts at 0 at its ``t0``) is
kept on the operation's clock and given to the next landing on its own, so the prior's age
(``estimator.swell_prior_max_age_s``) is the operation time between them.
The MPC is built once, on that prior (`make_controller`'s ``prior``). A landing's metrics
leave out the roll its transfer caused (`sim.closed_loop.run`'s ``transfer_roll=False``: the
free twin, about a tenth of a landing's cost), which the operation does not report.

What the approximation leaves out
---------------------------------
* The transfers of moves simulated *later* (another crane's move that starts after ``t0``
  but passes its weight inside this landing's window) are not in this landing's plant: the
  ledger only holds moves already simulated. With cycles of 2-3 min and windows of ~40 s the
  omitted transfers are those of moves started less than a window after ``t0``.
* Another crane's transfer enters as a linear ramp of its mass at its slot: the roll its
  own landing's contact and release set off, and the load hanging from its rope, are not.
* The roll does not carry over from one landing to the next: each starts at rest at its
  static heel (no swell unless the base scenario has one); the heel between landings is
  the static heel of the condition.
* The trim between landings is the condition's static trim (`ship_model.Ship.static_trim_rad`,
  from LCG and LCB over GML, on even keel at the start); each landing's plant is the base
  scenario's (`[plant] dof`: roll and heave by default, pitch with ``"3dof"``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ship_model.errors import ConfigError
from sim.bayplan import BayPlan, Crane, Move
from sim.closed_loop import CONTROLLERS, make_controller, run
from sim.scenario import GantryLoad, Scenario
from sim.serialize import json_safe

__all__ = [
    "PHASES",
    "MoveRecord",
    "OperationResult",
    "Transfer",
    "cycle_legs",
    "plant_gm_m",
    "plot_operation",
    "run_operation",
    "ship_at",
]

logger = logging.getLogger(__name__)

#: Leg names of the timeline (the plot's colours group them).
PHASES: tuple[str, ...] = (
    "gantry",
    "pick-up",
    "hoist",
    "trolley out",
    "landing",
    "trolley back",
    "lower",
    "lock",
    "lift-off",
    "set-down",
)

#: Heel samples kept per landing for the operation's trace, s apart.
HEEL_TRACE_EVERY_S = 0.25
#: A transfer's remainder below this is dropped from a landing's gantry loads, kg.
_MIN_GANTRY_KG = 1.0
#: BLAS threads while a plan is worked (`threadpoolctl`). Building and stepping a landing's
#: controller is small-matrix algebra (Riccati equations and matrix exponentials of 9-12
#: states), where OpenBLAS's threads cost more than they give: the first 30 moves of
#: b354_200m_3c take 17.4 s on one thread against 38.6 s on OpenBLAS's default (2 threads on
#: a 2-core machine). A threaded BLAS rounds differently with each thread count (figures
#: within ~1e-9 relative); one thread gives the same figures on any machine.
BLAS_THREADS = 1


@dataclass(frozen=True)
class Transfer:
    """One move's weight passing to (positive) or from (negative) the ship.

    Attributes
    ----------
    start_s, ramp_s : float
        Start of the linear ramp and its duration, s (operation time).
    mass_kg : float
        Signed mass, kg.
    x_m, y_m, z_m : float
        Its centre of gravity, ship axes (z above the keel), m.
    move : int
        The move's index in the plan.
    """

    start_s: float
    ramp_s: float
    mass_kg: float
    x_m: float
    y_m: float
    z_m: float
    move: int

    @property
    def end_s(self) -> float:
        return self.start_s + self.ramp_s

    def done_fraction(self, t_s: float) -> float:
        """The part of the mass passed by ``t_s``, in [0, 1]."""
        if t_s >= self.end_s:
            return 1.0
        if t_s <= self.start_s:
            return 0.0
        return (t_s - self.start_s) / self.ramp_s


@dataclass(frozen=True)
class MoveRecord:
    """One move as worked.

    Attributes
    ----------
    index : int
        The move's index in the plan.
    move : Move
    start_s, end_s : float
        Start of its cycle and the crane's ready time after it, s.
    legs : tuple of (str, float, float)
        ``(phase, start_s, end_s)`` per leg (`PHASES`).
    transfer : Transfer
    landing : Mapping or None
        A load's landing figures: ``landed``, ``touchdown_rel_velocity_m_s``,
        ``landing_time_s``, ``transfer_duration_s``, ``release_time_s``, ``early_contact``,
        ``dropped_load``, ``statuses``, ``gantry_loads`` (the other cranes' transfers in
        its plant), ``model_gm_m`` (the GM its model was built on), ``booked_gm_m``,
        ``identified_gm_m`` and ``identified_gm_std_m`` (this landing's own GM fit, taken or
        not, and its std; nan if none), ``gm_rejection`` (its fate in the merge: ``"taken"``,
        ``"implausible"``, ``"disagrees"``; MPC landings only), ``true_gm_m`` (the
        plant's, `plant_gm_m`; the GMs on the condition at the landing's start),
        ``wall_time_s``. None for a discharge.
    alarms : tuple of str
    gm : Mapping
        The GM on the booked condition after the move, m: ``booked_m``, ``true_m`` (the
        plant's, `plant_gm_m`), ``identified_m`` and ``identified_std_m`` (what the move's
        crane holds: the merge of its landings' identifications so far, rebased on this
        condition as its next landing's prior is; nan before its first).
    """

    index: int
    move: Move
    start_s: float
    end_s: float
    legs: tuple[tuple[str, float, float], ...]
    transfer: Transfer
    landing: Mapping[str, Any] | None = None
    alarms: tuple[str, ...] = ()
    gm: Mapping[str, float] = field(default_factory=dict)

    @property
    def cycle_time_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def gm_error_fraction(self) -> float:
        """``(identified - true) / true`` of `gm` (nan without an identified GM)."""
        if not self.gm:
            return math.nan
        return (self.gm["identified_m"] - self.gm["true_m"]) / self.gm["true_m"]


def cycle_legs(
    crane: Crane,
    move: Move,
    *,
    from_x_m: float,
    descent_height_m: float,
    landing_s: float = 0.0,
) -> list[tuple[str, float]]:
    """The legs of one move's cycle, ``(phase, duration_s)`` in order (module docstring).

    Parameters
    ----------
    crane, move
    from_x_m : float
        The crane's position along the ship before the move, m.
    descent_height_m : float
        The hoist's travel on the ship (the scenario's descent height), m.
    landing_s : float
        The landing leg's duration (a load's simulated release time), s.
    """
    gantry = crane.gantry_travel_s(from_x_m, move.x_m)
    trolley = crane.trolley_travel_s(move.y_m)
    ship_hoist = descent_height_m / crane.hoist_speed_m_s
    quay_hoist = crane.lift_height_m / crane.hoist_speed_m_s
    if move.kind == "load":
        return [
            ("gantry", gantry),
            ("pick-up", crane.quay_time_s),
            ("hoist", quay_hoist),
            ("trolley out", trolley),
            ("landing", landing_s),
            ("hoist", ship_hoist),
            ("trolley back", trolley),
        ]
    return [
        ("gantry", gantry),
        ("trolley out", trolley),
        ("lower", ship_hoist),
        ("lock", crane.lock_time_s),
        ("lift-off", crane.lift_ramp_s),
        ("hoist", ship_hoist),
        ("trolley back", trolley),
        ("lower", quay_hoist),
        ("set-down", crane.quay_time_s),
    ]


def _timed(
    start_s: float, legs: Sequence[tuple[str, float]]
) -> tuple[tuple[str, float, float], ...]:
    out, t = [], start_s
    for name, d in legs:
        out.append((name, t, t + d))
        t += d
    return tuple(out)


def ship_at(
    initial: Any,
    ledger: Sequence[Transfer],
    t_s: float,
    *,
    conditions: Sequence[Any] | None = None,
) -> Any:
    """The ship at ``t_s``: ``initial`` with every transfer's done part added (`Ship.add_mass`).

    The transfers are applied in the ledger's order. ``conditions``, if given, are the
    conditions after each whole transfer of the ledger in that order (``conditions[k]``:
    ``initial``'s with the first ``k`` added, ``conditions[0]`` its own): the chain then starts
    from the longest prefix of the ledger done by ``t_s`` (the same additions, so the same
    condition, bit for bit).
    """
    cond, first = initial.condition, 0
    if conditions is not None:
        while first < len(ledger) and ledger[first].end_s <= t_s:
            first += 1
        cond = conditions[first]
    for tr in ledger[first:]:
        f = tr.done_fraction(t_s)
        if f > 0.0:
            cond = cond.add_mass(f * tr.mass_kg, tr.x_m, tr.y_m, tr.z_m)
    return initial.with_condition(cond) if cond is not initial.condition else initial


def plant_gm_m(initial: Any, gm_factor: float, ship: Any) -> float:
    """The plant's fluid GM on ``ship``'s condition, m: the booked GM less the KG error of the
    ship's own mass.

    ``[plant] gm_factor`` sets that error on the plan's ``initial`` condition,
    ``dKG_0 = (1 - gm_factor) * GM_0``; the same mass in a ship of displacement ``Delta``
    raises her KG by ``dKG_0 * Delta_0 / Delta`` (the law by which a crane's identified KG
    error is carried to its next landing). Each landing's plant runs on this GM (its
    ``gm_factor`` is this over the booked GM).
    """
    own_m = (1.0 - gm_factor) * float(initial.gm_m)
    return float(ship.gm_m) - own_m * initial.displacement_kg / ship.displacement_kg


def _gantry_loads(
    ledger: Sequence[Transfer], t0_s: float, window_s: float, *, announced: bool = False
) -> list[GantryLoad]:
    """The ledger's transfers (the part not yet passed at ``t0_s``) in ``[t0, t0 + window]``,
    ``announced`` or not."""
    out = []
    for tr in ledger:
        if tr.end_s <= t0_s or tr.start_s >= t0_s + window_s:
            continue
        left = 1.0 - tr.done_fraction(t0_s)
        mass = left * tr.mass_kg
        if abs(mass) < _MIN_GANTRY_KG:
            continue
        start = max(tr.start_s, t0_s)
        out.append(
            GantryLoad(
                time_s=start - t0_s,
                mass_kg=mass,
                x_m=tr.x_m,
                y_m=tr.y_m,
                z_m=tr.z_m,
                ramp_s=min(60.0, tr.end_s - start),
                announced=announced,
            )
        )
    return sorted(out, key=lambda g: g.time_s)


@dataclass
class _CraneState:
    ready_s: float = 0.0
    x_m: float | None = None
    prior: Any = None
    prior_displacement_kg: float = math.nan
    next_index: int = 0


def _rebased(prior: Any, displacement_then_kg: float, ship_now: Any) -> Any:
    """``prior`` on the condition of ``ship_now`` (module docstring)."""
    if prior is None or not math.isfinite(prior.kg_shift_m):
        return prior
    ratio = displacement_then_kg / ship_now.displacement_kg
    dkg = prior.kg_shift_m * ratio
    gm_now = float(ship_now.gm_m)
    gm = gm_now - dkg if math.isfinite(prior.gm_m) else prior.gm_m
    # the merge gate's candidate (`merge_identified`) is a KG error of the same mass
    cand = prior.gm_candidate_m
    if math.isfinite(cand) and math.isfinite(prior.booked_gm_m):
        cand = gm_now - (prior.booked_gm_m - cand) * ratio
    return dataclasses.replace(
        prior, gm_m=gm, kg_shift_m=dkg, booked_gm_m=gm_now, gm_candidate_m=cand
    )


def _rejection_name(rejection: Any) -> str:
    """A `GMRejection` as the summary counts it: ``"taken"`` or its flags' names."""
    from controller.identification import GMRejection

    r = GMRejection(int(rejection))
    if r == GMRejection.NONE:
        return "taken"
    return "+".join(f.name.lower() for f in GMRejection if f and f in r and f.name)


def _shifted_swell(prior: Any, shift_s: float) -> Any:
    """``prior`` with its swell's time moved by ``shift_s`` (from one clock to another)."""
    if prior is None or not math.isfinite(prior.swell_time_s):
        return prior
    return dataclasses.replace(prior, swell_time_s=prior.swell_time_s + shift_s)


def _controller(name: str, sc: Scenario, prior: Any) -> Any:
    """The landing's controller, the MPC built once on its prior (`make_controller`)."""
    return make_controller(name, sc, prior=prior if name == "mpc" else None)


@dataclass(frozen=True, eq=False)
class OperationResult:
    """A plan as worked (`run_operation`).

    Attributes
    ----------
    plan : str
    controller : str
    moves : tuple of MoveRecord
        In the order they were simulated.
    conditions : tuple of LoadingCondition
        The booked condition after each move, in that order (the initial one first).
    cranes : tuple of str
    heel_t_s, heel_rad : ndarray
        Each landing's simulated heel (every `HEEL_TRACE_EVERY_S`), one segment per landing
        in simulation order, the segments separated by a nan (the windows of two cranes'
        landings overlap: each is that landing's plant).
    static_t_s, static_heel_rad, trim_rad : ndarray
        The static heel and trim of the condition at the start and at every transfer's end
        (the condition holds until the next).
    wall_time_s : float
    """

    plan: str
    controller: str
    moves: tuple[MoveRecord, ...]
    conditions: tuple[Any, ...]
    cranes: tuple[str, ...]
    heel_t_s: np.ndarray
    heel_rad: np.ndarray
    static_t_s: np.ndarray
    static_heel_rad: np.ndarray
    trim_rad: np.ndarray
    wall_time_s: float
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def alarms(self) -> list[str]:
        """Every move's alarms, ``"move[i] (crane): ..."``."""
        return [f"move[{r.index}] ({r.move.crane}): {a}" for r in self.moves for a in r.alarms]

    def summary(self) -> dict[str, Any]:
        """Moves per hour per crane, cycle time and touchdown percentiles, the cycles' sum and
        each leg's share of it (``cycle_sum_s``, ``legs_s``: summed over the moves, by
        `PHASES`), the largest heel and trim, the GM error (module docstring), the alarms."""
        per_crane = {}
        for c in self.cranes:
            rs = [r for r in self.moves if r.move.crane == c]
            span = (max(r.end_s for r in rs) - min(r.start_s for r in rs)) if rs else math.nan
            per_crane[c] = {
                "moves": len(rs),
                "span_s": span,
                "moves_per_hour": 3600.0 * len(rs) / span if rs and span > 0 else math.nan,
            }
        cycles = [r.cycle_time_s for r in self.moves]
        vtd = [
            abs(r.landing["touchdown_rel_velocity_m_s"])
            for r in self.moves
            if r.landing is not None and math.isfinite(r.landing["touchdown_rel_velocity_m_s"])
        ]
        end = max((r.end_s for r in self.moves), default=0.0)
        legs: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        for r in self.moves:
            for name, t0, t1 in r.legs:
                legs[name] += t1 - t0
        return {
            "plan": self.plan,
            "controller": self.controller,
            "moves": len(self.moves),
            "landings": sum(r.landing is not None for r in self.moves),
            "operation_s": end,
            "moves_per_hour": 3600.0 * len(self.moves) / end if end > 0 else math.nan,
            "per_crane": per_crane,
            "cycle_time_s": _pct(cycles),
            "cycle_sum_s": float(sum(cycles)),
            "legs_s": legs,
            "touchdown_abs_m_s": {**_pct(vtd), "max": max(vtd) if vtd else math.nan},
            "max_abs_heel_deg": max(
                _max_abs_deg(self.heel_rad), _max_abs_deg(self.static_heel_rad)
            ),
            "max_abs_trim_deg": _max_abs_deg(self.trim_rad),
            "early_contacts": sum(
                bool(r.landing and r.landing["early_contact"]) for r in self.moves
            ),
            "gm_error": self._gm_error(),
            "alarms": self.alarms,
            "wall_time_s": self.wall_time_s,
        }

    def _gm_error(self) -> dict[str, Any]:
        """``|identified - true| / true`` of the GM: over every move (what its crane holds on
        the condition after it; `MoveRecord.gm`), per crane, and of each landing's own fit
        (on the condition at its start)."""
        per_crane = {}
        for c in self.cranes:
            e = [abs(r.gm_error_fraction) for r in self.moves if r.move.crane == c]
            last = next((x for x in reversed(e) if math.isfinite(x)), math.nan)
            per_crane[c] = {**_pct_max(e), "last": last}
        fits = [
            abs(r.landing["identified_gm_m"] - r.landing["true_gm_m"]) / r.landing["true_gm_m"]
            for r in self.moves
            if r.landing is not None
        ]
        fates: dict[str, int] = {}
        for r in self.moves:
            if r.landing is not None and "gm_rejection" in r.landing:
                fates[r.landing["gm_rejection"]] = fates.get(r.landing["gm_rejection"], 0) + 1
        return {
            **_pct_max([abs(r.gm_error_fraction) for r in self.moves]),
            "per_crane": per_crane,
            "landing_fits": _pct_max(fits),
            "fits": dict(sorted(fates.items())),
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the summary, every move (legs, transfer, landing) and the traces."""
        return json_safe(
            {
                "summary": self.summary(),
                "moves": [
                    {
                        "index": r.index,
                        **dataclasses.asdict(r.move),
                        "start_s": r.start_s,
                        "end_s": r.end_s,
                        "cycle_time_s": r.cycle_time_s,
                        "legs": [list(leg) for leg in r.legs],
                        "transfer": dataclasses.asdict(r.transfer),
                        "landing": None if r.landing is None else dict(r.landing),
                        "gm": {**r.gm, "error_fraction": r.gm_error_fraction},
                        "alarms": list(r.alarms),
                    }
                    for r in self.moves
                ],
                "conditions": [dataclasses.asdict(c) for c in self.conditions],
                "heel": {"t_s": self.heel_t_s, "heel_rad": self.heel_rad},
                "static": {
                    "t_s": self.static_t_s,
                    "heel_rad": self.static_heel_rad,
                    "trim_rad": self.trim_rad,
                },
                "info": dict(self.info),
            }
        )

    def to_json(self, path: str | os.PathLike[str]) -> None:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.to_dict(), fh, indent=1, allow_nan=False)
            fh.write("\n")


def _pct(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": math.nan, "p95": math.nan}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p95": float(np.percentile(a, 95)),
    }


def _pct_max(values: Sequence[float]) -> dict[str, float]:
    """`_pct` of the finite values, with their max."""
    out = _pct(values)
    finite = [v for v in values if math.isfinite(v)]
    return {**out, "max": max(finite) if finite else math.nan}


def _max_abs_deg(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(np.degrees(np.max(np.abs(a)))) if a.size else math.nan


def _next_crane(
    plan: BayPlan, states: Mapping[str, _CraneState], order: Sequence[Sequence[int]]
) -> str | None:
    """The crane whose next move starts first (ties: the lower plan index)."""
    best: tuple[float, int, str] | None = None
    for c, idx in zip(plan.cranes, order, strict=True):
        st = states[c.name]
        if st.next_index >= len(idx):
            continue
        i = idx[st.next_index]
        start = max(plan.moves[i].earliest_s, st.ready_s)
        if best is None or (start, i) < best[:2]:
            best = (start, i, c.name)
    return None if best is None else best[2]


def run_operation(
    plan: BayPlan,
    *,
    controller: str = "mpc",
    seed: int | None = None,
    coordinated: bool = False,
    isolated: bool = False,
    progress: Callable[[int, int], object] | None = None,
) -> OperationResult:
    """Work ``plan`` with its cranes (module docstring).

    Parameters
    ----------
    plan : BayPlan
    controller : str
        The landings' controller, one of `sim.closed_loop.CONTROLLERS`.
    seed : int, optional
        Base seed (default the base scenario's ``sim.seed``); landing ``k`` (0-based, in
        simulation order) runs with ``seed + k``.
    coordinated : bool
        Whether the cranes share one ship state (`controller.ship_state`): every transfer of
        a landing's window is announced to it (its gantry loads ``announced``), so the MPC
        takes their moment as known and its identification subtracts their heel. Default
        False: the other cranes' transfers are unknown to it.
    isolated : bool
        Each landing without the other cranes' transfers in its window (no gantry loads;
        module docstring); not with ``coordinated``. Default False.
    progress : callable, optional
        Called after every move with (moves done, moves in the plan).

    Raises
    ------
    ConfigError
        On an unknown controller, ``coordinated`` with ``isolated``, or a condition the ship's
        tables do not cover (naming the move).

    Notes
    -----
    The plan is worked with `BLAS_THREADS` BLAS threads (restored on return).
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller: {controller!r} is not one of {', '.join(CONTROLLERS)}")
    if coordinated and isolated:
        raise ConfigError(
            "isolated: True with coordinated: True; an isolated landing has no other cranes' "
            "transfers to announce (allowed: one of them, or neither)"
        )
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
        return _work(
            plan,
            controller=controller,
            seed=seed,
            coordinated=coordinated,
            isolated=isolated,
            progress=progress,
        )


def _work(
    plan: BayPlan,
    *,
    controller: str,
    seed: int | None,
    coordinated: bool,
    isolated: bool,
    progress: Callable[[int, int], object] | None,
) -> OperationResult:
    """`run_operation`'s body (its arguments checked)."""
    wall0 = time.perf_counter()
    base = plan.scenario
    seed0 = base.sim.seed if seed is None else seed
    ship0 = base.ship
    order = [[i for i, m in enumerate(plan.moves) if m.crane == c.name] for c in plan.cranes]
    states = {c.name: _CraneState() for c in plan.cranes}
    ledger: list[Transfer] = []
    records: list[MoveRecord] = []
    conditions = [ship0.condition]
    heel_t: list[np.ndarray] = []
    heel_v: list[np.ndarray] = []
    descent_m = base.container.start_height_m
    window_s = base.sim.duration_s
    gm_factor = float(base.plant.gm_factor)
    n_landed = 0
    while (name := _next_crane(plan, states, order)) is not None:
        st = states[name]
        crane = plan.crane(name)
        i = order[[c.name for c in plan.cranes].index(name)][st.next_index]
        move = plan.moves[i]
        start = max(move.earliest_s, st.ready_s)
        from_x = move.x_m if st.x_m is None else st.x_m
        if st.x_m is None and crane.start_x_m is not None:
            from_x = crane.start_x_m
        z_cg = plan.cg_height_m(move.tier)
        alarms: list[str] = []
        landing = None
        if move.kind == "load":
            pre = cycle_legs(crane, move, from_x_m=from_x, descent_height_m=descent_m)
            t0 = start + sum(d for n, d in pre[: [n for n, _ in pre].index("landing")])
            try:
                ship = ship_at(ship0, ledger, t0, conditions=conditions)
                sc = plan.landing_scenario(move, ship).replace(
                    gantries=()
                    if isolated
                    else tuple(_gantry_loads(ledger, t0, window_s, announced=bool(coordinated))),
                    roll=dataclasses.replace(
                        base.roll, initial_heel_rad=None, initial_rate_rad_s=0.0
                    ),
                    sim=dataclasses.replace(base.sim, seed=seed0 + n_landed),
                    name=f"{plan.name}_move{i}",
                )
                if gm_factor != 1.0:
                    true_gm = plant_gm_m(ship0, gm_factor, ship)
                    sc = sc.replace(
                        plant=dataclasses.replace(base.plant, gm_factor=true_gm / ship.gm_m)
                    )
            except ConfigError as exc:
                raise ConfigError(f"move[{i}]: {exc}") from exc
            prior = _shifted_swell(_rebased(st.prior, st.prior_displacement_kg, ship), -t0)
            ctrl = _controller(controller, sc, prior)
            res = run(
                sc,
                ctrl,
                controller_name=controller,
                stop_after_contact_s=plan.settle_s,
                transfer_roll=False,
            )
            n_landed += 1
            ident = ctrl.identified if controller == "mpc" else None
            landing, leg_s, tr_start, tr_ramp, alarms = _landing_figures(res, sc, ctrl, ident)
            landing["true_gm_m"] = plant_gm_m(ship0, gm_factor, ship)
            if ident is not None:
                from controller.identification import merge_identified

                st.prior = merge_identified(
                    _rebased(st.prior, st.prior_displacement_kg, ship),
                    _shifted_swell(ident, t0),
                    ctrl.config.identification,
                )
                st.prior_displacement_kg = ship.displacement_kg
                landing["gm_rejection"] = _rejection_name(st.prior.gm_rejection)
            legs = cycle_legs(
                crane, move, from_x_m=from_x, descent_height_m=descent_m, landing_s=leg_s
            )
            transfer = Transfer(t0 + tr_start, tr_ramp, move.mass_kg, move.x_m, move.y_m, z_cg, i)
            stride = max(1, int(round(HEEL_TRACE_EVERY_S / res.dt_s)))
            heel_t += [t0 + np.asarray(res.series["t_s"][::stride]), np.array([math.nan])]
            heel_v += [np.asarray(res.series["heel_rad"][::stride]), np.array([math.nan])]
        else:
            legs = cycle_legs(crane, move, from_x_m=from_x, descent_height_m=descent_m)
            timed = _timed(start, legs)
            lift = next(leg for leg in timed if leg[0] == "lift-off")
            transfer = Transfer(
                lift[1], lift[2] - lift[1], -move.mass_kg, move.x_m, move.y_m, z_cg, i
            )
        timed = _timed(start, legs)
        ledger.append(transfer)
        try:
            cond = conditions[-1].add_mass(transfer.mass_kg, move.x_m, move.y_m, z_cg)
            after = ship0.with_condition(cond)
            after.static_heel_rad(0.0)
        except ConfigError as exc:
            raise ConfigError(f"move[{i}]: the ship's condition after it: {exc}") from exc
        conditions.append(cond)
        held = _rebased(st.prior, st.prior_displacement_kg, after)
        gm = {
            "booked_m": float(after.gm_m),
            "true_m": plant_gm_m(ship0, gm_factor, after),
            "identified_m": math.nan if held is None else float(held.gm_m),
            "identified_std_m": math.nan if held is None else float(held.gm_std_m),
        }
        records.append(
            MoveRecord(
                index=i,
                move=move,
                start_s=start,
                end_s=timed[-1][2],
                legs=timed,
                transfer=transfer,
                landing=landing,
                alarms=tuple(alarms),
                gm=gm,
            )
        )
        st.ready_s, st.x_m, st.next_index = timed[-1][2], move.x_m, st.next_index + 1
        if progress is not None:
            progress(len(records), len(plan.moves))
    static_t = np.array([0.0, *sorted(tr.end_s for tr in ledger)])
    ships = [ship_at(ship0, ledger, t, conditions=conditions) for t in static_t]
    return OperationResult(
        plan=plan.name,
        controller=controller,
        moves=tuple(records),
        conditions=tuple(conditions),
        cranes=tuple(c.name for c in plan.cranes),
        heel_t_s=np.concatenate(heel_t) if heel_t else np.zeros(0),
        heel_rad=np.concatenate(heel_v) if heel_v else np.zeros(0),
        static_t_s=static_t,
        static_heel_rad=np.array([s.static_heel_rad(0.0) for s in ships]),
        trim_rad=np.array([s.static_trim_rad for s in ships]),
        wall_time_s=time.perf_counter() - wall0,
        info={
            "seed": seed0,
            "source": plan.source,
            "settle_s": plan.settle_s,
            "coordinated": bool(coordinated),
            "isolated": bool(isolated),
        },
    )


def _landing_figures(
    res: Any, sc: Scenario, ctrl: Any, ident: Any
) -> tuple[dict[str, Any], float, float, float, list[str]]:
    """A landing's figures, its leg (to the release), its transfer (start after the landing's
    start, ramp) and its alarms (``ident``: what the MPC identified, or None)."""
    m = res.metrics
    end = float(res.series["t_s"][-1])
    alarms = []
    if not m.landed:
        alarms.append("not landed")
    if m.early_contact:
        alarms.append("early contact")
    if m.dropped_load:
        alarms.append("dropped load")
    if not m.released:
        alarms.append("not released within the simulated time")
    leg = m.release_time_s if math.isfinite(m.release_time_s) else end
    touch = m.landing_time_s if math.isfinite(m.landing_time_s) else leg
    ramp = m.transfer_duration_s if math.isfinite(m.transfer_duration_s) else max(0.0, leg - touch)
    fallbacks = int(m.fallback_steps)
    if fallbacks:
        alarms.append(f"{fallbacks} fallback steps")
    if ident is not None and int(ident.alarm):
        alarms.append(f"identification: {ident.alarm.name or int(ident.alarm)}")
    figures = {
        "landed": bool(m.landed),
        "touchdown_rel_velocity_m_s": float(m.touchdown_rel_velocity_m_s),
        "landing_time_s": float(m.landing_time_s),
        "transfer_duration_s": float(m.transfer_duration_s),
        "release_time_s": float(m.release_time_s),
        "early_contact": bool(m.early_contact),
        "dropped_load": bool(m.dropped_load),
        "statuses": dict(m.status_counts),
        "gantry_loads": len(sc.gantries),
        "booked_gm_m": float(sc.ship.gm_m),
        "model_gm_m": float(getattr(ctrl, "model_ship", sc.ship).gm_m),
        "identified_gm_m": math.nan if ident is None else float(ident.gm_fit_m),
        "identified_gm_std_m": math.nan if ident is None else float(ident.gm_fit_std_m),
        "wall_time_s": float(res.wall_time_s),
    }
    return figures, float(leg), float(touch), float(min(ramp, 60.0)), alarms


def _plot_gm(ax: Any, result: OperationResult) -> None:
    """The GM after every move against the time its transfer ended: booked and the plant's
    (steps), each crane's identified (markers, with its std as error bars)."""
    by_time = sorted(result.moves, key=lambda r: r.transfer.end_s)
    t = [r.transfer.end_s for r in by_time]
    ax.step(
        t,
        [r.gm["booked_m"] for r in by_time],
        where="post",
        lw=0.8,
        color="0.5",
        ls="--",
        label="booked",
    )
    ax.step(
        t, [r.gm["true_m"] for r in by_time], where="post", lw=1.0, color="k", label="plant (true)"
    )
    for k, crane in enumerate(result.cranes):
        rs = [r for r in by_time if r.move.crane == crane]
        ax.errorbar(
            [r.transfer.end_s for r in rs],
            [r.gm["identified_m"] for r in rs],
            yerr=[r.gm["identified_std_m"] for r in rs],
            fmt="o",
            ms=2.5,
            lw=0.6,
            color=f"C{k}",
            label=f"identified ({crane})",
        )
    g = result.summary()["gm_error"]
    ax.set_ylabel("GM [m]")
    ax.set_title(
        f"identified GM against the plant's: |error| p95 {100.0 * g['p95']:.1f} %, max "
        f"{100.0 * g['max']:.1f} % (over {g['n']} moves)",
        fontsize=9,
        loc="left",
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
    ax.grid(True, alpha=0.3)


#: Colours of the timeline's legs, by group.
_LEG_COLOURS: dict[str, str] = {
    "gantry": "#bbbbbb",
    "pick-up": "#8c6d31",
    "set-down": "#c7a36b",
    "hoist": "#3182bd",
    "lower": "#9ecae1",
    "trolley out": "#fdae6b",
    "trolley back": "#fdd0a2",
    "landing": "#d62728",
    "lock": "#9467bd",
    "lift-off": "#2ca02c",
}


def plot_operation(result: OperationResult, path: str | os.PathLike[str] | None = None) -> Any:
    """The operation against time: heel (and static trim) above, the GM (booked, the plant's,
    each crane's identified, `MoveRecord.gm`) in the middle, each crane's legs below.

    The heel is each landing's simulated heel (`OperationResult.heel_rad`) over the static
    heel of the condition; the trim is static. Each crane's row shows its legs in
    colour (`PHASES`; the landings red, a discharge's lift-off green) and a marker at every
    load's touchdown, its size the touchdown speed. matplotlib is imported here only.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    n = len(result.cranes)
    fig, (ax_h, ax_g, ax_c) = plt.subplots(
        3,
        1,
        sharex=True,
        figsize=(14, 6.5 + 0.6 * n),
        height_ratios=[2.0, 1.3, 0.5 + 0.5 * n],
        layout="constrained",
    )
    _plot_gm(ax_g, result)
    ax_h.plot(
        result.heel_t_s, np.degrees(result.heel_rad), lw=0.7, color="k", label="heel (landings)"
    )
    ax_h.step(
        result.static_t_s,
        np.degrees(result.static_heel_rad),
        where="post",
        lw=1.0,
        color="tab:red",
        label="static heel",
    )
    ax_h.step(
        result.static_t_s,
        np.degrees(result.trim_rad),
        where="post",
        lw=1.0,
        color="tab:blue",
        label="static trim (+ bow down)",
    )
    ax_h.axhline(0.0, color="0.6", lw=0.5)
    ax_h.set_ylabel("angle [deg]")
    ax_h.legend(loc="upper left", fontsize=8, frameon=False)
    ax_h.grid(True, alpha=0.3)
    for row, crane in enumerate(result.cranes):
        for r in result.moves:
            if r.move.crane != crane:
                continue
            for name, t0, t1 in r.legs:
                if t1 > t0:
                    ax_c.broken_barh(
                        [(t0, t1 - t0)], (row - 0.4, 0.8), color=_LEG_COLOURS[name], lw=0
                    )
            if r.landing is not None and math.isfinite(r.landing["touchdown_rel_velocity_m_s"]):
                v = abs(r.landing["touchdown_rel_velocity_m_s"])
                ax_c.plot(r.transfer.start_s, row, "kv", ms=3.0 + 200.0 * min(v, 0.1))
    ax_c.set_yticks(range(n), result.cranes)
    ax_c.set_ylim(-0.6, n - 0.4)
    ax_c.invert_yaxis()
    ax_c.set_xlabel("operation time [s]")
    seen = dict.fromkeys(_LEG_COLOURS)
    handles = [Patch(color=_LEG_COLOURS[k], label=k) for k in seen]
    ax_c.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False
    )
    s = result.summary()
    fig.suptitle(
        f"{result.plan} / {result.controller}: {s['moves']} moves in {s['operation_s'] / 60:.1f} "
        f"min, max |heel| {s['max_abs_heel_deg']:.2f} deg, |v_td| max "
        f"{s['touchdown_abs_m_s']['max']:.3f} m/s (v = touchdown)",
        fontsize=10,
    )
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
