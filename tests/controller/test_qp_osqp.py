"""The OSQP backend's scaled problem (`controller.qp_osqp`): OSQP gets ``c*D P D``, ``A D`` and
``c*D q`` for ``z = D z'``, which has the same minimiser; checked against dense numpy products
of the QP's own matrices, and through the solution against an independent solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from controller.config import MPCConfig
from controller.qp import QPStatus
from controller.qp_daqp import DAQPBackend
from controller.qp_osqp import HEIGHT_SCALE_M, SLACK_SCALE, OSQPBackend, variable_scale
from sim.scenario import list_scenarios, load_scenario

N = 30


def _qp(oscillator):  # noqa: ANN001, ANN202 - the conftest's fixture
    cfg = MPCConfig(horizon_steps=N, backend="osqp")
    return oscillator.qp(cfg), cfg


def test_variable_scale_puts_each_variable_in_units_of_its_range(oscillator) -> None:
    qp, cfg = _qp(oscillator)
    D = variable_scale(qp)
    lim = qp.limits
    speed = max(-lim.speed_min_m_s, lim.speed_max_m_s)
    for k in range(1, N + 1):
        assert D[qp.ix(k, 3)] == HEIGHT_SCALE_M  # HEIGHT
        assert D[qp.ix(k, 4)] == speed and D[qp.ix(k, 5)] == speed  # SPEED, REF
    np.testing.assert_array_equal(D[qp.iu0 : qp.iu0 + N], lim.du_max_m_s)
    assert D[qp.isg] == D[qp.ise] == SLACK_SCALE


def test_the_scaled_matrices_are_c_dpd_and_ad(oscillator) -> None:
    qp, cfg = _qp(oscillator)
    be = OSQPBackend(qp, cfg)
    D, c = variable_scale(qp), 1.0 / cfg.weights.slack_linear_weight
    P, A = be._scaled_matrices()
    np.testing.assert_array_equal(P.indices, qp.P.indices)  # the patterns are kept
    np.testing.assert_array_equal(A.indptr, qp.A.indptr)
    Pd = qp.P.toarray()
    np.testing.assert_allclose(P.toarray(), c * (D[:, None] * Pd * D[None, :]), rtol=1e-14)
    np.testing.assert_allclose(A.toarray(), qp.A.toarray() * D[None, :], rtol=1e-14)
    assert sp.triu(P).nnz == P.nnz  # still the upper triangle


def test_the_unscaled_solution_is_the_condensed_one(oscillator) -> None:
    """The plan, slacks and the whole sparse solution, unscaled, against DAQP's condensed solve
    (states from its inputs): the scaled problem has the same minimiser."""
    qp, cfg = _qp(oscillator)
    be = OSQPBackend(qp, cfg, time_limit_s=30.0)
    be._solver.update_settings(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000)
    ref = DAQPBackend(qp, cfg)
    for x0 in (
        np.array([0.02, 0.001, 0.0, 6.0, -0.4, -0.4, -0.01]),
        np.array([0.015, 0.003, 0.002, 1.2, -1.0, -1.0, 0.0]),
    ):
        r, rd = be.solve(x0), ref.solve(x0)
        np.testing.assert_allclose(r.du_m_s, rd.du_m_s, rtol=0.0, atol=1e-6)
        w = np.concatenate([rd.du_m_s, [rd.gap_slack_m, rd.envelope_slack_m_s]])
        np.testing.assert_allclose(be.solution, qp.sparse_point(x0, w), rtol=0.0, atol=1e-5)
        assert abs(r.envelope_slack_m_s - rd.envelope_slack_m_s) < 1e-6


#: The plan's tolerance against DAQP's (m/s, largest entry over the horizon).
PLAN_TOL_M_S = 1e-4


@pytest.mark.parametrize("scenario", list_scenarios())
def test_the_plan_is_daqps_on_the_bundled_scenarios_states(scenario) -> None:
    """Every 12th state of a recorded approach (N = 20), solved in sequence with the shifted
    warm start at a tight tolerance with polishing: the whole plan within `PLAN_TOL_M_S` of
    DAQP's exact active-set solution of the same `LandingQP`."""
    from benchmarks.solve_time import record_qp_sequence

    qp, cfg, x0s = record_qp_sequence(load_scenario(scenario), "daqp", 20, duration_s=40.0)
    assert len(x0s) > 100
    be = OSQPBackend(qp, cfg, time_limit_s=30.0)
    be._solver.update_settings(eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=100000)
    ref = DAQPBackend(qp, cfg)
    for x0 in x0s[::12]:
        r, rd = be.solve(x0), ref.solve(x0)
        assert r.status is QPStatus.SOLVED
        np.testing.assert_allclose(r.du_m_s, rd.du_m_s, rtol=0.0, atol=PLAN_TOL_M_S)
