"""The peers of the solve-time benchmark solve the controller's QP: their plans against DAQP's
(an exact active-set solution of the same `LandingQP`). No timing is asserted."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks import solve_time  # noqa: E402
from benchmarks.peers import make_peer  # noqa: E402

#: do-mpc's plan against DAQP's, largest entry (m/s): IPOPT's default tolerance (1e-8) gives
#: plans within ~1e-5 on the paper scenario's states at N = 50; 1e-4 is the plan tolerance the
#: OSQP backend is held to as well.
PLAN_TOL_M_S = 1e-4


@pytest.mark.skipif(importlib.util.find_spec("do_mpc") is None, reason="do-mpc not installed")
def test_do_mpc_plans_the_same_as_daqp() -> None:
    """do-mpc's whole plan equals DAQP's on the states of a recorded approach, N = 20, where no
    slack is needed (do-mpc's soft constraints cost the slack linearly and per envelope segment,
    ours with one slack per family and a quadratic term too: they differ only with slack)."""
    from controller import DAQPBackend
    from sim.scenario import load_scenario

    qp, cfg, x0s = solve_time.record_qp_sequence(load_scenario("paper"), "daqp", 20, duration_s=20)
    assert qp.n_env > 1  # the envelope's chords are in the QP, so the peer must have them too
    daqp = DAQPBackend(qp, cfg)
    peer = make_peer("do_mpc", qp, cfg)
    compared = 0
    for x0 in x0s[::25]:
        ref = daqp.solve(x0)
        if ref.gap_slack_m > 0.0 or ref.envelope_slack_m_s > 0.0:
            continue
        got = peer.solve(x0)
        assert got.ok, got.status
        assert got.du_m_s is not None
        np.testing.assert_allclose(got.du_m_s, ref.du_m_s, rtol=0.0, atol=PLAN_TOL_M_S)
        assert got.du0_m_s == pytest.approx(float(ref.du_m_s[0]), abs=PLAN_TOL_M_S)
        compared += 1
    assert compared >= 5
