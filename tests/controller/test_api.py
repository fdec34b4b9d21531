"""The real-time surface: measurements (None gap, heel rate), the plan in the command, fallbacks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller import Command, Measurement, MPCConfig
from controller.estimator import KalmanFilter
from controller.interface import Phase, Status, StepFlag
from controller.mpc import LandingController
from controller.prediction import REF, build_prediction_model
from controller.qp import QPResult, QPStatus


def _approach(ctl: LandingController, plant, steps: int) -> list[Command]:
    cmds = []
    for _ in range(steps):
        cmd = ctl.step(plant.measure())
        cmds.append(cmd)
        plant.advance(cmd.hoist_speed_ref_m_s)
    return cmds


def test_a_none_gap_is_a_dropout_and_bad_heel_rates_are_reported(lin) -> None:
    ctl = LandingController(MPCConfig(dt_s=0.1, horizon_steps=50), lin.model())
    assert ctl.step(Measurement(0.0, 5.0, 15.0, 0.0)).status == Status.OK
    cmd = ctl.step(Measurement(0.1, None, 15.0, 0.0))
    assert cmd.status == Status.GAP_DROPOUT and cmd.flags & StepFlag.GAP_DROPOUT
    assert not cmd.flags & StepFlag.BAD_GAP
    for rate in (math.inf, 3.0, "0.1"):
        cmd = ctl.step(
            Measurement(ctl.clock.last_time_s + 0.1, 5.0, 15.0, 0.0, heel_rate_rad_s=rate)
        )
        assert cmd.status == Status.BAD_MEASUREMENT and cmd.flags & StepFlag.BAD_HEEL_RATE, rate
    ok = ctl.step(Measurement(ctl.clock.last_time_s + 0.1, 5.0, 15.0, 0.0, heel_rate_rad_s=0.001))
    assert not ok.flags & StepFlag.BAD_HEEL_RATE


def test_a_roll_rate_sensor_sharpens_the_deck_speed_estimate(lin) -> None:
    """The gyro reading enters the filter: the roll-rate error shrinks (estimator's own model)."""
    model = build_prediction_model(lin.model().before, 0.1, 0.15)
    rng = np.random.default_rng(6)
    errors = {}
    for with_rate in (False, True):
        kf = KalmanFilter(model, MPCConfig(dt_s=0.1, horizon_steps=50).estimator)
        kf.initialize(20.0, 0.0)
        x = np.array([0.02, 0.0, 0.0, 20.0, 0.0])
        err = []
        for k in range(300):
            x = kf.Ae @ x
            gap = x[3] - model.op.deck_height_m - model.op.deck_slope_m_rad * x[0]
            rate = x[1] + 2e-4 * rng.normal() if with_rate else math.nan
            kf.filter_step(0.0, 0.0, 1, gap + 0.005 * rng.normal(), x[3], x[4], math.nan, rate)
            if k >= 100:
                err.append(kf.x[1] - x[1])
        errors[with_rate] = float(np.sqrt(np.mean(np.square(err))))
    assert errors[True] < 0.5 * errors[False]
    assert kf.std()[1] < 3e-4  # the gyro's noise level


def test_the_command_carries_the_plan_read_only_and_consistent(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.02, seed=1)
    cmds = _approach(ctl, plant, 40)
    cmd = cmds[-1]
    N = cfg.horizon_steps
    assert cmd.phase == Phase.APPROACH and not cmd.fallback
    for a in (cmd.plan_time_s, cmd.plan_gap_m, cmd.plan_speed_ref_m_s):
        assert a.shape == (N + 1,) and not a.flags.writeable
        with pytest.raises(ValueError):
            a[0] = 1.0
    np.testing.assert_allclose(cmd.plan_time_s, cfg.dt_s * np.arange(N + 1))
    assert cmd.plan_speed_ref_m_s[0] == pytest.approx(cmd.hoist_speed_ref_m_s, abs=1e-12)
    assert cmd.plan_speed_ref_m_s[N] == cmd.plan_speed_ref_m_s[N - 1]
    # the gap plan is the QP's prediction of its own plan (independent reconstruction)
    x0 = ctl.planner.initial_state
    X = ctl.qp.states_from_inputs(x0, ctl.planner.plan)
    gap = X @ ctl.prediction_model.C_gap
    np.testing.assert_allclose(cmd.plan_gap_m[1:], gap, atol=1e-10)
    assert cmd.plan_gap_m[0] == pytest.approx(ctl.observer.gap_m(), abs=1e-10)
    np.testing.assert_allclose(cmd.plan_speed_ref_m_s[:N], X[:, REF], atol=1e-12)
    # commands without a plan carry empty arrays
    assert Command(0.0, Phase.APPROACH, Status.OK).plan_gap_m.size == 0


def test_predicted_touchdown_matches_the_plan_and_the_landing(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.02, seed=2, start_height_m=6.0)
    cmds = []
    while math.isnan(plant.contact_time_s) and len(cmds) < 300:
        t = plant.t_s
        cmd = ctl.step(plant.measure())
        cmds.append((t, cmd))
        plant.advance(cmd.hoist_speed_ref_m_s)
    predicted = [(t, c) for t, c in cmds if math.isfinite(c.touchdown_time_s)]
    assert predicted, "the plan never predicted a touchdown within its horizon"
    for _t, c in predicted:
        # the plan's gap crosses zero there (linear interpolation between samples)
        k = int(c.touchdown_time_s // cfg.dt_s)
        w = c.touchdown_time_s / cfg.dt_s - k
        g = (1 - w) * c.plan_gap_m[k] + w * c.plan_gap_m[min(k + 1, cfg.horizon_steps)]
        assert abs(g) < 1e-9
        assert abs(c.touchdown_rel_velocity_m_s) <= cfg.landing.touchdown_speed_m_s + 0.01
    # a prediction about 2 s ahead lands within a few samples of the plant's contact
    t_pred, c_pred = min(predicted, key=lambda tc: abs(tc[1].touchdown_time_s - 2.0))
    assert t_pred + c_pred.touchdown_time_s == pytest.approx(plant.contact_time_s, abs=0.5)


class _Failing:
    """A backend that fails from a given solve on (FAILED or TIMEOUT)."""

    def __init__(self, inner, after: int, status: QPStatus) -> None:
        self.inner, self.after, self.status, self.n = inner, after, status, 0
        self.qp = inner.qp

    def reset(self) -> None:
        self.inner.reset()

    def update_matrices(self) -> None:
        self.inner.update_matrices()

    def solve(self, x0, free_from=None):
        self.n += 1
        if self.n > self.after:
            return QPResult(self.status, np.zeros(self.qp.N), 0.0, 0.0, 7, 1e-3, -1)
        return self.inner.solve(x0, free_from)


@pytest.mark.parametrize("status", [QPStatus.FAILED, QPStatus.TIMEOUT])
def test_solver_failure_holds_the_shifted_plan_then_decelerates_and_holds(lin, status) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    cfg = dataclasses.replace(cfg, measurement=dataclasses.replace(cfg.measurement))
    ctl = LandingController(cfg, lin.model())
    ctl.planner.backend = _Failing(ctl.backend, 30, status)
    plant = lin.Plant(heel0_rad=0.0, seed=3)
    cmds = _approach(ctl, plant, 30)
    last = cmds[-1]
    assert last.hoist_speed_ref_m_s < -1.0  # descending at speed when the solver fails
    cmds = _approach(ctl, plant, 60)
    n_hold = cfg.measurement.max_plan_hold_steps
    for i, c in enumerate(cmds[:n_hold], start=1):
        assert c.fallback and c.status == Status.SOLVER_FAILED
        assert c.flags & StepFlag.PLAN_HELD and c.flags & StepFlag.SOLVER_FAILED
        assert bool(c.flags & StepFlag.SOLVER_TIMEOUT) == (status is QPStatus.TIMEOUT)
        # the previous plan shifted by i steps: its speed plan and its arrays
        assert c.hoist_speed_ref_m_s == pytest.approx(last.plan_speed_ref_m_s[i], abs=1e-12)
        np.testing.assert_array_equal(c.plan_speed_ref_m_s, last.plan_speed_ref_m_s[i:])
        np.testing.assert_array_equal(c.plan_gap_m, last.plan_gap_m[i:])
        assert c.plan_time_s.size == c.plan_gap_m.size
    # then: decelerate and hold, inside the speed, acceleration and jerk limits
    rest = cmds[n_hold:]
    assert all(c.fallback and c.flags & StepFlag.DECELERATING for c in rest)
    assert all(c.plan_gap_m.size == 0 and math.isnan(c.touchdown_time_s) for c in rest)
    r = np.array([c.hoist_speed_ref_m_s for c in cmds])
    du = np.diff(np.concatenate([[last.hoist_speed_ref_m_s], r]))
    assert np.all(np.abs(du) <= cfg.hoist.max_acceleration_m_s2 * cfg.dt_s * (1 + 1e-12))
    assert np.all(np.abs(np.diff(du)) <= cfg.hoist.max_jerk_m_s3 * cfg.dt_s**2 * (1 + 1e-9))
    assert np.all(np.abs(r) <= cfg.hoist.max_lowering_speed_m_s)
    assert r[-1] == 0.0 and np.all(r[-10:] == 0.0)  # stopped, and holding
    assert not any(c.flags & StepFlag.JERK_EXCEEDED for c in cmds)
