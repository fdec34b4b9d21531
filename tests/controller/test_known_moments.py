"""Known heeling moments (other cranes' announced transfers) in the controller and in the
identification.

Oracles: the step response of the linear roll in closed form; a fine reference integration
of a ramp; the controller's own linear test plant (conftest), where an announced moment step
is exactly the plant's, so the disturbance estimate keeps only what is unknown (zero).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller.config import MPCConfig
from controller.identification import known_moment_response_rad
from controller.interface import Phase
from controller.mpc import LandingController
from controller.ship_state import MomentSchedule, ShipStateService
from ship_model.errors import ConfigError
from sim.task import bound_by_iterations

PERIOD_S, ZETA, INERTIA = 16.7, 0.05, 1.04e9
WN = 2 * math.pi / PERIOD_S
A = np.array([[0.0, 1.0], [-(WN**2), -2 * ZETA * WN]])
B = np.array([[0.0], [1.0 / INERTIA]])


def test_step_response_is_the_closed_form() -> None:
    t = np.arange(0.0, 40.0, 0.05)
    m0 = 3.0e6
    resp = known_moment_response_rad(t, np.full(t.size, m0), A=A, B=B)
    wd = WN * math.sqrt(1 - ZETA**2)
    static = m0 / (INERTIA * WN**2)
    ref = static * (
        1
        - np.exp(-ZETA * WN * t) * (np.cos(wd * t) + ZETA / math.sqrt(1 - ZETA**2) * np.sin(wd * t))
    )
    np.testing.assert_allclose(resp, ref, rtol=0, atol=1e-12 * static + 1e-15)


def test_ramp_against_a_fine_reference_and_the_model_switch() -> None:
    t = np.arange(0.0, 30.0, 0.05)
    sched = MomentSchedule(time_s=np.array([3.0, 5.0]), moment_n_m=np.array([0.0, -3e6]))
    m = np.array([sched.at(ti) for ti in t])
    A2 = A * np.array([[1.0, 1.0], [1.3, 1.0]])  # a stiffer roll after the switch
    resp = known_moment_response_rad(t, m, A=A, B=B, switch_time_s=10.0, A_after=A2, B_after=B)

    def f(tt, x):
        a = A if tt < 10.0 else A2
        return a @ x + B[:, 0] * sched.at(tt)

    sol = solve_ivp(f, (0.0, t[-1]), [0.0, 0.0], t_eval=t, max_step=0.005, rtol=1e-10, atol=1e-14)
    static = 3e6 / (INERTIA * WN**2)
    assert np.max(np.abs(resp - sol.y[0])) < 0.01 * static
    with pytest.raises(ConfigError, match="t_s / moment_n_m"):
        known_moment_response_rad(t, m[:-1], A=A, B=B)


class _StepPlant:
    """The conftest plant with its steady moment switched on at ``step_s``."""

    def __init__(self, lin, *, moment_n_m: float, step_s: float, seed: int = 1) -> None:
        self.p = lin.Plant(heel0_rad=0.0, steady_moment_n_m=0.0, seed=seed)
        self.moment_n_m, self.step_s = moment_n_m, step_s

    def measure(self):
        return self.p.measure()

    def advance(self, u: float) -> None:
        if self.p.t_s >= self.step_s - 1e-9:
            self.p.steady_moment_n_m = self.moment_n_m
        self.p.advance(u)


def _approach(lin, *, announced: bool, seconds: float):
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    bound_by_iterations(ctl)
    moment, step_s = 4.0e6, 2.0
    if announced:
        svc = ShipStateService()
        svc.announce(crane="B", start_s=step_s, duration_s=0.0, mass_kg=1e3, x_m=0, y_m=0, z_m=0)
        # a moment step as the plant's: one breakpoint pair around step_s
        ctl.set_known_moments(
            MomentSchedule(time_s=np.array([step_s - 1e-6, step_s]), moment_n_m=[0.0, moment])
        )
    plant = _StepPlant(lin, moment_n_m=moment, step_s=step_s)
    plant.p.start_height_m = 30.0  # a long approach: the step happens mid-descent
    d, err = [], []
    while plant.p.t_s < seconds:
        cmd = ctl.step(plant.measure())
        if cmd.phase is not Phase.APPROACH:
            break
        heel, _, dist, _, _ = ctl.observer.plan_state()
        d.append(dist)
        err.append(heel - plant.p.roll[0])
        plant.advance(cmd.hoist_speed_ref_m_s)
    k_heel = moment / (INERTIA * WN**2)
    return np.array(d), np.array(err), k_heel


def test_an_announced_moment_step_is_not_learnt_as_a_disturbance(lin) -> None:
    d_unknown, err_unknown, static = _approach(lin, announced=False, seconds=12.0)
    d_known, err_known, _ = _approach(lin, announced=True, seconds=12.0)
    n = min(d_unknown.size, d_known.size)
    late = slice(n - 20, n)  # the last 2 s before either ends
    # unannounced: the filter attributes the step to its disturbance (towards M/K);
    # announced: the disturbance stays near zero and the heel estimate closer to the plant's
    assert np.mean(d_unknown[late]) > 0.3 * static
    assert abs(np.mean(d_known[late])) < 0.1 * static
    assert np.sqrt(np.mean(err_known[:n] ** 2)) < np.sqrt(np.mean(err_unknown[:n] ** 2))


def test_zero_schedule_changes_nothing_and_bad_schedules_raise(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    runs = []
    for sched in (None, MomentSchedule.zero()):
        ctl = LandingController(cfg, lin.model())
        bound_by_iterations(ctl)
        ctl.set_known_moments(sched)
        assert ctl.known_moments is None
        plant = lin.Plant(seed=2)
        out = []
        for _ in range(120):
            c = ctl.step(plant.measure())
            out.append(c.hoist_speed_ref_m_s)
            plant.advance(c.hoist_speed_ref_m_s)
        runs.append(out)
    assert runs[0] == runs[1]
    with pytest.raises(ConfigError, match="schedule: expected a MomentSchedule"):
        LandingController(cfg, lin.model()).set_known_moments(lambda t: 0.0)  # type: ignore[arg-type]
