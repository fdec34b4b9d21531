"""The floor MPC (`benchmarks.floor`): its condensed QP against the sparse QP solved by OSQP, its
prediction against the model stepped by hand and against the oscillator's closed form, its
closed loop landing inside the limits, and `run_floor`'s keys. No timing is asserted."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks.floor import (  # noqa: E402
    FloorConfig,
    FloorMPC,
    discrete_model,
    initial_state,
    run_floor,
)
from ship_model.errors import ConfigError  # noqa: E402

C = FloorConfig().lever_m
#: States [phi, p, h, r]: descending 10 m up (speed bound active), braking near the deck
#: (acceleration bounds active), riding just above the rising deck (gap rows active).
STATES = {
    "descending": np.array([math.radians(1.5), 0.0, 10.0 + C * math.radians(1.5), -1.45]),
    "braking": np.array([math.radians(-1.0), 0.01, 1.5 + C * math.radians(-1.0), -1.0]),
    "riding": np.array([math.radians(0.5), 0.02, 0.002 + C * math.radians(0.5), 0.1]),
}


def sparse_inputs(cfg: FloorConfig, x0: np.ndarray) -> np.ndarray:
    """The same problem with the states as variables, ``z = [x_1..x_N, u_0..u_{N-1}]``, by OSQP
    at tight tolerances (polished): the inputs ``u_0..u_{N-1}``."""
    N, c = cfg.horizon_steps, cfg.lever_m
    Ad, Bd = discrete_model(cfg)
    nx = 4 * N
    Cg, Cs = np.array([-c, 0.0, 1.0, 0.0]), np.array([0.0, -c, 0.0, 1.0])
    Qx = cfg.q_gap * np.outer(Cg, Cg) + cfg.q_speed * np.outer(Cs, Cs)
    P = sp.block_diag([sp.kron(sp.eye(N), Qx), cfg.r_du * sp.eye(N)], format="csc")
    q = np.concatenate([np.tile(-cfg.q_gap * cfg.target_gap_m * Cg, N), np.zeros(N)])
    # dynamics: x_{i+1} - Ad x_i - Bd u_i = 0 (x_0 given)
    Ax = sp.eye(nx) - sp.kron(sp.eye(N, k=-1), Ad)
    Au = -sp.kron(sp.eye(N), Bd[:, None])
    beq = np.zeros(nx)
    beq[:4] = Ad @ x0
    du, vmax = cfg.accel_max_m_s2 * cfg.dt_s, cfg.speed_max_m_s
    rows = [
        (sp.hstack([Ax, Au]), beq, beq),
        (sp.hstack([sp.kron(sp.eye(N), Cg[None, :]), sp.csc_matrix((N, N))]), 0.0, np.inf),
        (sp.hstack([sp.kron(sp.eye(N), np.eye(4)[3:]), sp.csc_matrix((N, N))]), -vmax, vmax),
        (sp.hstack([sp.csc_matrix((N, nx)), sp.eye(N)]), -du, du),
    ]
    A = sp.vstack([r[0] for r in rows], format="csc")
    lo = np.concatenate([np.broadcast_to(r[1], r[0].shape[0]) for r in rows])
    hi = np.concatenate([np.broadcast_to(r[2], r[0].shape[0]) for r in rows])
    solver = osqp.OSQP()
    solver.setup(
        P, q, A, lo, hi, eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=200000,
        verbose=False,
    )  # fmt: skip
    res = solver.solve(raise_error=False)
    assert res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    assert res.info.status_polish == 1  # the polished (active-set) solution
    return res.x[nx:]


@pytest.mark.parametrize("N", [20, 50])
@pytest.mark.parametrize("name", list(STATES))
def test_condensed_qp_matches_sparse_osqp(N: int, name: str) -> None:
    cfg = FloorConfig(horizon_steps=N)
    mpc = FloorMPC(cfg)
    u0 = mpc.step(STATES[name])
    assert mpc.exitflag == 1
    u = sparse_inputs(cfg, STATES[name])
    assert u0 == pytest.approx(u[0], abs=1e-6)
    np.testing.assert_allclose(mpc.solution, u, atol=1e-6)  # the whole plan


#: Which constraints each state makes active at the optimum (simple ``|du|``, gap, speed rows).
ACTIVE = {"descending": "speed", "braking": "simple", "riding": "gap"}


@pytest.mark.parametrize("name", list(STATES))
def test_states_exercise_the_constraints(name: str) -> None:
    """The oracle comparison means something: each state has its kind of row active."""
    N = 20
    mpc = FloorMPC(FloorConfig(horizon_steps=N))
    mpc.step(STATES[name])
    w = mpc.solution
    _f, bu, bl = mpc.vectors(STATES[name])
    Aw = np.concatenate([w, mpc.A_g @ w])
    active = (np.abs(Aw - bu) < 1e-7) | (np.abs(Aw - bl) < 1e-7)
    groups = {"simple": active[:N], "gap": active[N : 2 * N], "speed": active[2 * N :]}
    assert groups[ACTIVE[name]].any()


def test_prediction_matrices_match_stepping_the_model() -> None:
    cfg = FloorConfig(horizon_steps=30)
    mpc = FloorMPC(cfg)
    rng = np.random.default_rng(1)
    x0, w = rng.normal(size=4), rng.normal(size=30) * 0.05
    x, traj = x0.copy(), []
    for u in w:
        x = mpc.Ad @ x + mpc.Bd * u
        traj.append(x)
    np.testing.assert_allclose(mpc.Phi @ x0 + mpc.Gamma @ w, np.concatenate(traj), atol=1e-12)
    # the linear term and the rows are those of the predicted gap and speed reference
    gap = np.array([t[2] - cfg.lever_m * t[0] for t in traj])
    np.testing.assert_allclose(mpc.A_g[:30] @ w - mpc.vectors(x0)[2][30:60], gap, atol=1e-12)


def test_discrete_model_is_the_exact_solution() -> None:
    """Roll: the damped oscillator's closed form; hoist: h += dt*(r + du), r += du."""
    cfg = FloorConfig(natural_period_s=12.0, damping_ratio=0.1, dt_s=0.25)
    Ad, Bd = discrete_model(cfg)
    wn = 2 * math.pi / cfg.natural_period_s
    z, t = cfg.damping_ratio, cfg.dt_s
    wd = wn * math.sqrt(1 - z**2)
    phi0, p0 = 0.03, -0.01
    e = math.exp(-z * wn * t)
    phi = e * (phi0 * math.cos(wd * t) + (p0 + z * wn * phi0) / wd * math.sin(wd * t))
    eps = 1e-7
    phi_eps = math.exp(-z * wn * (t + eps)) * (
        phi0 * math.cos(wd * (t + eps)) + (p0 + z * wn * phi0) / wd * math.sin(wd * (t + eps))
    )
    x = Ad @ np.array([phi0, p0, 2.0, -0.5]) + Bd * 0.05
    assert x[0] == pytest.approx(phi, abs=1e-14)
    assert x[1] == pytest.approx((phi_eps - phi) / eps, abs=1e-8)
    assert x[2] == pytest.approx(2.0 + t * (-0.5 + 0.05), abs=1e-14)
    assert x[3] == pytest.approx(-0.45, abs=1e-15)


def test_closed_loop_lands_inside_the_limits() -> None:
    cfg = FloorConfig(horizon_steps=20)
    mpc = FloorMPC(cfg)
    x = initial_state(cfg, seed=3)
    gaps, refs, dus = [], [], []
    for _ in range(250):
        du = mpc.step(x)
        assert mpc.exitflag == 1
        x = mpc.Ad @ x + mpc.Bd * du
        gaps.append(x[2] - cfg.lever_m * x[0])
        refs.append(x[3])
        dus.append(du)
    assert min(gaps) >= -1e-6
    assert abs(gaps[-1]) <= 0.01
    assert max(np.abs(refs)) <= cfg.speed_max_m_s + 1e-9
    assert max(np.abs(dus)) <= cfg.accel_max_m_s2 * cfg.dt_s + 1e-9
    assert max(np.abs(refs)) > 0.99 * cfg.speed_max_m_s  # it did descend at the limit


def test_run_floor_keys() -> None:
    out = run_floor(20, n_steps=200, warmup_steps=5)
    out = json.loads(json.dumps(out, allow_nan=False))  # strict JSON
    for key in ("step_time", "solve_time"):
        assert {"median_us", "p99_us", "max_us", "n"} <= set(out[key])
        assert out[key]["n"] == 199  # the first (cold) step reported apart
    for key in ("first_step_us", "first_solve_us", "n_steps", "horizon_steps", "exit_flags"):
        assert key in out
    assert {"median", "p99", "max", "mean"} <= set(out["iterations"])
    assert out["n_steps"] == 200 and out["horizon_steps"] == 20
    assert out["landed"] is True
    assert out["exit_flags"] == {"1": 200}


def test_bad_parameters_raise() -> None:
    with pytest.raises(ConfigError, match="horizon_steps"):
        FloorConfig(horizon_steps=0)
    with pytest.raises(ConfigError, match="damping_ratio"):
        FloorConfig(damping_ratio=1.5)
    with pytest.raises(ConfigError, match="n_steps"):
        run_floor(10, n_steps=1)
