"""Property tests: for ANY measurement sequence step() never raises and every command is finite
and inside the speed, acceleration and jerk limits."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.config import EstimatorParams, MPCConfig
from controller.interface import Command, Measurement, Phase, Status
from controller.mpc import LandingController

SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0]
WRONG = [None, "1.0", True, [1.0], object()]


def _field(low: float, high: float) -> st.SearchStrategy:
    return st.one_of(
        st.floats(low, high),
        st.floats(low, high),  # plausible values twice as likely
        st.sampled_from(SPECIAL),
        st.sampled_from(WRONG),
        st.floats(allow_nan=True, allow_infinity=True),
    )


@st.composite
def measurement_sequences(draw) -> list:
    n = draw(st.integers(1, 25))
    seq = []
    t = draw(st.floats(-1e3, 1e3))
    z = draw(st.floats(9.0, 30.0))
    for _ in range(n):
        kind = draw(st.integers(0, 9))
        if kind <= 5:  # a plausible, descending reading with some corruption
            t += 0.1
            z -= draw(st.floats(0.0, 0.2))
            gap = draw(st.one_of(st.just(z - 10.0), st.just(math.nan), _field(-1.0, 30.0)))
            m = Measurement(
                time_s=t,
                gap_m=gap,
                hoist_position_m=draw(st.one_of(st.just(z), _field(-200.0, 300.0))),
                hoist_speed_m_s=draw(_field(-6.0, 6.0)),
                rope_force_n=draw(st.one_of(st.just(353160.0), _field(-2e5, 2e6))),
                heel_rad=draw(st.one_of(st.just(math.nan), _field(-1.0, 1.0))),
            )
        elif kind == 6:  # time going backwards, repeating or jumping
            t += draw(st.sampled_from([-5.0, -0.1, 0.0, 0.05, 0.3, 7.0, math.nan]))
            m = Measurement(t, z - 10.0, z, -1.0, 353160.0)
        elif kind == 7:  # any fields at all
            m = Measurement(
                draw(_field(-1e6, 1e6)),
                draw(_field(-10, 100)),
                draw(_field(-300, 300)),
                draw(_field(-10, 10)),
                draw(_field(-1e7, 1e7)),
                draw(_field(-2, 2)),
            )
        elif kind == 8:  # not a Measurement at all
            m = draw(st.sampled_from([None, 3.0, "measurement", SimpleNamespace(time_s=t)]))
        else:  # contact-like readings (drive the phase machine)
            t += 0.1
            m = Measurement(t, draw(st.floats(-0.01, 0.06)), 10.0, 0.0, draw(st.floats(0.0, 4e5)))
        seq.append(m)
    return seq


def _check(cmds: list[Command], cfg: MPCConfig) -> None:
    v_lo = -cfg.hoist.max_lowering_speed_m_s
    v_hi = cfg.hoist.max_hoisting_speed_m_s
    dv = cfg.hoist.max_acceleration_m_s2 * cfg.dt_s
    ddv = cfg.hoist.max_jerk_m_s3 * cfg.dt_s**2
    prev = None
    du_prev = None
    for c in cmds:
        assert isinstance(c, Command)
        r = c.hoist_speed_ref_m_s
        assert isinstance(r, float) and math.isfinite(r)
        assert v_lo <= r <= v_hi
        if prev is not None:
            du = r - prev
            assert abs(du) <= dv * (1 + 1e-12) + 1e-15
            if du_prev is not None:  # jerk: the change of the change (from the third command)
                assert abs(du - du_prev) <= ddv * (1 + 1e-9) + 1e-12
            du_prev = du
        assert isinstance(c.status, Status) and isinstance(c.phase, Phase)
        assert math.isfinite(c.solve_time_s) and math.isfinite(c.step_time_s)
        assert math.isfinite(c.slack_m) and c.slack_m >= 0.0
        prev = r


@pytest.fixture(scope="module", params=["osqp", "daqp"])
def controller(request, lin):
    # a low iteration limit: the property must hold whatever the solver returns (and it keeps
    # the module fast: absurd states make OSQP use its whole budget)
    cfg = MPCConfig.from_dict(
        {
            "backend": request.param,
            "horizon_steps": 10,
            "solver": {"osqp_max_iter": 200, "daqp_iter_limit": 200},
        }
    )
    return LandingController(cfg, lin.model())


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(seq=measurement_sequences())
def test_any_measurement_sequence_gives_safe_commands(controller, seq) -> None:
    controller.reset()
    cmds = [controller.step(m) for m in seq]  # step() must not raise
    _check(cmds, controller.config)
    # deterministic: the same sequence after reset() gives the same commands
    controller.reset()
    again = [controller.step(m) for m in seq]
    assert [c.hoist_speed_ref_m_s for c in again] == [c.hoist_speed_ref_m_s for c in cmds]
    assert [c.status for c in again] == [c.status for c in cmds]


def test_bad_readings_are_reported_not_used(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, backend="daqp", horizon_steps=10)
    ctl = LandingController(cfg, lin.model())
    ok = ctl.step(Measurement(0.0, 5.0, 15.0, 0.0, 353160.0))
    assert ok.status in (Status.OK, Status.CONSTRAINT_SLACK)
    cases = [
        (Measurement(0.1, math.inf, 15.0, 0.0), Status.BAD_MEASUREMENT),
        (Measurement(0.2, 5.0, "15", 0.0), Status.BAD_MEASUREMENT),
        (Measurement(0.3, 5.0, 15.0, 99.0), Status.BAD_MEASUREMENT),
        (Measurement(0.3, 5.0, 15.0, 0.0), Status.STALE_MEASUREMENT),
        (Measurement(0.2, 5.0, 15.0, 0.0), Status.STALE_MEASUREMENT),
        (Measurement(math.nan, 5.0, 15.0, 0.0), Status.BAD_MEASUREMENT),
        (None, Status.BAD_MEASUREMENT),
        (Measurement(0.4, math.nan, 15.0, 0.0), Status.GAP_DROPOUT),
    ]
    for m, status in cases:
        assert ctl.step(m).status == status, m


def test_stale_steps_follow_the_last_plan_then_decelerate(lin) -> None:
    # (the encoder says -1 m/s whatever the reference: the drive-tracking monitor, which would
    # rightly flag that drive, is switched off to test the plan hold alone)
    est = EstimatorParams(drive_fault_speed_error_m_s=5.0, drive_hold_speed_error_m_s=5.0)
    cfg = MPCConfig(dt_s=0.1, backend="daqp", horizon_steps=20, estimator=est)
    ctl = LandingController(cfg, lin.model())
    for k in range(30):  # descend at speed
        c = ctl.step(Measurement(0.1 * k, 12.0 - 0.1 * k, 22.0 - 0.1 * k, -1.0))
    assert c.hoist_speed_ref_m_s < -0.5
    plan = ctl.speed_ref_plan_m_s
    held = [ctl.step(Measurement(0.1 * 29, 9.0, 19.0, -1.0)) for _ in range(8)]
    n_hold = cfg.measurement.max_plan_hold_steps
    np.testing.assert_allclose([h.hoist_speed_ref_m_s for h in held[:n_hold]], plan[1 : n_hold + 1])
    assert all(h.fallback and h.status == Status.STALE_MEASUREMENT for h in held)
    # then it decelerates towards zero within the acceleration limit
    speeds = [h.hoist_speed_ref_m_s for h in held[n_hold:]]
    assert all(b >= a for a, b in zip(speeds, speeds[1:], strict=False))
