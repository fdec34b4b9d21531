"""The real-time surface shared by every hoist controller (the MPC and the baselines).

Sign convention: vertical positions are heights above the gantry's base level (z up, m);
``hoist_speed_m_s`` is the container's vertical velocity commanded to the hoist drive,
**positive up** (lowering is negative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol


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


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the crane's sensors report at one controller tick.

    Parameters
    ----------
    time_s : float
        Time stamp of the sample, s (monotonic).
    gap_m : float
        Laser gap from the container's bottom to the landing surface below, m. ``nan`` when the
        sensor gave no reading (dropout).
    hoist_position_m : float
        Height of the container's bottom above the gantry's base level, from the hoist encoder, m.
    hoist_speed_m_s : float
        Container vertical speed from the hoist encoder, m/s, positive up.
    rope_force_n : float
        Hoist rope force from the load cell, N (``nan`` if not fitted).
    heel_rad : float
        Ship heel from an optional inclinometer, rad (``nan`` if not fitted), sign convention of
        ``ship_model``.
    """

    time_s: float
    gap_m: float
    hoist_position_m: float
    hoist_speed_m_s: float
    rope_force_n: float = math.nan
    heel_rad: float = math.nan


@dataclass(frozen=True, slots=True)
class Command:
    """What a controller returns from one ``step()``.

    ``hoist_speed_ref_m_s`` is always finite and inside the hoist's speed limits, and its change
    from the previous command respects the acceleration limit, whatever the status.
    """

    hoist_speed_ref_m_s: float
    phase: Phase
    status: Status
    fallback: bool = False
    solve_time_s: float = 0.0
    step_time_s: float = 0.0
    iterations: int = 0
    slack_m: float = 0.0


class HoistController(Protocol):
    """What the simulator, the benchmarks and the PLC gateway rely on."""

    def reset(self) -> None: ...

    def step(self, measurement: Measurement) -> Command: ...
