"""The landing QP: LQR equivalence, OSQP = DAQP = a KKT certificate, fixed sparsity, condensing."""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest
import scipy.sparse as sp

from controller.config import MPCConfig, SolverSettings
from controller.prediction import (
    DREF,
    HEEL,
    HEIGHT,
    RATE,
    REF,
    SPEED,
)
from controller.qp import (
    INF,
    LandingQP,
    QPCost,
    QPLimits,
    QPStatus,
    stage_cost,
    terminal_cost,
)
from controller.qp_daqp import DAQPBackend
from controller.qp_osqp import OSQPBackend
from ship_model.errors import ConfigError

TIGHT = SolverSettings(
    osqp_eps_abs=1e-9,
    osqp_eps_rel=1e-9,
    osqp_max_iter=100000,
    osqp_polishing=True,
    daqp_primal_tol=1e-10,
)


#: OSQP's wall-clock limit for the tight reference solves (thousands of iterations: a loaded
#: machine must not turn them into SOLVED_INACCURATE)
REF_TIME_LIMIT_S = 30.0


def _cfg(N: int = 30) -> MPCConfig:
    # tight tolerances and no time limit to speak of (deadline_s = dt_s): reference solves
    return MPCConfig(dt_s=0.1, horizon_steps=N, solver=TIGHT, deadline_s=0.1)


def _unconstrained() -> QPLimits:
    return QPLimits(-math.inf, math.inf, math.inf, math.inf, -math.inf, math.inf, 1.0)


def test_unconstrained_mpc_with_dare_terminal_cost_is_the_lqr(oscillator) -> None:
    cfg = _cfg(20)
    model = oscillator.model()
    cost = QPCost.from_config(cfg)
    qp = LandingQP(model, cost, _unconstrained(), cfg.horizon_steps)
    Q, S, R = stage_cost(model, cost)
    K, P_lqr, _ = control.dlqr(model.A_dev, model.B_dev, Q, np.array([[R]]), S)
    np.testing.assert_allclose(terminal_cost(model, cost), P_lqr, rtol=1e-8, atol=1e-10)
    rng = np.random.default_rng(7)
    backends = (OSQPBackend(qp, cfg, REF_TIME_LIMIT_S), DAQPBackend(qp, cfg))
    for _ in range(3):
        x0 = np.zeros(7)
        x0[HEEL], x0[RATE], x0[2] = rng.normal(0, 0.01, 3)
        x0[HEIGHT], x0[SPEED], x0[REF] = rng.normal(0, [2.0, 0.5, 0.5])
        x0[DREF] = rng.normal(0, 0.02)
        xi = model.T_dev @ x0
        xi[0] -= cost.gap_target_m
        # the whole LQR closed-loop trajectory, not just the first move
        u_lqr = np.zeros(cfg.horizon_steps)
        for k in range(cfg.horizon_steps):
            u_lqr[k] = -(K @ xi)[0]
            xi = model.A_dev @ xi + model.B_dev[:, 0] * u_lqr[k]
        for be in backends:
            res = be.solve(x0)
            assert res.status is QPStatus.SOLVED
            np.testing.assert_allclose(res.du_m_s, u_lqr, atol=1e-6 * max(1, np.abs(u_lqr).max()))
            assert res.gap_slack_m < 1e-8 and res.envelope_slack_m_s < 1e-8


def _kkt_certificate(qp: LandingQP, x0: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, dict]:
    """Solve the condensed QP's KKT system with the active set fixed and check optimality.

    The active set is taken from the nonzero multipliers ``lam``; the solve itself (numpy) and
    the checks (primal feasibility of every row, the sign of every multiplier) are independent
    of the solvers.
    """
    nc = qp.nc
    f, lb, ub = np.zeros(nc), np.zeros(nc), np.zeros(nc)
    ng = qp.Ag.shape[0]
    lg, ug = np.zeros(ng), np.zeros(ng)
    qp.condensed_vectors(x0, f, lb, ub, lg, ug)
    C_all = np.vstack([np.eye(nc), qp.Ag])
    lo_all = np.concatenate([lb, lg])
    hi_all = np.concatenate([ub, ug])
    act = np.flatnonzero(np.abs(lam) > 1e-9)
    side_upper = lam[act] > 0  # DAQP: positive multiplier for an active upper bound
    b_act = np.where(side_upper, hi_all[act], lo_all[act])
    C = C_all[act]
    na = act.size
    K = np.block([[qp.H, C.T], [C, np.zeros((na, na))]])
    sol = np.linalg.solve(K, np.concatenate([-f, b_act]))
    w, mu = sol[:nc], sol[nc:]
    r = C_all @ w
    assert np.all(r >= lo_all - 1e-8) and np.all(r <= hi_all + 1e-8), "primal infeasible"
    # stationarity H w + f + C' mu = 0 with mu >= 0 at upper, <= 0 at lower bounds
    assert np.all(mu[side_upper] >= -1e-8) and np.all(mu[~side_upper] <= 1e-8), "dual sign"
    kinds = {}
    for name, start, count in (
        ("du", 0, qp.N),
        ("slack", qp.N, 2),
        ("speed", nc, qp.N),
        ("jerk", nc + qp.N, qp.N - 1),
        ("gap", nc + 2 * qp.N - 1, qp.N),
        ("envelope", nc + 3 * qp.N - 1, qp.N),
    ):
        kinds[name] = int(np.sum((act >= start) & (act < start + count)))
    return w, kinds


@pytest.mark.parametrize(
    ("height_m", "speed_m_s", "du_prev_m_s"),
    [(6.0, -1.2, -0.05), (1.2, -1.0, 0.0), (0.3, -0.3, 0.02)],
)
def test_osqp_daqp_and_kkt_certificate_agree(height_m, speed_m_s, du_prev_m_s, oscillator) -> None:
    cfg = _cfg(40)
    model = oscillator.model()
    qp = oscillator.qp(cfg, model)
    x0 = np.array([0.015, 0.003, 0.002, height_m, speed_m_s, speed_m_s, du_prev_m_s])
    osqp_be, daqp_be = OSQPBackend(qp, cfg, REF_TIME_LIMIT_S), DAQPBackend(qp, cfg)
    r_o = osqp_be.solve(x0)
    r_d = daqp_be.solve(x0)
    assert r_o.status is QPStatus.SOLVED and r_d.status is QPStatus.SOLVED
    # the same problem again in the full workspace: its multipliers (of every row)
    daqp_be._model.update(f=daqp_be._f, bupper=daqp_be._bu, blower=daqp_be._bl)
    _w, _f, _flag, info = daqp_be._model.solve()
    w_kkt, kinds = _kkt_certificate(qp, x0, np.asarray(info["lam"]))
    # the certificate covers a genuinely constrained plan
    assert kinds["du"] + kinds["jerk"] + kinds["speed"] + kinds["envelope"] + kinds["gap"] >= 3, (
        kinds
    )
    for du in (r_o.du_m_s, r_d.du_m_s):
        np.testing.assert_allclose(du, w_kkt[: qp.N], atol=1e-5)
        # the speed-reference plan, the quantity sent to the drive
        plan = x0[REF] + np.cumsum(du)
        np.testing.assert_allclose(plan, x0[REF] + np.cumsum(w_kkt[: qp.N]), atol=1e-4)


def test_both_backends_report_the_same_active_constraints(oscillator) -> None:
    cfg = _cfg(40)
    qp = oscillator.qp(cfg)
    x0 = np.array([0.015, 0.003, 0.0, 6.0, -1.2, -1.2, -0.05])
    r_o = OSQPBackend(qp, cfg, REF_TIME_LIMIT_S).solve(x0)
    r_d = DAQPBackend(qp, cfg).solve(x0)
    X_o = qp.states_from_inputs(x0, r_o.du_m_s)
    X_d = qp.states_from_inputs(x0, r_d.du_m_s)
    lim = qp.limits
    for du in (r_o.du_m_s, r_d.du_m_s):
        assert np.all(np.abs(du) <= lim.du_max_m_s + 1e-7)
    speed_o = np.abs(X_o[:, REF] - lim.speed_min_m_s) < 1e-6
    speed_d = np.abs(X_d[:, REF] - lim.speed_min_m_s) < 1e-6
    assert speed_o.any() and np.array_equal(speed_o, speed_d)
    acc_o = np.abs(np.abs(r_o.du_m_s) - lim.du_max_m_s) < 1e-6
    acc_d = np.abs(np.abs(r_d.du_m_s) - lim.du_max_m_s) < 1e-6
    assert np.array_equal(acc_o, acc_d)


def test_relinearisation_keeps_the_sparsity_and_updates_values(oscillator) -> None:
    """A new operating point changes the vectors' x0-gains only; a new drive lag the values.

    The roll is eliminated from the QP (its trajectory is a function of x0), so another
    gantry's load or the container's weight on the ship leaves P and A unchanged; a model with
    another drive lag changes their values, never their pattern. Either way the updated
    workspaces solve like a fresh setup.
    """
    cfg = _cfg(25)
    qp = oscillator.qp(cfg)
    P0, A0, Lx0, Qlin0 = qp.P.copy(), qp.A.copy(), qp.Lx.copy(), qp.Qlin.copy()
    osqp_be, daqp_be = OSQPBackend(qp, cfg, REF_TIME_LIMIT_S), DAQPBackend(qp, cfg)
    x0 = np.array([0.01, 0.002, 0.0, 2.0, -0.8, -0.8, 0.0])
    osqp_be.solve(x0)
    daqp_be.solve(x0)
    # very different operating points, including a zero deck slope (values that vanish), and
    # a different drive lag
    for new, same_matrices in (
        (oscillator.model(slope=0.0, period_s=11.0, heel=0.03), True),
        (oscillator.model(slope=-5.0, zeta=0.2), True),
        (oscillator.model(drive_lag_s=0.3), False),
    ):
        qp.set_model(new)
        assert np.array_equal(qp.P.indices, P0.indices) and np.array_equal(qp.P.indptr, P0.indptr)
        assert np.array_equal(qp.A.indices, A0.indices) and np.array_equal(qp.A.indptr, A0.indptr)
        if same_matrices:
            np.testing.assert_array_equal(qp.A.data, A0.data)
            assert not np.allclose(qp.Lx, Lx0) or not np.allclose(qp.Qlin, Qlin0)
        else:
            assert not np.allclose(qp.A.data, A0.data)
        osqp_be.update_matrices()
        daqp_be.update_matrices()
        fresh = LandingQP(new, QPCost.from_config(cfg), QPLimits.from_config(cfg), 25)
        ref = DAQPBackend(fresh, cfg).solve(x0)
        assert ref.status is QPStatus.SOLVED
        np.testing.assert_allclose(osqp_be.solve(x0).du_m_s, ref.du_m_s, atol=1e-5)
        np.testing.assert_allclose(daqp_be.solve(x0).du_m_s, ref.du_m_s, atol=1e-8)
        assert sp.linalg.norm(fresh.P - qp.P) < 1e-12 * sp.linalg.norm(fresh.P)


def test_condensed_problem_is_the_sparse_problem(oscillator) -> None:
    cfg = _cfg(15)
    qp = oscillator.qp(cfg)
    rng = np.random.default_rng(3)
    x0 = np.array([0.01, -0.002, 0.001, 1.0, -0.5, -0.5, 0.01])
    f, lb, ub = np.zeros(qp.nc), np.zeros(qp.nc), np.zeros(qp.nc)
    ng = qp.Ag.shape[0]
    lg, ug = np.zeros(ng), np.zeros(ng)
    qp.condensed_vectors(x0, f, lb, ub, lg, ug)
    w0 = np.zeros(qp.nc)
    z0 = qp.sparse_point(x0, w0)
    for _ in range(3):
        w = rng.normal(size=qp.nc) * 0.01
        z = qp.sparse_point(x0, w)
        dense = 0.5 * w @ qp.H @ w + f @ w
        assert dense - (0.5 * w0 @ qp.H @ w0) == pytest.approx(
            qp.objective(x0, z) - qp.objective(x0, z0), rel=1e-9, abs=1e-12
        )
        # the dynamics rows hold exactly for the lifted point
        q, lo, hi = np.zeros(qp.n), np.zeros(qp.m), np.zeros(qp.m)
        qp.sparse_vectors(x0, q, lo, hi)
        dyn = slice(qp.r_dyn, qp.r_speed)
        np.testing.assert_allclose((qp.A @ z)[dyn], lo[dyn], atol=1e-12)
        # general rows of the condensed form are rows of the sparse form
        # condensed rows: A_I E w = A_I z - A_I M0 x0, and Gg = Lx_I - A_I M0
        rows = qp.condensed_rows
        lifted = (qp.A @ z)[rows] + qp.Gg @ x0 - qp.Lx[rows] @ x0
        np.testing.assert_allclose(qp.Ag @ w, lifted, atol=1e-9)
    assert np.all(ub[qp.N :] == INF)
    assert lb[0] == max(-qp.limits.du_max_m_s, x0[DREF] - qp.limits.ddu_max_m_s)


def test_config_limits_are_mapped() -> None:
    cfg = dataclasses.replace(_cfg(), dt_s=0.05, deadline_s=0.05)
    lim = QPLimits.from_config(cfg)
    margin = cfg.solver.constraint_margin_m_s
    assert lim.du_max_m_s == pytest.approx(cfg.hoist.max_acceleration_m_s2 * 0.05 - margin)
    assert lim.ddu_max_m_s == pytest.approx(cfg.hoist.max_jerk_m_s3 * 0.05**2 - margin)
    assert lim.speed_min_m_s == pytest.approx(-cfg.hoist.max_lowering_speed_m_s + margin)
    assert lim.gap_min_m == pytest.approx(
        -cfg.landing.touchdown_speed_m_s / cfg.landing.envelope_gain_1_s
    )


def _land_state_feedback(oscillator, gap_min_m: float | None) -> tuple[float, float]:
    """State-feedback landing on the exact model (10 m, deck rolling); (contact time, v_rel)."""
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="daqp")
    model = oscillator.model()
    lim = QPLimits.from_config(cfg)
    if gap_min_m is not None:
        lim = dataclasses.replace(lim, gap_min_m=gap_min_m)
    qp = LandingQP(model, QPCost.from_config(cfg), lim, cfg.horizon_steps)
    be = DAQPBackend(qp, cfg)
    fine = oscillator.model(dt_s=cfg.dt_s / 10)
    x = np.array([0.02, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    r = du_prev = t = 0.0
    for _ in range(300):
        x0 = x.copy()
        x0[REF], x0[DREF] = r, du_prev
        du_prev = float(be.solve(x0).du_m_s[0])
        r += du_prev
        for _ in range(10):
            x[:5] = fine.Ae @ x[:5] + fine.Be[:, 0] * r
            t += cfg.dt_s / 10
            if fine.C_gap @ x <= 0.0:
                return t, float(fine.C_vrel @ x)
    return math.inf, math.nan


def test_the_gap_floor_makes_contact_happen(oscillator) -> None:
    """A literal gap >= 0 makes every plan arrive at zero relative speed: the container creeps.

    With the floor -v_touch/kappa the envelope sets the contact speed, about v_touch.
    """
    v_touch = MPCConfig(dt_s=0.1, horizon_steps=50).landing.touchdown_speed_m_s
    t_floor, v_floor = _land_state_feedback(oscillator, None)
    t_zero, v_zero = _land_state_feedback(oscillator, 0.0)
    assert 0.5 * v_touch <= -v_floor <= 1.05 * v_touch
    assert abs(v_zero) < 0.05 * v_touch  # arrives at a standstill (creeps onto the deck)
    assert t_floor < t_zero


@pytest.mark.parametrize(
    ("height_m", "speed_m_s", "du_prev_m_s"),
    [(6.0, -1.2, -0.05), (1.2, -1.0, 0.0), (0.3, -0.3, 0.02)],
)
def test_both_backends_equal_an_independent_ipopt_solve(
    height_m, speed_m_s, du_prev_m_s, ipopt_qp, oscillator
) -> None:
    """The QP's solution equals CasADi Opti + IPOPT on the same problem to 1e-4 on the first
    input and on the plan. DAQP at its default settings; OSQP at tight tolerances (at its
    default 1e-4 the plan is within ~1e-3 of the solution)."""
    cfg = _cfg(30)
    qp = oscillator.qp(cfg)
    x0 = np.array([0.015, 0.003, 0.002, height_m, speed_m_s, speed_m_s, du_prev_m_s])
    z = ipopt_qp(qp, x0)
    du_ref = z[qp.iu0 : qp.iu0 + qp.N]
    default = dataclasses.replace(cfg, solver=SolverSettings())
    for res in (
        DAQPBackend(qp, default).solve(x0),
        OSQPBackend(qp, cfg, REF_TIME_LIMIT_S).solve(x0),
    ):
        assert res.status is QPStatus.SOLVED
        assert abs(res.du_m_s[0] - du_ref[0]) < 1e-4
        np.testing.assert_allclose(res.du_m_s, du_ref, atol=1e-4)
        np.testing.assert_allclose(np.cumsum(res.du_m_s), np.cumsum(du_ref), atol=1e-4)
        assert res.envelope_slack_m_s == pytest.approx(max(z[qp.ise], 0.0), abs=1e-4)
    # the reference is a genuinely constrained plan: some hard limit is active in it
    X = qp.states_from_inputs(x0, du_ref)
    lim = qp.limits
    active = (
        np.isclose(np.abs(du_ref[1:]), lim.du_max_m_s * lim.plan_du_fraction, atol=1e-7).any()
        or np.isclose(X[:, REF], lim.speed_min_m_s, atol=1e-7).any()
        or np.isclose(np.abs(np.diff(du_ref)), lim.ddu_max_m_s, atol=1e-7).any()
        or z[qp.ise] > 1e-6
    )
    assert active


def test_acceleration_scale_is_the_problem_with_the_smaller_limit(oscillator) -> None:
    """`set_acceleration_scale(c)` on either backend solves the QP built with ``c*du_max``
    (an independent setup), and keeps doing so after a relinearisation."""
    cfg = _cfg(30)
    lim = QPLimits.from_config(cfg)
    cost = QPCost.from_config(cfg)
    x0 = np.array([0.01, 0.002, 0.0, 4.0, -1.3, -1.3, 0.0])  # must brake hard
    qp = LandingQP(oscillator.model(), cost, lim, 30)
    backends = (OSQPBackend(qp, cfg, REF_TIME_LIMIT_S), DAQPBackend(qp, cfg))
    full = backends[1].solve(x0)
    assert np.max(np.abs(full.du_m_s)) > 0.55 * lim.du_max_m_s  # the halved limit will bind
    for be in backends:
        be.set_acceleration_scale(0.5)
        assert be.acceleration_scale == 0.5
    half = dataclasses.replace(lim, du_max_m_s=0.5 * lim.du_max_m_s)
    for k, model in enumerate(
        (oscillator.model(), oscillator.model(slope=-5.0, period_s=11.0, heel=0.03))
    ):
        if k:
            qp.set_model(model)
            for be in backends:
                be.update_matrices()
        ref = DAQPBackend(LandingQP(model, cost, half, 30), cfg).solve(x0)
        assert ref.status is QPStatus.SOLVED
        assert np.max(np.abs(ref.du_m_s)) <= half.du_max_m_s * (1 + 1e-9)
        o, d = (be.solve(x0) for be in backends)
        np.testing.assert_allclose(d.du_m_s, ref.du_m_s, atol=1e-8)
        np.testing.assert_allclose(o.du_m_s, ref.du_m_s, atol=1e-5)
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ConfigError, match="acceleration_scale"):
            backends[0].set_acceleration_scale(bad)


@pytest.mark.parametrize("backend", ["osqp", "daqp"])
def test_a_cut_iteration_limit_times_out_and_none_restores_the_configured_one(
    backend, oscillator
) -> None:
    cfg = _cfg(40)
    qp = oscillator.qp(cfg)
    x0 = np.array([0.015, 0.003, 0.002, 6.0, -1.2, -1.2, -0.05])

    def fresh():
        return OSQPBackend(qp, cfg, REF_TIME_LIMIT_S) if backend == "osqp" else DAQPBackend(qp, cfg)

    full = fresh().solve(x0)
    assert full.status is QPStatus.SOLVED and full.iterations >= 4
    cut = full.iterations // 2
    be = fresh()
    be.set_iteration_limit(cut)
    short = be.solve(x0)
    assert short.status is QPStatus.TIMEOUT
    assert 0 < short.iterations <= cut
    restored = fresh()
    restored.set_iteration_limit(cut)
    restored.set_iteration_limit(None)
    again = restored.solve(x0)
    assert again.status is QPStatus.SOLVED and again.iterations == full.iterations
    assert np.array_equal(again.du_m_s, full.du_m_s)
    for bad in (0, -3, 100001, 2.5, True, "25"):
        with pytest.raises(ConfigError, match=r"iterations: .*\[1, 100000\]"):
            be.set_iteration_limit(bad)  # type: ignore[arg-type]
