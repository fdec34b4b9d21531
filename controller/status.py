"""Step flags as plain ints, and the status a step's flags map to.

`StepFlag` arithmetic on `IntFlag` members costs microseconds on the hot path, so the stages
combine flags as plain ints (``F_*``, one per `StepFlag` member) and `status_of` picks the
single most important `Status` of a step.
"""

from __future__ import annotations

from controller.estimator import REJECTED_BIT, RESET_BIT, Sensor
from controller.interface import Status, StepFlag

F_BAD_TIME = int(StepFlag.BAD_TIME)
F_BAD_GAP = int(StepFlag.BAD_GAP)
F_BAD_POSITION = int(StepFlag.BAD_POSITION)
F_BAD_SPEED = int(StepFlag.BAD_SPEED)
F_BAD_ROPE_FORCE = int(StepFlag.BAD_ROPE_FORCE)
F_BAD_HEEL = int(StepFlag.BAD_HEEL)
F_BAD_HEEL_RATE = int(StepFlag.BAD_HEEL_RATE)
F_STALE = int(StepFlag.STALE_TIME)
F_JITTER = int(StepFlag.TIMING_JITTER)
F_GAP_DROPOUT = int(StepFlag.GAP_DROPOUT)
F_GAP_OUTLIER = int(StepFlag.GAP_OUTLIER)
F_HOIST_OUTLIER = int(StepFlag.HOIST_OUTLIER)
F_HEEL_OUTLIER = int(StepFlag.HEEL_OUTLIER)
F_EST_RESET = int(StepFlag.ESTIMATOR_RESET)
F_NOT_INIT = int(StepFlag.NOT_INITIALIZED)
F_SOLVER_INACCURATE = int(StepFlag.SOLVER_INACCURATE)
F_SOLVER_FAILED = int(StepFlag.SOLVER_FAILED)
F_SOLVER_TIMEOUT = int(StepFlag.SOLVER_TIMEOUT)
F_PLAN_HELD = int(StepFlag.PLAN_HELD)
F_DECEL = int(StepFlag.DECELERATING)
F_SLACK = int(StepFlag.CONSTRAINT_SLACK)
F_SPEED_CLIPPED = int(StepFlag.SPEED_CLIPPED)
F_ACCEL_CLIPPED = int(StepFlag.ACCEL_CLIPPED)
F_JERK_EXCEEDED = int(StepFlag.JERK_EXCEEDED)
F_JERK_RELAXED = int(StepFlag.JERK_RELAXED)
F_ROPE_MISSING = int(StepFlag.ROPE_FORCE_MISSING)
F_LIFTOFF = int(StepFlag.LIFTOFF)
F_INTERNAL = int(StepFlag.INTERNAL_ERROR)
F_GAP_FROZEN = int(StepFlag.GAP_FROZEN)
F_BLIND = int(StepFlag.BLIND_TOUCHDOWN)
F_DRIVE_FAULT = int(StepFlag.DRIVE_FAULT)
F_GAP_DRIFT = int(StepFlag.GAP_DRIFT)
F_BAD_SCAN = int(StepFlag.BAD_SCAN)
F_SCAN_ABSENT = int(StepFlag.SCAN_ABSENT)
F_SCAN_FROZEN = int(StepFlag.SCAN_FROZEN)
F_SCAN_OUTLIER = int(StepFlag.SCAN_OUTLIER)
F_SWELL = int(StepFlag.SWELL_DETECTED)
F_SCAN_BIAS = int(StepFlag.SCAN_BIAS)
F_GAP_UNTRUSTED = int(StepFlag.GAP_UNTRUSTED)

#: Flags of a measurement that could not be used as it came (`Status.BAD_MEASUREMENT`).
F_BAD = (
    F_BAD_TIME
    | F_BAD_GAP
    | F_BAD_POSITION
    | F_BAD_SPEED
    | F_BAD_ROPE_FORCE
    | F_BAD_HEEL
    | F_BAD_HEEL_RATE
    | F_NOT_INIT
    | F_GAP_FROZEN
    | F_GAP_DRIFT
    | F_BAD_SCAN
    | F_SCAN_ABSENT
    | F_SCAN_FROZEN
    | F_SCAN_BIAS
)
#: Flags of a command the guard clipped (`Status.COMMAND_LIMITED`).
F_LIMITED = F_SPEED_CLIPPED | F_ACCEL_CLIPPED | F_JERK_EXCEEDED
#: Flags of a reading the estimator's gate rejected (`Status.OUTLIER_REJECTED`).
F_OUTLIER = F_GAP_OUTLIER | F_HOIST_OUTLIER | F_HEEL_OUTLIER | F_SCAN_OUTLIER

_HOIST_REJECTED = REJECTED_BIT[Sensor.POSITION] | REJECTED_BIT[Sensor.SPEED]
_GAP_REJECTED = REJECTED_BIT[Sensor.GAP]
_HEEL_REJECTED = REJECTED_BIT[Sensor.HEEL] | REJECTED_BIT[Sensor.HEEL_RATE]
_RESETS = RESET_BIT[Sensor.GAP] | RESET_BIT[Sensor.HEEL] | RESET_BIT[Sensor.HEEL_RATE]


def outcome_flags(outcome: int) -> int:
    """The `StepFlag` bits of the estimator's `KalmanFilter.filter_step` result."""
    flags = 0
    if outcome & _HOIST_REJECTED:
        flags |= F_HOIST_OUTLIER
    if outcome & _GAP_REJECTED:
        flags |= F_GAP_OUTLIER
    if outcome & _HEEL_REJECTED:
        flags |= F_HEEL_OUTLIER
    if outcome & _RESETS:
        flags |= F_EST_RESET
    return flags


# (the members as module constants: an `IntEnum` class attribute costs ~0.1 us a read)
_OK = Status.OK
_SOLVER_FAILED = Status.SOLVER_FAILED
_DRIVE_FAULT = Status.DRIVE_FAULT
_STALE_MEASUREMENT = Status.STALE_MEASUREMENT
_BAD_MEASUREMENT = Status.BAD_MEASUREMENT
_COMMAND_LIMITED = Status.COMMAND_LIMITED
_GAP_DROPOUT = Status.GAP_DROPOUT
_OUTLIER_REJECTED = Status.OUTLIER_REJECTED
_SOLVER_INACCURATE = Status.SOLVER_INACCURATE
_CONSTRAINT_SLACK = Status.CONSTRAINT_SLACK
_FAILED = F_SOLVER_FAILED | F_INTERNAL
#: The flags that set a status (`status_of`); a step with none of them is OK (the others are
#: informational).
STATUS_FLAGS = (
    _FAILED
    | F_DRIVE_FAULT
    | F_STALE
    | F_BAD
    | F_LIMITED
    | F_GAP_DROPOUT
    | F_OUTLIER
    | F_SOLVER_INACCURATE
    | F_SLACK
)


def status_of(flags: int) -> Status:
    """The single most important status of a step's flags."""
    if not flags & STATUS_FLAGS:
        return _OK
    if flags & _FAILED:
        return _SOLVER_FAILED
    if flags & F_DRIVE_FAULT:
        return _DRIVE_FAULT
    if flags & F_STALE:
        return _STALE_MEASUREMENT
    if flags & F_BAD:
        return _BAD_MEASUREMENT
    if flags & F_LIMITED:
        return _COMMAND_LIMITED
    if flags & F_GAP_DROPOUT:
        return _GAP_DROPOUT
    if flags & F_OUTLIER:
        return _OUTLIER_REJECTED
    if flags & F_SOLVER_INACCURATE:
        return _SOLVER_INACCURATE
    return _CONSTRAINT_SLACK
