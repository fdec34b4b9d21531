"""Move blocking of the DAQP backend (``solver.daqp_move_blocks``).

The blocked QP is checked against an independent solve of the same problem: the sparse QP with
the blocks written as equality rows (``u_k = u_{k+1}`` inside a block), solved by CasADi Opti
with IPOPT. Blocks of one step are the unblocked problem exactly; a relinearisation, an
acceleration scale and the post-contact relaxation act on the blocked problem as on a fresh
one; a closed-loop `sim` landing with it stays soft and inside the hoist's limits.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.config import MPCConfig, SolverSettings
from controller.qp import LandingQP, QPCost, QPLimits, QPStatus, move_blocks
from controller.qp_daqp import DAQPBackend
from ship_model.errors import ConfigError


def _cfg(N: int, blocks: int) -> MPCConfig:
    return MPCConfig(
        dt_s=0.1, horizon_steps=N, deadline_s=0.1, solver=SolverSettings(daqp_move_blocks=blocks)
    )


@pytest.mark.parametrize(("N", "nb"), [(10, 2), (10, 10), (50, 3), (50, 12), (137, 20), (400, 7)])
def test_block_lengths_cover_the_horizon_from_a_first_step_alone(N: int, nb: int) -> None:
    b = move_blocks(N, nb)
    assert b.shape == (nb,)
    assert int(b.sum()) == N
    assert b.min() >= 1
    assert b[0] == 1
    assert b[-1] >= b[1]  # coarse at the end of the horizon, fine at its start


def test_move_blocks_out_of_range_name_the_key() -> None:
    for bad in (1, 51, -1):
        with pytest.raises(ConfigError, match=r"solver.daqp_move_blocks"):
            MPCConfig.from_dict({"horizon_steps": 50, "solver": {"daqp_move_blocks": bad}})
    with pytest.raises(ConfigError, match=r"\[2, 50\]"):
        MPCConfig.from_dict({"horizon_steps": 50, "solver": {"daqp_move_blocks": 60}})
    cfg = MPCConfig.from_dict({"horizon_steps": 50, "solver": {"daqp_move_blocks": 12}})
    assert cfg.solver.daqp_move_blocks == 12
    with pytest.raises(ConfigError, match="move blocks"):
        move_blocks(10, 11)


@pytest.mark.parametrize(
    ("height_m", "speed_m_s", "du_prev_m_s"),
    [(6.0, -1.2, -0.05), (1.2, -1.0, 0.0), (0.3, -0.3, 0.02)],
)
def test_blocked_daqp_equals_an_independent_solve_of_the_blocked_problem(
    height_m: float, speed_m_s: float, du_prev_m_s: float, ipopt_qp, oscillator
) -> None:
    cfg = _cfg(30, 8)
    qp = oscillator.qp(cfg)
    be = DAQPBackend(qp, cfg)
    x0 = np.array([0.015, 0.003, 0.002, height_m, speed_m_s, speed_m_s, du_prev_m_s])
    res = be.solve(x0)
    assert res.status is QPStatus.SOLVED
    # the blocks as equality rows of the sparse QP: u_k = u_{k+1} inside each block
    edges = np.concatenate([[0], np.cumsum(be.blocks)])
    pairs = [
        (j, j + 1) for a, b in zip(edges[:-1], edges[1:], strict=True) for j in range(a, b - 1)
    ]
    z = ipopt_qp(qp, x0, pairs)
    du_ref = z[qp.iu0 : qp.iu0 + qp.N]
    np.testing.assert_allclose(res.du_m_s, du_ref, atol=1e-4)
    np.testing.assert_allclose(np.cumsum(res.du_m_s), np.cumsum(du_ref), atol=1e-4)
    assert res.envelope_slack_m_s == pytest.approx(max(z[qp.ise], 0.0), abs=1e-4)
    # the plan is constant over each block, and the blocking binds: the unblocked plan differs
    k = 0
    for length in be.blocks:
        assert np.ptp(res.du_m_s[k : k + length]) < 1e-9
        k += int(length)
    free = DAQPBackend(qp, _cfg(30, 0)).solve(x0)
    assert np.max(np.abs(free.du_m_s - res.du_m_s)) > 1e-4


def test_blocks_of_one_step_are_the_unblocked_problem(oscillator) -> None:
    x0 = np.array([0.01, 0.002, 0.0, 4.0, -1.3, -1.3, 0.0])
    a = DAQPBackend(oscillator.qp(_cfg(20, 0)), _cfg(20, 0)).solve(x0)
    b = DAQPBackend(oscillator.qp(_cfg(20, 20)), _cfg(20, 20)).solve(x0)
    np.testing.assert_array_equal(a.du_m_s, b.du_m_s)


def test_relinearisation_scale_and_relaxation_act_on_the_blocked_problem(oscillator) -> None:
    cfg = _cfg(30, 9)
    x0 = np.array([0.01, 0.002, 0.0, 0.4, -0.4, -0.4, 0.0])
    qp = oscillator.qp(cfg)
    be = DAQPBackend(qp, cfg)
    be.solve(x0)
    new = oscillator.model(slope=-5.0, period_s=11.0, heel=0.03)
    qp.set_model(new)
    be.update_matrices()
    be.set_acceleration_scale(0.5)
    lim = QPLimits.from_config(cfg)
    half = dataclasses.replace(lim, du_max_m_s=0.5 * lim.du_max_m_s)
    fresh = DAQPBackend(LandingQP(new, QPCost.from_config(cfg), half, 30), cfg)
    for free_from in (None, 12):
        got, ref = be.solve(x0, free_from), fresh.solve(x0, free_from)
        assert got.status is QPStatus.SOLVED and ref.status is QPStatus.SOLVED
        np.testing.assert_allclose(got.du_m_s, ref.du_m_s, atol=1e-8)


def test_a_sim_landing_with_move_blocking_is_soft_and_inside_the_limits() -> None:
    from sim.closed_loop import make_controller, run
    from sim.scenario import load_scenario

    sc = load_scenario("paper")
    ctrl_cfg = dict(sc.controller)
    ctrl_cfg["solver"] = {**dict(ctrl_cfg.get("solver", {})), "daqp_move_blocks": 12}
    sc = sc.replace(controller=ctrl_cfg, sim=dataclasses.replace(sc.sim, duration_s=40.0))
    res = run(sc, make_controller("mpc", sc), controller_name="mpc", stop_after_contact_s=3.0)
    m = res.metrics
    assert m.landed and not m.early_contact
    assert abs(m.touchdown_rel_velocity_m_s) < 0.03
    assert m.command_violations == 0 and m.jerk_violations == 0
    assert m.landing_time_ratio < 1.4
