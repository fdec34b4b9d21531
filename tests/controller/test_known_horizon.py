"""Known inputs over the plan's horizon: a heeling-moment schedule and a deck offset schedule.

Oracles: the landing problem written out from its definition (the gap ``h - c*dphi - z``, the
relative velocity ``v - c*p - zd``, the roll stepped by hand with the disturbance state
``d_k = d_0 + M_k/K``), whose linear cost term is its exact gradient at zero (a quadratic:
central differences) and whose bounds are read off the stepped trajectory; a constant moment
schedule is the disturbance it holds (the plan without a schedule, ``d_0 + M/K``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.config import MPCConfig, SolverSettings
from controller.planner import Planner
from controller.prediction import DIST, DREF, HEEL, HEIGHT, RATE, REF, SPEED
from controller.qp import INF, terminal_cost
from controller.qp_daqp import DAQPBackend
from controller.qp_osqp import OSQPBackend
from ship_model.errors import ConfigError

N = 30


def _cfg(backend: str = "osqp") -> MPCConfig:
    if backend == "daqp_blocked":
        solver = SolverSettings(daqp_move_blocks=8)
        return MPCConfig(dt_s=0.1, horizon_steps=N, deadline_s=0.1, backend="daqp", solver=solver)
    return MPCConfig(dt_s=0.1, horizon_steps=N, deadline_s=0.1, backend=backend)


def _schedules(n1: int) -> tuple[np.ndarray, np.ndarray]:
    """A moment ramp starting 1 s ahead and a deck sinking along it (N*m, m)."""
    t = np.arange(n1) * 0.1
    ramp = np.clip((t - 1.0) / 1.5, 0.0, 1.0)
    return -4.0e7 * ramp, -0.03 * ramp + 0.004 * np.sin(t)


def _x0() -> np.ndarray:
    x0 = np.zeros(7)
    x0[HEEL], x0[RATE], x0[DIST] = 0.004, -0.001, 0.002
    x0[HEIGHT], x0[SPEED], x0[REF], x0[DREF] = 1.5, -0.3, -0.3, 0.01
    return x0


class Oracle:
    """The sparse problem at ``x0`` with the known inputs, from its definition."""

    def __init__(self, qp, x0, moment, deck) -> None:
        self.qp, self.x0 = qp, x0
        model, cost = qp.model, qp.cost
        self.c = model.deck_slope_m_rad
        self.dt = model.dt_s
        K = model.op.stiffness_n_m_rad
        Ar = np.asarray(model.A)[:3, :3]
        roll = np.zeros((N + 1, 3))
        roll[0] = x0[0:3]
        roll[0, 2] = x0[DIST] + moment[0] / K
        for k in range(N):
            roll[k + 1] = Ar @ roll[k]
            roll[k + 1, 2] = x0[DIST] + moment[k + 1] / K  # stepped by hand
        self.roll = roll
        self.deck = np.asarray(deck, dtype=float)
        zd = np.empty(N + 1)
        zd[1:N] = (self.deck[2:] - self.deck[:-2]) / (2 * self.dt)
        zd[0] = (self.deck[1] - self.deck[0]) / self.dt
        zd[N] = (self.deck[N] - self.deck[N - 1]) / self.dt
        self.deck_rate = zd
        self.P_f = terminal_cost(model, cost)
        self.cost = cost

    def objective(self, z: np.ndarray) -> float:
        qp, x0, c, dt, w = self.qp, self.x0, self.c, self.dt, self.cost
        h = np.empty(N + 1)
        v = np.empty(N + 1)
        r = np.empty(N + 1)
        h[0], v[0], r[0] = x0[HEIGHT], x0[SPEED], x0[REF]
        for k in range(1, N + 1):
            h[k], v[k], r[k] = z[qp.ix(k, HEIGHT)], z[qp.ix(k, SPEED)], z[qp.ix(k, REF)]
        u = z[qp.iu0 : qp.iu0 + N]
        du_prev = np.concatenate([[x0[DREF]], u])
        J = 0.0
        for k in range(N):
            gap = h[k] - c * self.roll[k, 0] - self.deck[k]
            vrel = v[k] - c * self.roll[k, 1] - self.deck_rate[k]
            J += dt * (
                w.gap_weight_1_m2 * (gap - w.gap_target_m) ** 2
                + w.relative_velocity_weight_s2_m2 * vrel**2
                + w.acceleration_weight_s4_m2 * (u[k] / dt) ** 2
                + w.jerk_weight_s6_m2 * ((u[k] - du_prev[k]) / dt**2) ** 2
            )
        dphi, p, d = self.roll[N]
        xi = np.array(
            [h[N] - self.deck[N] - c * d - w.gap_target_m, v[N], r[N], du_prev[N], dphi - d, p]
        )
        J += xi @ self.P_f @ xi
        sg, se = z[qp.isg], z[qp.ise]
        J += w.slack_linear_weight * (sg + se) + w.slack_quadratic_weight * (sg**2 + se**2)
        return float(J)

    def gradient_at_zero(self) -> np.ndarray:
        n = self.qp.n
        g = np.empty(n)
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1.0
            g[i] = 0.5 * (self.objective(e) - self.objective(-e))
        return g

    def bounds(self, free_from: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The gap rows' lower bounds, and the envelope and cap rows' upper ones (k = 1..N)."""
        qp, c = self.qp, self.c
        lo = np.asarray(qp.l0, dtype=float).copy()
        hi = np.asarray(qp.u0, dtype=float).copy()
        for k in range(N):
            dphi, p, _ = self.roll[k + 1]
            rise = c * dphi + self.deck[k + 1]
            speed = c * p + self.deck_rate[k + 1]
            lo[qp.r_gap + k] += rise
            for i, (v_i, kap) in enumerate(qp.envelope):
                hi[qp.r_env + i * N + k] = v_i - speed - kap * rise
            if free_from is not None and k >= free_from:
                lo[qp.r_gap + k] = -INF
                for i in range(qp.n_env):
                    hi[qp.r_env + i * N + k] = INF
                hi[qp.r_cap + k] = qp.cap_speed_m_s - speed
        return lo, hi


def _known(moment: np.ndarray, deck: np.ndarray) -> np.ndarray:
    return np.concatenate([moment, deck])


@pytest.mark.parametrize("free_from", [None, 12])
def test_sparse_vectors_are_the_problem_stepped_by_hand(oscillator, free_from) -> None:
    cfg = _cfg()
    qp = oscillator.qp(cfg)
    x0 = _x0()
    moment, deck = _schedules(N + 1)
    oracle = Oracle(qp, x0, moment, deck)
    q, lo, hi = np.empty(qp.n), np.empty(qp.m), np.empty(qp.m)
    qp.sparse_vectors(x0, q, lo, hi, free_from, known=_known(moment, deck))
    q_ref = oracle.gradient_at_zero()
    np.testing.assert_allclose(q, q_ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(q_ref)))
    lo_ref, hi_ref = oracle.bounds(free_from)
    rows = np.r_[qp.r_gap : qp.r_slack]
    np.testing.assert_allclose(lo[rows], lo_ref[rows], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hi[rows], hi_ref[rows], rtol=0, atol=1e-9)
    # the oracle depends on the moments: the test is not vacuous
    plain = Oracle(qp, x0, np.zeros(N + 1), np.zeros(N + 1))
    assert np.max(np.abs(plain.bounds(free_from)[0][rows] - lo_ref[rows])) > 1e-3
    # the backend's buffer is the same map (its q in OSQP's scaled variables: times c*D)
    be = OSQPBackend(qp, cfg)
    be.solve(x0, free_from, known=_known(moment, deck))
    qs = q * be._cost_scale * be._D
    np.testing.assert_allclose(be._q, qs, rtol=1e-12, atol=1e-12 * np.max(np.abs(qs)))
    np.testing.assert_allclose(be._u[rows], hi[rows], rtol=0, atol=1e-12)


@pytest.mark.parametrize("free_from", [None, 12])
def test_condensed_vectors_are_the_sparse_ones_condensed(oscillator, free_from) -> None:
    cfg = _cfg("daqp")
    qp = oscillator.qp(cfg)
    x0 = _x0()
    moment, deck = _schedules(N + 1)
    oracle = Oracle(qp, x0, moment, deck)
    kv = _known(moment, deck)
    ng = qp.Ag.shape[0]
    f, lb, ub = np.empty(qp.nc), np.empty(qp.nc), np.empty(qp.nc)
    lg, ug = np.empty(ng), np.empty(ng)
    qp.condensed_vectors(x0, f, lb, ub, lg, ug, free_from, known=kv)
    # f = E'(P M0 x0 + q): the condensed gradient of the oracle's objective
    Pu = qp.P.toarray()
    P = Pu + np.triu(Pu, 1).T
    f_ref = qp._E.T @ (P @ (qp._M0 @ x0) + oracle.gradient_at_zero())
    np.testing.assert_allclose(f, f_ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(f_ref)))
    lo_ref, hi_ref = oracle.bounds(free_from)
    rows = qp.condensed_rows
    shift = np.asarray(qp.A[rows, :] @ (qp._M0 @ x0))  # the states' free response
    sel = rows >= qp.r_gap
    np.testing.assert_allclose(lg[sel], (lo_ref[rows] - shift)[sel], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ug[sel], (hi_ref[rows] - shift)[sel], rtol=0, atol=1e-9)
    be = DAQPBackend(qp, cfg)
    be.solve(x0, free_from, known=kv)
    np.testing.assert_allclose(be._f, f, rtol=1e-12, atol=1e-12 * np.max(np.abs(f)))
    nc = qp.nc
    np.testing.assert_allclose(be._bu[nc:][sel], ug[sel], rtol=0, atol=1e-12)
    np.testing.assert_allclose(be._bl[nc:][sel], lg[sel], rtol=0, atol=1e-12)


def _planner(oscillator, backend: str) -> Planner:
    cfg = _cfg(backend)
    point = oscillator.point()
    return Planner(cfg, point, point, solver_time_limit_s=1e3)


def _solve(pl: Planner, x0: np.ndarray, t: float = 0.0, **known):
    return pl.solve(
        roll_state=(x0[HEEL], x0[RATE], x0[DIST]),
        height_m=x0[HEIGHT] + pl.model.op.deck_height_m,
        height_shift_m=0.0,
        speed_m_s=x0[SPEED],
        speed_ref_m_s=x0[REF],
        change_m_s=x0[DREF],
        time_s=t,
        **known,
    )


@pytest.mark.parametrize("backend", ["osqp", "daqp", "daqp_blocked"])
def test_zero_schedules_give_the_plan_without_them_to_the_bit(oscillator, backend) -> None:
    x0 = _x0()
    a, b = _planner(oscillator, backend), _planner(oscillator, backend)
    zeros = np.zeros(N + 1)
    for step in range(5):
        x = x0.copy()
        x[HEIGHT] -= 0.03 * step
        sa = _solve(a, x, t=0.1 * step)
        sb = _solve(b, x, t=0.1 * step, known_moment_n_m=zeros, deck_offset_m=zeros)
        assert sa.solved and sb.solved
        assert sa.change_m_s == sb.change_m_s
        np.testing.assert_array_equal(a.plan, b.plan)
        np.testing.assert_array_equal(a.command_plan()[1], b.command_plan()[1])


@pytest.mark.parametrize("backend", ["osqp", "daqp", "daqp_blocked"])
def test_a_constant_moment_is_the_disturbance_it_holds(oscillator, backend) -> None:
    x0 = _x0()
    a, b = _planner(oscillator, backend), _planner(oscillator, backend)
    m = -3.0e7
    xa = x0.copy()
    xa[DIST] += m / a.model.op.stiffness_n_m_rad
    sa = _solve(a, xa)
    sb = _solve(b, x0, known_moment_n_m=np.full(N + 1, m))
    assert sa.solved and sb.solved
    np.testing.assert_allclose(b.plan, a.plan, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.command_plan()[1], a.command_plan()[1], rtol=0, atol=1e-9)


def test_the_plans_predicted_gap_is_the_stepped_trajectory(oscillator) -> None:
    pl = _planner(oscillator, "daqp")
    x0 = _x0()
    moment, deck = _schedules(N + 1)
    step = _solve(pl, x0, known_moment_n_m=moment, deck_offset_m=deck)
    assert step.solved
    oracle = Oracle(pl.qp, x0, moment, deck)
    X = pl.qp.states_from_inputs(x0, pl.plan)
    h = np.concatenate([[x0[HEIGHT]], X[:, HEIGHT]])
    gap_ref = h - oracle.c * oracle.roll[:, 0] - deck
    np.testing.assert_allclose(pl.command_plan()[1], gap_ref, rtol=0, atol=1e-12)
    # the same plan without the known inputs predicts another gap: the test is not vacuous
    plain = Oracle(pl.qp, x0, np.zeros(N + 1), np.zeros(N + 1))
    assert np.max(np.abs(h - plain.c * plain.roll[:, 0] - gap_ref)) > 0.02


def test_a_schedule_of_the_wrong_length_is_refused(oscillator) -> None:
    pl = _planner(oscillator, "osqp")
    with pytest.raises(ConfigError, match=r"known_moment_n_m: expected shape \(31,\)"):
        _solve(pl, _x0(), known_moment_n_m=np.zeros(N))
    assert math.isfinite(_solve(pl, _x0(), deck_offset_m=np.zeros(N + 1)).change_m_s)


class _Capture:
    """A backend proxy that keeps the known inputs of every solve."""

    def __init__(self, inner) -> None:
        self.inner, self.qp, self.known = inner, inner.qp, []

    def solve(self, x0, free_from=None, known=None):
        self.known.append(None if known is None else known.copy())
        return self.inner.solve(x0, free_from, known=known)

    def reset(self) -> None:
        self.inner.reset()

    def update_matrices(self) -> None:
        self.inner.update_matrices()


def test_the_controller_passes_the_schedule_sampled_over_its_horizon(lin) -> None:
    from controller.mpc import LandingController
    from controller.ship_state import MomentSchedule
    from sim.task import bound_by_iterations

    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    bound_by_iterations(ctl)
    sched = MomentSchedule(time_s=[3.0, 4.5], moment_n_m=[0.0, -4.0e6], deck_offset_m=[0.0, -0.02])
    ctl.set_known_moments(sched)
    cap = _Capture(ctl.backend)
    ctl.set_backend(cap)
    plant = lin.Plant(seed=3)
    plant.start_height_m = 30.0
    times = []
    for _ in range(40):
        meas = plant.measure()
        n_before = len(cap.known)
        cmd = ctl.step(meas)
        if len(cap.known) > n_before:
            times.append(meas.time_s)
        plant.advance(cmd.hoist_speed_ref_m_s)
    assert len(times) > 20
    n1 = 51
    k = np.arange(n1) * 0.1
    for t, kv in zip(times, cap.known[-len(times) :], strict=True):
        m_ref = np.array([sched.at(t + kk + 0.05) for kk in k])
        z_ref = np.array([sched.deck_at(t + kk) for kk in k]) - sched.deck_at(t)
        np.testing.assert_allclose(kv[:n1], m_ref, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(kv[n1:], z_ref, rtol=0, atol=1e-15)
    # the ramp lies ahead of the first plans, and is seen there
    assert np.min(cap.known[-len(times)][:n1]) < -3.9e6
