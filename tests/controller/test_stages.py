"""The small stages of a tick against plain references: the measurement check, the sample clock,
the step's status, the `Command` built on the hot path, the drive monitor and the weight on deck.

Each reference is written from the stage's documented rules (module docstrings of
`controller.measurement`, `controller.status`, `controller.monitors`), not from its code.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from controller.config import MPCConfig
from controller.interface import (
    NO_PLAN,
    Command,
    Measurement,
    Phase,
    Status,
    StepFlag,
    make_command,
)
from controller.measurement import MeasurementCheck, SampleClock
from controller.monitors import LAG_FORGETTING_FACTOR, DriveMonitor, Request
from controller.status import STATUS_FLAGS, status_of
from controller.supervisor import PhaseSupervisor, Transition

# ---------------------------------------------------------------------- measurement check

_VALUES: list[Any] = [
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    1.0,
    -3.0,
    12.5,
    353160.0,
    1e300,
    -1e300,
    None,
    True,
    False,
    "1.0",
    [1.0],
    object(),
    3,
    np.float64(2.5),
    np.int64(4),
    np.bool_(True),
]


def _as_number(v: Any) -> float | None:
    """A real number as float (bools, strings, sequences are not), else None."""
    if isinstance(v, (bool, np.bool_)):
        return None
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return None


def _reference_check(cfg: MPCConfig, m: Any, scale_n: float) -> tuple[list[float], int]:
    """The documented rules field by field: (time, gap, position, speed, force, heel, rate)
    and the flags."""
    lim = cfg.measurement
    F = StepFlag
    flags = 0
    t = _as_number(getattr(m, "time_s", None))
    if t is None or not (abs(t) < 1e15):
        flags |= F.BAD_TIME
        t = math.nan
    raw_gap = getattr(m, "gap_m", 0.0)
    gap = _as_number(raw_gap)
    if raw_gap is None:
        flags |= F.GAP_DROPOUT
        gap = math.nan
    elif gap is None:
        flags |= F.BAD_GAP
        gap = math.nan
    elif math.isnan(gap):
        flags |= F.GAP_DROPOUT
    elif not (lim.gap_min_m <= gap <= lim.gap_max_m):
        flags |= F.BAD_GAP
        gap = math.nan

    def ranged(name: str, lo: float, hi: float, flag: int, nan_ok: bool) -> float:
        nonlocal flags
        x = _as_number(getattr(m, name, None))
        if x is None or (math.isnan(x) and not nan_ok) or (not math.isnan(x) and not lo <= x <= hi):
            flags |= flag
            return math.nan
        return x

    z = ranged("hoist_position_m", lim.hoist_position_min_m, lim.hoist_position_max_m,
               F.BAD_POSITION, False)  # fmt: skip
    v_max = lim.max_abs_hoist_speed_m_s
    v = ranged("hoist_speed_m_s", -v_max, v_max, F.BAD_SPEED, False)
    f = ranged("rope_force_n", lim.min_rope_force_n, lim.max_rope_force_factor * scale_n,
               F.BAD_ROPE_FORCE, True)  # fmt: skip
    h_max = lim.max_abs_heel_rad
    heel = ranged("heel_rad", -h_max, h_max, F.BAD_HEEL, True)
    r_max = lim.max_abs_heel_rate_rad_s
    rate = ranged("heel_rate_rad_s", -r_max, r_max, F.BAD_HEEL_RATE, True)
    if not hasattr(m, "heel_rate_rad_s"):
        rate = math.nan
        flags &= ~int(F.BAD_HEEL_RATE)
    return [t, gap, z, v, f, heel, rate], int(flags)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.parametrize("kind", ["measurement", "namespace"])
def test_the_check_follows_the_documented_rules_for_any_field_values(kind: str) -> None:
    cfg = MPCConfig()
    check = MeasurementCheck(cfg)
    rng = np.random.default_rng(7)
    names = ("time_s", "gap_m", "hoist_position_m", "hoist_speed_m_s", "rope_force_n",
             "heel_rad", "heel_rate_rad_s")  # fmt: skip
    plausible = (5.0, 8.7, 14.5, -1.2, 354000.0, 0.01, -0.002)
    for _ in range(3000):
        # each field plausible, or (one time in three) any of _VALUES
        values = [
            _VALUES[rng.integers(len(_VALUES))] if rng.random() < 0.35 else p for p in plausible
        ]
        if kind == "measurement":
            m: Any = Measurement(*values)
        else:
            m = SimpleNamespace(**dict(zip(names, values, strict=True)))
            if rng.random() < 0.2:
                del m.heel_rate_rad_s  # an object without the roll rate: none, unflagged
        scale = 353160.0
        got = check.check(m, rope_force_scale_n=scale)
        want, want_flags = _reference_check(cfg, m, scale)
        assert got.flags == want_flags, (values, StepFlag(got.flags), StepFlag(want_flags))
        assert all(_same(g, w) for g, w in zip(got[:7], want, strict=True)), (values, got)
        assert all(type(x) is float for x in got[:7])
        assert got.scan_y_m is None and got.scan_z_m is None and math.isnan(got.scan_time_s)


# ---------------------------------------------------------------------- sample clock


def test_the_clock_gives_the_interval_flags_and_skips_stale_stamps() -> None:
    cfg = MPCConfig()
    dt, tol = cfg.dt_s, cfg.measurement.timing_tolerance
    timeout = cfg.measurement.stale_timeout_s
    clock = SampleClock(cfg)
    rng = np.random.default_rng(3)
    t = 100.0
    last: float | None = None
    steps = [dt, dt, 0.0, -dt, 1.3 * dt, dt * (1 + 0.5 * tol), 2.0 * timeout, dt, 0.3 * dt]
    for _ in range(500):
        t = t + steps[rng.integers(len(steps))]
        got = clock.advance(t)
        if last is None:
            assert got == (0.0, True, False, 0)
            last = t
            continue
        if not t > last:  # stale: nothing changes
            assert got is None
            assert clock.last_time_s == last
            continue
        assert got is not None
        d = t - last
        assert got.dt_s == d
        assert got.nominal == (d / dt == 1.0)
        assert got.reinit == (d > timeout)
        assert got.flags == (int(StepFlag.TIMING_JITTER) if abs(d / dt - 1.0) > tol else 0)
        assert clock.last_time_s == t
        last = t


# ---------------------------------------------------------------------- status

#: The status of each group of flags, most important first (the `Status` docs).
_PRIORITY = [
    (StepFlag.SOLVER_FAILED | StepFlag.INTERNAL_ERROR, Status.SOLVER_FAILED),
    (StepFlag.DRIVE_FAULT, Status.DRIVE_FAULT),
    (StepFlag.STALE_TIME, Status.STALE_MEASUREMENT),
    (
        StepFlag.BAD_TIME
        | StepFlag.BAD_GAP
        | StepFlag.BAD_POSITION
        | StepFlag.BAD_SPEED
        | StepFlag.BAD_ROPE_FORCE
        | StepFlag.BAD_HEEL
        | StepFlag.BAD_HEEL_RATE
        | StepFlag.NOT_INITIALIZED
        | StepFlag.GAP_FROZEN
        | StepFlag.GAP_DRIFT
        | StepFlag.BAD_SCAN
        | StepFlag.SCAN_ABSENT
        | StepFlag.SCAN_FROZEN
        | StepFlag.SCAN_BIAS,
        Status.BAD_MEASUREMENT,
    ),  # fmt: skip
    (
        StepFlag.SPEED_CLIPPED | StepFlag.ACCEL_CLIPPED | StepFlag.JERK_EXCEEDED,
        Status.COMMAND_LIMITED,
    ),  # fmt: skip
    (StepFlag.GAP_DROPOUT, Status.GAP_DROPOUT),
    (
        StepFlag.GAP_OUTLIER
        | StepFlag.HOIST_OUTLIER
        | StepFlag.HEEL_OUTLIER
        | StepFlag.SCAN_OUTLIER,
        Status.OUTLIER_REJECTED,
    ),  # fmt: skip
    (StepFlag.SOLVER_INACCURATE, Status.SOLVER_INACCURATE),
    (StepFlag.CONSTRAINT_SLACK, Status.CONSTRAINT_SLACK),
]


def _reference_status(flags: int) -> Status:
    for group, status in _PRIORITY:
        if flags & group:
            return status
    return Status.OK


def test_status_of_is_the_most_important_status_of_any_flags() -> None:
    members = [int(f) for f in StepFlag if f.value]
    for f in members:  # each flag alone
        assert status_of(f) is _reference_status(f), StepFlag(f)
    rng = np.random.default_rng(11)
    for _ in range(5000):
        flags = 0
        for f in rng.choice(members, size=rng.integers(0, 6), replace=False):
            flags |= int(f)
        assert status_of(flags) is _reference_status(flags), StepFlag(flags)
    # the informational flags alone (timing jitter, the swell, ...) set no status
    informational = [f for f in members if not f & STATUS_FLAGS]
    assert int(StepFlag.TIMING_JITTER) in informational
    assert int(StepFlag.SWELL_DETECTED) in informational
    for f in informational:
        assert status_of(f) is Status.OK


# ---------------------------------------------------------------------- Command


def test_make_command_builds_the_same_frozen_command() -> None:
    plan = np.arange(6.0)
    plan.setflags(write=False)
    values = (-0.75, Phase.APPROACH, Status.CONSTRAINT_SLACK, True, 1.5e-5, 4.2e-5, 7, 0.01,
              int(StepFlag.CONSTRAINT_SLACK), 3.25, -0.02, plan, plan[1:], NO_PLAN)  # fmt: skip
    made = make_command(*values)
    built = Command(*values)
    assert type(made) is Command
    assert made == built and hash(made) == hash(built) and repr(made) == repr(built)
    for f, v in zip(dataclasses.fields(Command), values, strict=True):
        assert getattr(made, f.name) is v
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.hoist_speed_ref_m_s = 0.0  # type: ignore[misc]
    assert dataclasses.replace(made, iterations=8) == dataclasses.replace(built, iterations=8)
    assert pickle.loads(pickle.dumps(made)) == built
    assert made != dataclasses.replace(built, flags=0)


# ---------------------------------------------------------------------- drive monitor


def test_the_drive_monitor_identifies_a_first_order_lag_exactly() -> None:
    """A drive that follows its reference with lag tau exactly: v_(k+1) - r = a (v_k - r),
    a = exp(-dt/tau); the least squares give a, hence tau."""
    cfg = MPCConfig()
    dt = cfg.dt_s
    tau_true = 1.5 * cfg.hoist.drive_lag_s  # inside [1, drive_lag_max_factor] x the configured
    assert 1.5 <= cfg.estimator.drive_lag_max_factor
    mon = DriveMonitor(cfg)
    a = math.exp(-dt / tau_true)
    v = 0.0
    rng = np.random.default_rng(5)
    r = 0.0
    for k in range(400):
        if k % 20 == 0:
            r = float(rng.uniform(-1.5, 1.0))
        v = r + (v - r) * a  # the drive over the sample, r held
        mon.update(v, dt, r, k * dt)  # (a drive this much slower than configured is flagged)
        assert not mon.stuck  # (while held, no sample is used)
    assert mon.lag_estimate_s == pytest.approx(tau_true, rel=1e-9)
    assert 0.0 < LAG_FORGETTING_FACTOR < 1.0


def test_a_drive_that_stops_following_is_flagged_and_held() -> None:
    cfg = MPCConfig()
    dt = cfg.dt_s
    mon = DriveMonitor(cfg)
    confirm = cfg.estimator.drive_fault_confirm_s
    requests = []
    for k in range(int(3 * confirm / dt) + 40):
        # the reference asks for -1 m/s; the drive stays at rest
        _, request = mon.update(0.0, dt, -1.0, k * dt)
        requests.append(request)
    assert mon.fault and mon.stuck and mon.measured_speed_m_s == 0.0
    assert [r for r in requests if r is not None] == [Request.SCALE_PLAN_ACCELERATION]
    # nan speed or no interval: only the sticky flag
    assert mon.update(math.nan, dt, -1.0, 100.0) == (int(StepFlag.DRIVE_FAULT), None)
    assert mon.update(0.0, 0.0, -1.0, 100.0) == (int(StepFlag.DRIVE_FAULT), None)


# ---------------------------------------------------------------------- weight on deck


@pytest.mark.parametrize("phase", [Phase.TOUCHDOWN, Phase.LOAD_TRANSFER])
def test_the_weight_on_deck_is_the_relieved_rope_force_and_none_after_a_lift_off(
    phase: Phase,
) -> None:
    cfg = MPCConfig()
    weight_n = 353160.0
    sup = PhaseSupervisor(cfg, weight_n)
    sup.hanging_force_n = 354000.0
    sup.phase = phase
    sup.load_on_deck(rope_force_n=254000.0)
    assert sup.weight_on_deck_n == 100000.0
    sup.load_on_deck(rope_force_n=math.nan)  # no reading: kept
    assert sup.weight_on_deck_n == 100000.0
    sup.load_on_deck(rope_force_n=-5.0e5)  # within [0, weight]
    assert sup.weight_on_deck_n == weight_n
    sup.load_on_deck(rope_force_n=4.0e5)
    assert sup.weight_on_deck_n == 0.0
    sup.load_on_deck(rope_force_n=254000.0)
    gap_m = cfg.landing.liftoff_gap_m + cfg.measurement.blind_gap_margin_m + 0.1
    got = sup.update(
        time_s=1.0,
        gap_m=gap_m,
        rope_force_n=354000.0,
        observer=None,
        blind_monitor=None,
        drive_fault=False,
        transfer=None,
    )
    assert got is Transition.LIFTOFF and sup.phase is Phase.APPROACH
    assert sup.weight_on_deck_n == 0.0
    sup.load_on_deck(rope_force_n=254000.0)  # approaching: none on deck
    assert sup.weight_on_deck_n == 0.0
