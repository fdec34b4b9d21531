"""Landing metrics: one implementation, and the definitions, for sim, benchmarks and tests.

Definitions (all from the plant's true signals, not the sensors):

* **first contact**: the first plant step with gap <= 0 (gap = container bottom minus landing
  surface); the contact instant and the velocities are interpolated linearly within that step.
* **touchdown relative velocity**: container minus deck vertical velocity at first contact,
  m/s (negative: closing).
* **landing time**: scenario start to first contact; **time-optimal**: the descent of the start
  height (container bottom above the landing surface at t = 0) from rest to rest under the
  hoist's speed and acceleration limits (`time_optimal_descent_s`); their ratio.
* **min gap**: the smallest true gap while the controller's phase was ``APPROACH`` (or, if it
  never left it, before first contact); it is <= 0 exactly when contact came early.
* **early contact**: first contact while the controller's last command was in ``APPROACH``.
* **transfer before contact**: how long before first contact the controller entered
  ``LOAD_TRANSFER`` (a false touchdown detection), s; 0 if it did not.
* **dropped load**: the rope force reaching zero while the container is more than 1 cm above the
  landing surface (any time in the run).
* **peak contact force**: largest contact force over the run, N.
* **load transferred**: at the first step after first contact at which the rope force is at
  or below the transfer threshold, ``TRANSFER_FORCE_FRACTION`` (2 %) of the container's
  weight; the largest rope force after that instant is reported too (re-tension by a rolling
  deck; a real re-lift shows as a gap and in ``dropped_load``).
* **released** (the spreader's release; the one definition sim, benchmarks and plots use):
  twistlocks open and rope slack, i.e. the first plant step at which the controller's command
  is in phase ``RELEASED`` (it opens the twistlocks) and the rope force is at or below the
  transfer threshold (``TRANSFER_FORCE_FRACTION`` of the weight). A controller that reports
  ``RELEASED`` on a rope still loaded is released when the rope goes slack after it. After the
  release: the largest rope force (**rope force after release**) and the time the rope carries
  more than ``RETENSION_FORCE_FRACTION`` of the container's weight (**re-tension time**): a
  released container whose rope takes load again as the deck rolls away under the hook. Also
  the rope paid out after release (**pay-out after release**, the largest increase of the
  unstretched rope length over its value at release): the slack a controller gives, and a hook
  that keeps running down after the load is on deck.
* **descent start**: the run's start, t = 0: the container hangs at rest at its start height
  and the controller lowers it from its first step.
* **cycle time**: descent start to the release, s (nan if not released); the crane's moves per
  hour follow from it.
* **transfer duration**: touchdown (first contact, interpolated as above) to the load
  transferred (rope force at or below the transfer threshold), s (nan if not transferred).
* **residual roll**: the largest ``|heel - heel_static|`` over one natural roll period (of the
  plant, at the new static heel) starting when the load is transferred; ``heel_static`` is the
  plant's static heel with the container's weight on the deck and every other load applied.
  If the run ends earlier, the window is shorter (reported).
* **roll the transfer caused** (`transfer_caused_roll`, on request: it takes a second, plant-only
  run): the run's roll deviation about the new static heel, minus the roll the ship would
  have had with no transfer, over the residual-roll window; both as deviations from their own
  equilibria: ``(heel - heel_static) - (heel_free - heel_free_static)``. The free run is a
  twin of the run (same scenario, seed, swell, other gantries) whose hoist holds the
  container at its start height, so it never lands; ``heel_free_static`` is the plant's static
  heel without the container. Its largest magnitude is **caused roll**; the twin's largest
  ``|heel_free - heel_free_static|`` over the same window is the **free roll** (the rest of the
  residual). In the linear roll the two deviations add sample by sample (superposition), so
  the residual roll is at most their sum; an instant transfer of a heel change ``D`` causes
  ``|D|``, a transfer shaped to the roll period (ZV, a ramp of one period) about none.
* **command violations**: commands that are non-finite, beyond the speed limit or change by more
  than the acceleration limit in one period; **jerk violations**: changes of that change beyond
  the controller's jerk limit (from the third command on; only for controllers that have one).
* **step time** / **solve time**: ``Command.step_time_s`` / ``solve_time_s`` over the steps
  that solved a QP (``solve_time_s > 0``): median, p99, max, in microseconds, and their count
  ``n``. A step without a solve (before the first, after the landing, a baseline's) takes a
  few microseconds and would pull the median down; those are in **step time, all steps**
  (``step_time_all_us``, every step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.interface import Phase, Status
from ship_model.constants import G_M_S2
from ship_model.errors import require_range
from sim.serialize import json_safe

if TYPE_CHECKING:
    from controller.interface import Command, Measurement
    from sim.closed_loop import SimResult
    from sim.scenario import Scenario

__all__ = [
    "DROPPED_LOAD_GAP_M",
    "RETENSION_FORCE_FRACTION",
    "TRANSFER_FORCE_FRACTION",
    "Metrics",
    "TimeStats",
    "TransferRoll",
    "compute_metrics",
    "split_residual_roll",
    "time_optimal_descent_s",
    "transfer_caused_roll",
]

#: Gap above which a slack rope counts as a dropped load, m.
DROPPED_LOAD_GAP_M: float = 0.01
#: Rope force, as a fraction of the container's weight, below which the load counts as on deck.
TRANSFER_FORCE_FRACTION: float = 0.02
#: Rope force, as a fraction of the container's weight, above which a released rope re-tensions.
RETENSION_FORCE_FRACTION: float = 0.10


def time_optimal_descent_s(height_m: float, max_speed_m_s: float, max_accel_m_s2: float) -> float:
    """Shortest rest-to-rest descent of ``height_m`` under speed and acceleration limits, s.

    Trapezoid profile ``h/v + v/a`` when ``h >= v**2/a`` (the top speed is reached), else the
    triangle ``2*sqrt(h/a)``.
    """
    h = require_range("height_m", height_m, 0.0, None)
    v = require_range("max_speed_m_s", max_speed_m_s, 0.0, None, low_inclusive=False)
    a = require_range("max_accel_m_s2", max_accel_m_s2, 0.0, None, low_inclusive=False)
    if h >= v * v / a:
        return h / v + v / a
    return 2.0 * math.sqrt(h / a)


@dataclass(frozen=True)
class TimeStats:
    """Median, p99 and max of a set of durations, in microseconds (nan if empty)."""

    median: float
    p99: float
    max: float
    n: int

    @classmethod
    def from_seconds(cls, values_s: Sequence[float] | np.ndarray) -> TimeStats:
        a = np.asarray(values_s, dtype=float) * 1e6
        if a.size == 0:
            return cls(math.nan, math.nan, math.nan, 0)
        return cls(float(np.median(a)), float(np.percentile(a, 99)), float(np.max(a)), int(a.size))


@dataclass(frozen=True)
class Metrics:
    """The metrics of one closed-loop run (see the module docstring)."""

    landed: bool
    touchdown_rel_velocity_m_s: float
    landing_time_s: float
    time_optimal_s: float
    landing_time_ratio: float
    min_gap_m: float
    early_contact: bool
    transfer_before_contact_s: float
    dropped_load: bool
    peak_contact_force_n: float
    transferred: bool
    transfer_time_s: float
    rope_force_after_transfer_max_n: float
    residual_roll_deg: float
    residual_roll_window_s: float
    static_heel_final_deg: float
    step_time_us: TimeStats
    solve_time_us: TimeStats
    step_time_all_us: TimeStats
    command_violations: int = 0
    fallback_steps: int = 0
    status_counts: dict[str, int] = field(default_factory=dict)
    released: bool = False
    release_time_s: float = math.nan
    rope_force_after_release_max_n: float = math.nan
    rope_retension_s: float = 0.0
    jerk_violations: int = 0
    payout_after_release_m: float = math.nan
    transfer_duration_s: float = math.nan
    cycle_time_s: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (nan -> None)."""
        return json_safe(asdict(self))


def compute_metrics(
    *,
    t_s: np.ndarray,
    gap_m: np.ndarray,
    rel_velocity_m_s: np.ndarray,
    rope_force_n: np.ndarray,
    contact_force_n: np.ndarray,
    heel_rad: np.ndarray,
    tick_step: np.ndarray,
    tick_phase: np.ndarray,
    tick_status: np.ndarray,
    tick_fallback: np.ndarray,
    step_time_s: np.ndarray,
    solve_time_s: np.ndarray,
    container_mass_kg: float,
    start_height_m: float,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    static_heel_final_rad: float,
    roll_period_s: float,
    command_violations: int = 0,
    jerk_violations: int = 0,
    rope_length_m: np.ndarray | None = None,
) -> Metrics:
    """Metrics from the plant's true series (per plant step) and the controller ticks.

    Parameters
    ----------
    t_s, gap_m, rel_velocity_m_s, rope_force_n, contact_force_n, heel_rad : ndarray, shape (n,)
        Plant series at every plant step.
    tick_step : ndarray of int, shape (m,)
        Plant step at which each controller command took effect.
    tick_phase, tick_status, tick_fallback : ndarray, shape (m,)
        The commands' phase, status and fallback flag.
    step_time_s, solve_time_s : ndarray, shape (m,)
        The commands' ``step_time_s`` and ``solve_time_s``.
    container_mass_kg, start_height_m, max_speed_m_s, max_accel_m_s2 : float
        For the transfer threshold and the time-optimal descent.
    static_heel_final_rad, roll_period_s : float
        The plant's final static heel (container on deck) and its roll period there.
    command_violations, jerk_violations : int
        Counted by the closed loop (see the module docstring).
    rope_length_m : ndarray, shape (n,), optional
        Unstretched rope length per plant step (for the pay-out after release).
    """
    t = np.asarray(t_s, dtype=float)
    gap = np.asarray(gap_m, dtype=float)
    relv = np.asarray(rel_velocity_m_s, dtype=float)
    rope = np.asarray(rope_force_n, dtype=float)
    fc = np.asarray(contact_force_n, dtype=float)
    heel = np.asarray(heel_rad, dtype=float)
    ticks = np.asarray(tick_step, dtype=int)
    phases = np.asarray(tick_phase, dtype=int)

    t_opt = time_optimal_descent_s(start_height_m, max_speed_m_s, max_accel_m_s2)
    contact = np.flatnonzero(gap <= 0.0)
    landed = contact.size > 0
    if landed:
        kc = int(contact[0])
        if kc > 0 and gap[kc - 1] > gap[kc]:
            f = gap[kc - 1] / (gap[kc - 1] - gap[kc])
            t_land = float(t[kc - 1] + f * (t[kc] - t[kc - 1]))
            v_td = float(relv[kc - 1] + f * (relv[kc] - relv[kc - 1]))
        else:
            t_land, v_td = float(t[kc]), float(relv[kc])
    else:
        kc = gap.size
        t_land, v_td = math.nan, math.nan

    # phase of the command in force at each plant step
    def phase_at(k: int) -> int:
        i = int(np.searchsorted(ticks, k, side="right")) - 1
        return int(phases[i]) if i >= 0 else int(Phase.APPROACH)

    early = landed and phase_at(kc) == int(Phase.APPROACH)
    not_approach = np.flatnonzero(phases != int(Phase.APPROACH))
    k_end_approach = int(ticks[not_approach[0]]) if not_approach.size else kc
    k_end = min(k_end_approach, kc) if not early else kc + 1
    min_gap = float(np.min(gap[: max(k_end, 1)]))

    k_transfer_phase = np.flatnonzero(phases >= int(Phase.LOAD_TRANSFER))
    t_phase = (
        float(t[min(int(ticks[k_transfer_phase[0]]), t.size - 1)])
        if k_transfer_phase.size
        else math.inf
    )
    t_ref = t_land if landed else float(t[-1])
    before = max(0.0, t_ref - t_phase) if math.isfinite(t_phase) else 0.0

    dropped = bool(np.any((rope <= 0.0) & (gap > DROPPED_LOAD_GAP_M)))
    peak = float(np.max(fc)) if fc.size else 0.0

    thresh = TRANSFER_FORCE_FRACTION * container_mass_kg * G_M_S2
    transferred = False
    t_tr = math.nan
    rope_after_transfer = math.nan
    resid = math.nan
    window = 0.0
    if landed:
        below = np.flatnonzero(rope[kc:] <= thresh)
        if below.size:
            k_tr = kc + int(below[0])
            transferred = True
            t_tr = float(t[k_tr])
            rope_after_transfer = float(np.max(rope[k_tr:]))
            t_stop = t_tr + roll_period_s
            sel = (t >= t_tr) & (t <= t_stop)
            resid = math.degrees(float(np.max(np.abs(heel[sel] - static_heel_final_rad))))
            window = float(min(t_stop, t[-1]) - t_tr)

    t_rel, rope_rel, retension, payout = math.nan, math.nan, 0.0, math.nan
    k_rel = _release_step(ticks, phases, rope, thresh)
    if k_rel is not None:
        t_rel = float(t[k_rel])
        rope_rel = float(np.max(rope[k_rel:]))
        dt = float(t[1] - t[0]) if t.size > 1 else 0.0
        w = container_mass_kg * G_M_S2
        retension = float(np.sum(rope[k_rel:] > RETENSION_FORCE_FRACTION * w)) * dt
        if rope_length_m is not None:
            length = np.asarray(rope_length_m, dtype=float)
            payout = float(np.max(length[k_rel:]) - length[k_rel])

    solved = np.asarray(solve_time_s, dtype=float) > 0.0
    statuses = np.asarray(tick_status, dtype=int)
    counts = {Status(s).name: int(np.sum(statuses == s)) for s in np.unique(statuses)}
    return Metrics(
        landed=bool(landed),
        touchdown_rel_velocity_m_s=v_td,
        landing_time_s=t_land,
        time_optimal_s=t_opt,
        landing_time_ratio=t_land / t_opt if landed and t_opt > 0 else math.nan,
        min_gap_m=min_gap,
        early_contact=bool(early),
        transfer_before_contact_s=before,
        dropped_load=dropped,
        peak_contact_force_n=peak,
        transferred=transferred,
        transfer_time_s=t_tr,
        rope_force_after_transfer_max_n=rope_after_transfer,
        residual_roll_deg=resid,
        residual_roll_window_s=window,
        static_heel_final_deg=math.degrees(static_heel_final_rad),
        step_time_us=TimeStats.from_seconds(np.asarray(step_time_s)[solved]),
        solve_time_us=TimeStats.from_seconds(np.asarray(solve_time_s)[solved]),
        step_time_all_us=TimeStats.from_seconds(step_time_s),
        command_violations=int(command_violations),
        fallback_steps=int(np.sum(np.asarray(tick_fallback, dtype=bool))),
        status_counts=counts,
        released=k_rel is not None,
        release_time_s=t_rel,
        rope_force_after_release_max_n=rope_rel,
        rope_retension_s=retension,
        jerk_violations=int(jerk_violations),
        payout_after_release_m=payout,
        transfer_duration_s=t_tr - t_land if transferred else math.nan,
        cycle_time_s=t_rel - float(t[0]) if k_rel is not None else math.nan,
    )


def _release_step(
    ticks: np.ndarray, phases: np.ndarray, rope_force_n: np.ndarray, slack_n: float
) -> int | None:
    """The plant step of the release (module docstring): from the first command in phase
    ``RELEASED`` on, the first step with the rope force at or below ``slack_n``; None if none."""
    released = np.flatnonzero(phases == int(Phase.RELEASED))
    if not released.size or rope_force_n.size == 0:
        return None
    k_open = min(int(ticks[released[0]]), rope_force_n.size - 1)
    slack = np.flatnonzero(rope_force_n[k_open:] <= slack_n)
    return k_open + int(slack[0]) if slack.size else None


@dataclass(frozen=True)
class TransferRoll:
    """The residual roll split into the part the transfer caused and the free roll (degrees).

    Attributes
    ----------
    residual_roll_deg : float
        ``max |heel - heel_static|`` over the window (`Metrics.residual_roll_deg`).
    caused_roll_deg : float
        ``max |(heel - heel_static) - (heel_free - heel_free_static)|`` over the window.
    free_roll_deg : float
        ``max |heel_free - heel_free_static|`` over the window: the roll with no transfer.
    window_s : float
        The window's length, s (one roll period, shorter if a run ends before).
    """

    residual_roll_deg: float
    caused_roll_deg: float
    free_roll_deg: float
    window_s: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (nan -> None)."""
        return json_safe(asdict(self))


def split_residual_roll(
    *,
    t_s: np.ndarray,
    heel_rad: np.ndarray,
    free_heel_rad: np.ndarray,
    transfer_time_s: float,
    window_s: float,
    static_heel_rad: float,
    free_static_heel_rad: float,
) -> TransferRoll:
    """The split of the module docstring from the run's and the free twin's heel series.

    Parameters
    ----------
    t_s, heel_rad, free_heel_rad : ndarray, shape (n,)
        Time, the run's heel and the free twin's heel at the same plant steps (the twin may be
        longer; it is cut to ``n``).
    transfer_time_s, window_s : float
        The window: ``[transfer_time_s, transfer_time_s + window_s]``, s.
    static_heel_rad, free_static_heel_rad : float
        The static heels the run and the twin roll about, rad.

    Returns
    -------
    TransferRoll
        All nan if the load was not transferred (``transfer_time_s`` nan).
    """
    t = np.asarray(t_s, dtype=float)
    heel = np.asarray(heel_rad, dtype=float)
    free = np.asarray(free_heel_rad, dtype=float)
    if free.size < t.size:
        raise ValueError(
            f"free_heel_rad: {free.size} samples, the run has {t.size}: the twin must cover it"
        )
    if not math.isfinite(transfer_time_s):
        return TransferRoll(math.nan, math.nan, math.nan, 0.0)
    sel = (t >= transfer_time_s) & (t <= transfer_time_s + window_s)
    own = heel[sel] - static_heel_rad
    rest = free[: t.size][sel] - free_static_heel_rad
    return TransferRoll(
        residual_roll_deg=math.degrees(float(np.max(np.abs(own)))),
        caused_roll_deg=math.degrees(float(np.max(np.abs(own - rest)))),
        free_roll_deg=math.degrees(float(np.max(np.abs(rest)))),
        window_s=float(min(transfer_time_s + window_s, t[-1]) - transfer_time_s),
    )


class _HoldHoist:
    """The free twin's controller: the hoist held (speed 0), the container never lands."""

    def reset(self) -> None:
        return None

    def step(self, measurement: Measurement) -> Command:
        from controller.interface import Command

        return Command(hoist_speed_ref_m_s=0.0, phase=Phase.APPROACH, status=Status.OK)


def transfer_caused_roll(result: SimResult, scenario: Scenario) -> TransferRoll:
    """The roll the transfer caused in ``result`` (a run of ``scenario``), from a free twin.

    Runs the twin of the module docstring (the plant with the hoist held, the scenario's
    faults off: they act on sensors, drive and solver, not on the ship) and splits the
    residual roll over the run's residual-roll window (`split_residual_roll`).

    Parameters
    ----------
    result : SimResult
        A run of ``scenario`` (`sim.closed_loop.run`).
    scenario : Scenario
        The scenario it ran.
    """
    from sim.closed_loop import run
    from sim.faults import FaultConfig

    m = result.metrics
    if not m.transferred:
        return TransferRoll(math.nan, math.nan, math.nan, 0.0)
    twin = run(scenario, _HoldHoist(), controller_name="hold", faults=FaultConfig())
    if twin.metrics.landed:
        raise ValueError(
            f"{scenario.name}: the free twin's container touched the deck at "
            f"{twin.metrics.landing_time_s:.2f} s with the hoist held; no free roll to compare"
        )
    free_static_deg = float(twin.info["hanging_static_heel_final_deg"])
    return split_residual_roll(
        t_s=result.series["t_s"],
        heel_rad=result.series["heel_rad"],
        free_heel_rad=twin.series["heel_rad"],
        transfer_time_s=m.transfer_time_s,
        window_s=float(result.info["roll_period_s"]),
        static_heel_rad=math.radians(m.static_heel_final_deg),
        free_static_heel_rad=math.radians(free_static_deg),
    )
