"""Landing metrics: one implementation, and the definitions, for sim, benchmarks and tests.

Definitions (all from the plant's true signals, not the sensors):

* **first contact**: the first plant step with gap <= 0 (gap = container bottom minus landing
  surface); the contact instant and the velocities are interpolated linearly within that step.
* **touchdown relative velocity**: container minus deck vertical velocity at first contact,
  m/s (negative: closing).
* **landing time**: scenario start (or the descent's start, after
  ``sim.observe_before_descent_s``) to first contact; **time-optimal**: the descent of the start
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
  weight, and after which the rope does not take the weight back before the release (more
  than ``TAKEN_BACK_FORCE_FRACTION``, half of it: a bang-bang transfer lets the rope go slack
  and takes the weight back before its last step); the largest rope force after that instant
  is reported too (re-tension by a rolling deck; a real re-lift shows as a gap and in
  ``dropped_load``).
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
* **descent start**: the run's start, t = 0, or the end of the hold
  (``sim.observe_before_descent_s``): the container hangs at rest at its start height and the
  controller lowers it from its first step.
* **cycle time**: descent start to the release, s (nan if not released); the crane's moves per
  hour follow from it.
* **transfer duration**: touchdown (first contact, interpolated as above) to the load
  transferred (rope force at or below the transfer threshold), s (nan if not transferred).
* **residual roll**: the largest ``|heel - heel_static|`` over one natural roll period (of the
  plant, at the new static heel) starting when the load is transferred; ``heel_static`` is the
  plant's static heel with the container's weight on the deck and every other load applied.
  If the run ends earlier, the window is shorter (reported).
* **roll the transfer caused** (in every run's metrics, from a plant-only free twin,
  `free_heel_rad`): the run's roll deviation about the new static heel, minus the roll the
  ship would have had with no transfer, over the residual-roll window; both as deviations from
  their own equilibria: ``(heel - heel_static) - (heel_free - heel_free_static)``. The free
  twin is the run's plant (same scenario, seed, swell, other gantries) with the container
  held at its start height, so it never lands; ``heel_free_static`` is the plant's static
  heel without the container. Its largest magnitude is **caused roll** (``caused_roll_deg``);
  the twin's largest ``|heel_free - heel_free_static|`` over the same window is the **free
  roll** (``free_roll_deg``, the rest of the residual). In the linear roll the two deviations
  add sample by sample (superposition), so the residual roll is at most their sum, and the
  roll a transfer causes does not depend on the roll already present (swell, free roll). An
  instant transfer of a heel change ``D`` (**heel change**, ``heel_change_deg``: the loaded
  minus the hanging static heel) causes ``|D|``, a transfer shaped to the roll period (ZV, a
  ramp of one period) about none; ``caused_roll_fraction`` is caused roll over ``|D|``.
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

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.interface import Phase, Status
from ship_model.constants import G_M_S2
from ship_model.errors import require_range
from sim.serialize import json_safe

if TYPE_CHECKING:
    from sim.closed_loop import SimResult
    from sim.plant import PlantParams
    from sim.scenario import Scenario

__all__ = [
    "DROPPED_LOAD_GAP_M",
    "RETENSION_FORCE_FRACTION",
    "TRANSFER_FORCE_FRACTION",
    "Metrics",
    "TimeStats",
    "TransferRoll",
    "compute_metrics",
    "free_heel_rad",
    "split_residual_roll",
    "time_optimal_descent_s",
    "transfer_caused_roll",
    "with_transfer_roll",
]

logger = logging.getLogger(__name__)

#: Gap above which a slack rope counts as a dropped load, m.
DROPPED_LOAD_GAP_M: float = 0.01
#: Rope force, as a fraction of the container's weight, below which the load counts as on deck.
TRANSFER_FORCE_FRACTION: float = 0.02
#: Rope force, as a fraction of the container's weight, above which a released rope re-tensions.
RETENSION_FORCE_FRACTION: float = 0.10
#: Rope force, as a fraction of the container's weight, above which the rope has taken the
#: weight back on deck before the release (a bang-bang transfer's dip): the load counts as
#: transferred only after the last such instant. A monotone transfer's rope, re-tensioned by the
#: rolling deck before its release, stays far below it.
TAKEN_BACK_FORCE_FRACTION: float = 0.5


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
    caused_roll_deg: float = math.nan
    free_roll_deg: float = math.nan
    heel_change_deg: float = math.nan
    caused_roll_fraction: float = math.nan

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
    descent_start_s: float = 0.0,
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
    descent_start_s : float, optional
        When the descent started (s; the landing time counts from it).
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
    k_rel = _release_step(ticks, phases, rope, thresh)
    if landed:
        k_from = kc + _after_taken_back(
            rope[kc : (k_rel if k_rel is not None else rope.size - 1) + 1],
            taken_back_n=TAKEN_BACK_FORCE_FRACTION * container_mass_kg * G_M_S2,
            slack_n=thresh,
        )
        below = np.flatnonzero(rope[k_from:] <= thresh)
        if below.size:
            k_tr = k_from + int(below[0])
            transferred = True
            t_tr = float(t[k_tr])
            rope_after_transfer = float(np.max(rope[k_tr:]))
            t_stop = t_tr + roll_period_s
            sel = (t >= t_tr) & (t <= t_stop)
            resid = math.degrees(float(np.max(np.abs(heel[sel] - static_heel_final_rad))))
            window = float(min(t_stop, t[-1]) - t_tr)

    t_rel, rope_rel, retension, payout = math.nan, math.nan, 0.0, math.nan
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
        landing_time_s=t_land - descent_start_s,
        time_optimal_s=t_opt,
        landing_time_ratio=(t_land - descent_start_s) / t_opt if landed and t_opt > 0 else math.nan,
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
        cycle_time_s=t_rel - float(t[0]) - descent_start_s if k_rel is not None else math.nan,
    )


def _after_taken_back(rope_force_n: np.ndarray, *, taken_back_n: float, slack_n: float) -> int:
    """The index after the last sample above ``taken_back_n`` that follows a sample at or below
    ``slack_n`` (the rope slack, then taking the weight back); 0 if none."""
    slack = np.flatnonzero(rope_force_n <= slack_n)
    if not slack.size:
        return 0
    loaded = np.flatnonzero(rope_force_n[slack[0] :] > taken_back_n)
    return int(slack[0]) + int(loaded[-1]) + 1 if loaded.size else 0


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


#: Step of the free twin's integration (s): the ship alone (roll and heave; the container held
#: at its start height, off the deck, moves nothing), so the rope's stiff mode that sets the
#: plant's 1 ms step is not integrated. RK4 at 20 ms on a 13-21 s roll, interpolated linearly
#: to the plant's steps: the heel within 1.1e-5 deg of the full plant's with the hoist held on
#: the bundled scenarios (tests/sim/test_metrics.py), at about 1/25 of its cost.
FREE_TWIN_STEP_S: float = 0.02


def free_heel_rad(params: PlantParams, scenario: Scenario, t_s: np.ndarray) -> np.ndarray:
    """The heel (rad) the plant would have at the times ``t_s`` with no transfer: the free twin.

    The plant of ``params`` (same swell, same other gantries' loads, same initial roll) with the
    container held at its start height: with no contact force the roll and heave equations do
    not involve the container or the rope, so the twin integrates the ship's four states alone
    (the plant's own derivative, `sim.plant`'s kernel, its container states frozen) by RK4 at
    `FREE_TWIN_STEP_S` (a whole number of plant steps), the swell moment sampled as the
    plant samples it, and interpolates linearly to ``t_s``.

    Parameters
    ----------
    params : PlantParams
        The run's plant (`sim.plant.build_plant`).
    scenario : Scenario
        The run's scenario (its initial state).
    t_s : ndarray, shape (n,)
        Times from 0 (s), increasing.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        If the deck rises to the held container (the twin would land: no free roll to compare).
    """
    from sim.plant import initial_state, kernel

    K = kernel(params)
    dt = params.dt_s
    n_sub = max(1, int(round(FREE_TWIN_STEP_S / dt)))
    h = n_sub * dt
    t = np.asarray(t_s, dtype=float)
    n_steps = int(math.ceil((float(t[-1]) if t.size else 0.0) / h - 1e-9)) + 1
    sw = params.swell_half_step_n_m
    nsw = len(sw) if sw is not None else 0
    x = initial_state(scenario, params).vector()
    frozen = x[4:]
    deriv, forces = K.deriv, K.forces
    heel = [x[0]]
    ship = x[:4]

    def d(s: list[float], time_s: float, msw: float) -> list[float]:
        return deriv(s + frozen, time_s, msw, 0.0)[:4]

    for j in range(n_steps):
        t0 = j * h
        if nsw:
            i0 = min(2 * j * n_sub, nsw - 1)
            m0 = sw[i0]  # type: ignore[index]
            m1 = sw[min(i0 + n_sub, nsw - 1)]  # type: ignore[index]
            m2 = sw[min(i0 + 2 * n_sub, nsw - 1)]  # type: ignore[index]
        else:
            m0 = m1 = m2 = 0.0
        k1 = d(ship, t0, m0)
        k2 = d([a + 0.5 * h * b for a, b in zip(ship, k1, strict=True)], t0 + 0.5 * h, m1)
        k3 = d([a + 0.5 * h * b for a, b in zip(ship, k2, strict=True)], t0 + 0.5 * h, m1)
        k4 = d([a + h * b for a, b in zip(ship, k3, strict=True)], t0 + h, m2)
        ship = [
            a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(ship, k1, k2, k3, k4, strict=True)
        ]
        if forces(*ship, *frozen)[2] <= 0.0:
            raise ValueError(
                f"{scenario.name}: the deck reaches the held container at {t0 + h:.2f} s; "
                "no free roll to compare"
            )
        heel.append(ship[0])
    grid = np.arange(len(heel), dtype=float) * h
    return np.interp(t, grid, np.asarray(heel))


def transfer_caused_roll(
    result: SimResult, scenario: Scenario, params: PlantParams | None = None
) -> TransferRoll:
    """The roll the transfer caused in ``result`` (a run of ``scenario``), from the free twin.

    Splits the residual roll over the run's residual-roll window (`split_residual_roll`)
    against `free_heel_rad` (the scenario's faults act on sensors, drive and solver, not on
    the ship: the twin has none).

    Parameters
    ----------
    result : SimResult
        A run of ``scenario`` (`sim.closed_loop.run`).
    scenario : Scenario
        The scenario it ran.
    params : PlantParams, optional
        The run's plant (default: `sim.plant.build_plant(scenario)`).
    """
    from sim.plant import build_plant

    m = result.metrics
    if not m.transferred:
        return TransferRoll(math.nan, math.nan, math.nan, 0.0)
    P = build_plant(scenario) if params is None else params
    return _split(P, scenario, result.series, m, float(result.info["roll_period_s"]))


def _split(
    P: PlantParams,
    scenario: Scenario,
    series: Mapping[str, np.ndarray],
    m: Metrics,
    roll_period_s: float,
) -> TransferRoll:
    """`split_residual_roll` of a transferred run against the free twin, over the window."""
    t = np.asarray(series["t_s"], dtype=float)
    sel = t <= m.transfer_time_s + roll_period_s + P.dt_s
    return split_residual_roll(
        t_s=t[sel],
        heel_rad=np.asarray(series["heel_rad"])[sel],
        free_heel_rad=free_heel_rad(P, scenario, t[sel]),
        transfer_time_s=m.transfer_time_s,
        window_s=roll_period_s,
        static_heel_rad=math.radians(m.static_heel_final_deg),
        free_static_heel_rad=P.static_heel_rad(0.0, condition=-1),
    )


def with_transfer_roll(
    m: Metrics,
    *,
    params: PlantParams,
    scenario: Scenario,
    series: Mapping[str, np.ndarray],
    roll_period_s: float,
) -> Metrics:
    """``m`` with the roll the transfer caused, the free roll and the heel change filled in
    (module docstring); nan where the load was not transferred or the twin would land."""
    change = abs(m.static_heel_final_deg - math.degrees(params.static_heel_rad(0.0, condition=-1)))
    if not m.transferred:
        return replace(m, heel_change_deg=change)
    try:
        split = _split(params, scenario, series, m, roll_period_s)
    except ValueError as exc:
        logger.warning("%s", exc)
        return replace(m, heel_change_deg=change)
    return replace(
        m,
        caused_roll_deg=split.caused_roll_deg,
        free_roll_deg=split.free_roll_deg,
        heel_change_deg=change,
        caused_roll_fraction=split.caused_roll_deg / change if change > 0.0 else math.nan,
    )
