"""The real-time surface shared by every hoist controller (the MPC and the baselines).

Sign convention: vertical positions are heights above the gantry's base level (z up, m);
``hoist_speed_m_s`` is the container's vertical velocity commanded to the hoist drive,
**positive up** (lowering is negative).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from enum import IntEnum, IntFlag
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class Phase(IntEnum):
    """Landing phase the command belongs to."""

    APPROACH = 0
    TOUCHDOWN = 1
    LOAD_TRANSFER = 2
    RELEASED = 3


class Status(IntEnum):
    """Health of one controller step. ``OK`` is the only fully nominal value."""

    OK = 0
    #: The QP returned a solution flagged inaccurate or hit its iteration limit; it was used.
    SOLVER_INACCURATE = 1
    #: The QP failed; the command is the safe fallback.
    SOLVER_FAILED = 2
    #: The measurement was malformed (non-finite, wrong type, out of physical range).
    BAD_MEASUREMENT = 3
    #: The measurement was older than allowed or its time stamp did not advance.
    STALE_MEASUREMENT = 4
    #: The plan needed slack on a soft constraint (gap or approach envelope); it is reported.
    CONSTRAINT_SLACK = 5
    #: The gap sensor gave no reading this step; the estimator predicted through it.
    GAP_DROPOUT = 6
    #: A reading failed the estimator's innovation gate and was ignored this step.
    OUTLIER_REJECTED = 7
    #: The command was clipped to the hoist's limits, or its jerk exceeded the limit (see flags).
    COMMAND_LIMITED = 8
    #: The hoist drive does not follow the speed reference (under-achieved acceleration, lag,
    #: or stuck); the plan uses reduced acceleration bounds, a stuck drive gets a stop command.
    DRIVE_FAULT = 9


class StepFlag(IntFlag):
    """Everything noteworthy about one step (``Command.flags``); ``status`` is the worst of them.

    Added by the landing MPC; other controllers may leave ``flags`` at 0.
    """

    NONE = 0
    #: Measurement fields: non-finite, of a wrong type or out of their plausible range.
    BAD_TIME = 1 << 0
    BAD_GAP = 1 << 1
    BAD_POSITION = 1 << 2
    BAD_SPEED = 1 << 3
    BAD_ROPE_FORCE = 1 << 4
    BAD_HEEL = 1 << 5
    #: The time stamp did not advance.
    STALE_TIME = 1 << 6
    #: The time stamp advanced by more than the tolerance away from ``dt_s``.
    TIMING_JITTER = 1 << 7
    #: The gap reading was missing (nan).
    GAP_DROPOUT = 1 << 8
    #: Innovation-gate rejections.
    GAP_OUTLIER = 1 << 9
    HOIST_OUTLIER = 1 << 10
    HEEL_OUTLIER = 1 << 11
    #: The estimator was (re)initialised this step.
    ESTIMATOR_RESET = 1 << 12
    #: No estimate yet (no valid encoder reading since reset()).
    NOT_INITIALIZED = 1 << 13
    SOLVER_INACCURATE = 1 << 14
    SOLVER_FAILED = 1 << 15
    #: The command follows the last good plan (a step that could not solve).
    PLAN_HELD = 1 << 16
    #: The command decelerates towards zero speed (no usable plan).
    DECELERATING = 1 << 17
    CONSTRAINT_SLACK = 1 << 18
    SPEED_CLIPPED = 1 << 19
    ACCEL_CLIPPED = 1 << 20
    #: The change of acceleration exceeded the jerk limit (speed and acceleration still hold).
    JERK_EXCEEDED = 1 << 21
    #: The previous acceleration was not viable for the jerk limit; the QP started from less.
    JERK_RELAXED = 1 << 22
    #: Load transfer without a rope-force reading (feed-forward only).
    ROPE_FORCE_MISSING = 1 << 23
    #: The container left the deck again after touchdown; back to the approach.
    LIFTOFF = 1 << 24
    #: An unexpected internal error was caught; the command is the safe fallback.
    INTERNAL_ERROR = 1 << 25
    #: The QP hit its time limit (``deadline_s``) or iteration cap: not used (fallback).
    SOLVER_TIMEOUT = 1 << 26
    #: The roll-rate reading was non-finite, of a wrong type or out of range.
    BAD_HEEL_RATE = 1 << 27
    #: The laser gap stayed constant while the encoder and the deck estimate say it must have
    #: moved: a frozen sensor; the reading is not used (a dropout) until it changes again.
    GAP_FROZEN = 1 << 28
    #: The gap has not been measured for a while close to the deck: the approach ends in a
    #: creep (``TOUCHDOWN`` on the pessimistic estimated gap) until the rope force confirms.
    BLIND_TOUCHDOWN = 1 << 29
    #: The drive does not follow the reference (`Status.DRIVE_FAULT`).
    DRIVE_FAULT = 1 << 30
    #: The laser disagrees with the gap from the encoder and the inclinometer (a drifting
    #: laser): it is not used for the rest of the landing, the approach ends in the creep.
    GAP_DRIFT = 1 << 31
    #: The deck scan was malformed (points not two 1-D sequences of one length, too many
    #: points, or a time stamp not finite or not within ``MAX_SCAN_AGE_S`` before the
    #: measurement's): it is ignored this step. Non-finite points alone are dropped, unflagged.
    BAD_SCAN = 1 << 32
    #: Laser-only (degraded): the deck scanner has delivered scans in this landing but none
    #: was fused for ``SCAN_TIMEOUT_S`` (scanner lost, frozen, or its fits rejected). A
    #: controller that never receives a scan runs laser-only without this flag
    #: (controller/README.md §6, the deck scanner).
    SCAN_ABSENT = 1 << 33
    #: The scan repeats the previous one point for point under a new time stamp (a frozen
    #: scanner): not used.
    SCAN_FROZEN = 1 << 34
    #: The scan's heel failed the filter's innovation gate, or its fit was poor (a changed
    #: profile, a biased scanner): not used.
    SCAN_OUTLIER = 1 << 35
    #: Swell found in the observed roll (`controller.swell`, ``estimator.swell_detection``):
    #: set on every step from then on; the wave filter runs at the period found if it was
    #: found during the approach (`LandingController.wave_filter_period_s`). Informational.
    SWELL_DETECTED = 1 << 36
    #: The deck scan disagrees with the laser and the encoder after a step the laser did not
    #: see (`controller.monitors.ScanBiasMonitor`): the scan is not fused (laser-only) until
    #: it agrees again.
    SCAN_BIAS = 1 << 37
    #: The tick only watched the ship, the hoist held by its drive (`LandingMPC.observe`; the
    #: gateway's ``Measurement.observe_only``): nothing was planned, the command is zero.
    OBSERVING = 1 << 38
    #: The laser keeps reading the gap shorter than the estimate (its residual, averaged,
    #: beyond its noise and a latency allowance; `controller.monitors.GapTrustMonitor`): the
    #: plan takes the gap that much shorter, so that the envelope holds the container off a
    #: deck the estimate places too low. Informational (the status is unchanged).
    GAP_UNTRUSTED = 1 << 39


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the crane's sensors report at one controller tick.

    Parameters
    ----------
    time_s : float
        Time stamp of the sample, s (monotonic).
    gap_m : float or None
        Laser gap from the container's bottom to the landing surface below, m. ``None`` or
        ``nan`` when the sensor gave no reading (dropout).
    hoist_position_m : float
        Height of the container's bottom above the gantry's base level, from the hoist encoder, m.
    hoist_speed_m_s : float
        Container vertical speed from the hoist encoder, m/s, positive up.
    rope_force_n : float
        Hoist rope force from the load cell, N (``nan`` if not fitted).
    heel_rad : float
        Ship heel from an optional inclinometer, rad (``nan`` if not fitted), sign convention of
        ``ship_model``.
    heel_rate_rad_s : float
        Roll rate from an optional gyro / IMU, rad/s (``nan`` if not fitted), same sign.
    scan_y_m, scan_z_m : sequence of float or ndarray, shape (n,), or None
        The latest deck scan's points in the crane's frame (``y`` across the ship to port, 0
        over her centreline; ``z`` up from the gantry's base), m, one entry per ray, ``nan``
        where a ray returned nothing; ``None`` without a deck scanner. The same scan may be
        passed on several ticks: the observer fuses each time stamp once.
    scan_time_s : float
        The scan's acquisition time, s, on the clock of ``time_s`` (``nan`` without a scan).
    """

    time_s: float
    gap_m: float | None
    hoist_position_m: float
    hoist_speed_m_s: float
    rope_force_n: float = math.nan
    heel_rad: float = math.nan
    heel_rate_rad_s: float = math.nan
    # (not compared: == and hash stay those of the scalar fields)
    scan_y_m: Sequence[float] | NDArray[np.float64] | None = field(default=None, compare=False)
    scan_z_m: Sequence[float] | NDArray[np.float64] | None = field(default=None, compare=False)
    scan_time_s: float = math.nan


def read_only(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` made read-only (in place) and returned."""
    a.setflags(write=False)
    return a


#: The empty plan of a command that has none (read-only).
NO_PLAN: NDArray[np.float64] = read_only(np.zeros(0))


def _no_plan() -> NDArray[np.float64]:
    return NO_PLAN


@dataclass(frozen=True, slots=True)
class Command:
    """What a controller returns from one ``step()``.

    ``hoist_speed_ref_m_s`` is always finite and inside the hoist's speed limits, and its change
    from the previous command respects the acceleration limit (the landing MPC: and the jerk
    limit), whatever the status. ``slack_m`` is the largest soft-constraint violation of the
    plan (gap in m, or the approach envelope's closing speed in m/s times one second);
    ``flags`` is a `StepFlag` bitmask.

    The plan (controllers that plan; `NO_PLAN`, an empty array, otherwise): ``plan_time_s``
    holds the time offsets ``k*dt`` from now, ``plan_gap_m`` the predicted gap at them (the
    first is the current estimate), ``plan_speed_ref_m_s`` the planned speed reference applied
    from each offset (the last repeats the one before: the reference is held). The three are
    read-only arrays of the same length (not part of ``==``). ``touchdown_time_s`` is when the
    plan predicts the gap to reach zero (s from now, interpolated between samples; ``nan`` if
    not within the horizon or when not approaching), ``touchdown_rel_velocity_m_s`` the
    relative velocity (container minus deck, m/s) predicted then.
    """

    hoist_speed_ref_m_s: float
    phase: Phase
    status: Status
    fallback: bool = False
    solve_time_s: float = 0.0
    step_time_s: float = 0.0
    iterations: int = 0
    slack_m: float = 0.0
    flags: int = 0
    touchdown_time_s: float = math.nan
    touchdown_rel_velocity_m_s: float = math.nan
    # (not compared: == and hash stay those of the scalar fields)
    plan_time_s: NDArray[np.float64] = field(default_factory=_no_plan, compare=False)
    plan_gap_m: NDArray[np.float64] = field(default_factory=_no_plan, compare=False)
    plan_speed_ref_m_s: NDArray[np.float64] = field(default_factory=_no_plan, compare=False)


_new_object = object.__new__
(
    _set_speed_ref,
    _set_phase,
    _set_status,
    _set_fallback,
    _set_solve_time,
    _set_step_time,
    _set_iterations,
    _set_slack,
    _set_flags,
    _set_touchdown_time,
    _set_touchdown_rel_velocity,
    _set_plan_time,
    _set_plan_gap,
    _set_plan_speed_ref,
) = (getattr(Command, f.name).__set__ for f in fields(Command))


def make_command(
    hoist_speed_ref_m_s: float,
    phase: Phase,
    status: Status,
    fallback: bool,
    solve_time_s: float,
    step_time_s: float,
    iterations: int,
    slack_m: float,
    flags: int,
    touchdown_time_s: float,
    touchdown_rel_velocity_m_s: float,
    plan_time_s: NDArray[np.float64],
    plan_gap_m: NDArray[np.float64],
    plan_speed_ref_m_s: NDArray[np.float64],
) -> Command:
    """A `Command` with every field given, in the order of its fields, for the hot path.

    The same object as ``Command(...)`` with those values; it fills the slots directly
    instead of through the frozen dataclass's ``__init__`` (one ``object.__setattr__`` a
    field). Measured here with the caches cold as in a step: ~1.9 µs, against ~3.4 µs for
    ``Command(...)`` positional and ~4.3 µs by keyword.
    """
    c = _new_object(Command)
    _set_speed_ref(c, hoist_speed_ref_m_s)
    _set_phase(c, phase)
    _set_status(c, status)
    _set_fallback(c, fallback)
    _set_solve_time(c, solve_time_s)
    _set_step_time(c, step_time_s)
    _set_iterations(c, iterations)
    _set_slack(c, slack_m)
    _set_flags(c, flags)
    _set_touchdown_time(c, touchdown_time_s)
    _set_touchdown_rel_velocity(c, touchdown_rel_velocity_m_s)
    _set_plan_time(c, plan_time_s)
    _set_plan_gap(c, plan_gap_m)
    _set_plan_speed_ref(c, plan_speed_ref_m_s)
    return c


class HoistController(Protocol):
    """What the simulator, the benchmarks and the PLC gateway rely on."""

    def reset(self) -> None: ...

    def step(self, measurement: Measurement) -> Command: ...
