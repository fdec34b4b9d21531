"""The DAQP backend's first solve (after construction or reset) starts from the working set of
its representative solve (`controller.qp_daqp`): the same solution as a cold DAQP solve, in
fewer iterations. The oracle is DAQP's one-shot ``daqp.solve`` on the same data, which starts
from an empty working set."""

from __future__ import annotations

import daqp
import numpy as np
import pytest

from controller.config import MPCConfig
from controller.qp import QPStatus
from controller.qp_daqp import DAQPBackend


def _backend(oscillator, N: int, dt_s: float = 0.05) -> DAQPBackend:
    # the deadline a whole sample: an iteration cap above a cold solve's; no wall-time limit
    # to speak of (a loaded machine must not time the cold retry out)
    cfg = MPCConfig(horizon_steps=N, dt_s=dt_s, deadline_s=dt_s)
    return DAQPBackend(oscillator.qp(cfg, oscillator.model(dt_s=dt_s)), cfg, time_limit_s=30.0)


def _cold(be: DAQPBackend) -> tuple[np.ndarray, int]:
    """The cold solution of the problem ``be`` last solved, and its iterations."""
    sense = np.zeros(be._bu.shape[0], dtype=np.int32)
    w, _fval, flag, info = daqp.solve(
        be._H.copy(), be._f.copy(), be._A.copy(), be._bu.copy(), be._bl.copy(), sense
    )
    assert flag == 1
    return np.asarray(w), int(info["iterations"])


#: The landing's start far from the deck (roll, a small speed; the bundled scenarios' first
#: state), where the representative working set is nearly the optimal one (a fifth of the
#: cold iterations at most), and one already moving 9 m above it, whose plan at N = 100 reaches
#: the envelope (measured: 75 of 142 cold iterations at N = 50, 154 of 271 at N = 100).
FAR_STARTS = [
    (np.array([0.026, -8.7e-5, 1.7e-6, 15.2, -0.0024, -0.0024, 0.0]), 0.2),
    (np.array([-0.01, 0.002, 0.0, 9.0, -0.6, -0.6, -0.01]), 0.7),
]


@pytest.mark.parametrize("N", [50, 100])
@pytest.mark.parametrize(("x0", "fraction"), FAR_STARTS, ids=["start", "moving"])
def test_first_solve_equals_a_cold_solve_in_fewer_iterations(oscillator, N, x0, fraction) -> None:
    be = _backend(oscillator, N)
    for _ in range(2):  # after construction, then after a reset
        r = be.solve(x0)
        assert r.status is QPStatus.SOLVED
        w_cold, it_cold = _cold(be)
        np.testing.assert_allclose(be.solution, w_cold, rtol=0.0, atol=1e-9)
        assert it_cold > 50  # the cold start is the slow one this test is about
        assert r.iterations < fraction * it_cold, (r.iterations, it_cold)
        be.reset()


def test_first_solve_near_the_deck_equals_a_cold_solve(oscillator) -> None:
    """Near the deck the envelope shapes the plan: the start is a worse guess, still exact."""
    be = _backend(oscillator, 60)
    x0 = np.array([0.015, 0.003, 0.002, 1.2, -1.0, -1.0, 0.0])
    r = be.solve(x0)
    assert r.status is QPStatus.SOLVED
    np.testing.assert_allclose(be.solution, _cold(be)[0], rtol=0.0, atol=1e-9)


def _cold_far(be: DAQPBackend) -> int:
    """The iterations of a cold solve of the far workspace's rows alone (the speed and jerk
    rows), on the problem ``be`` last solved."""
    m = be._m_far
    sense = np.zeros(m, dtype=np.int32)
    _w, _fval, flag, info = daqp.solve(
        be._H.copy(), be._f.copy(), be._A_far.copy(), be._bu[:m].copy(), be._bl[:m].copy(),
        sense,
    )  # fmt: skip
    assert flag == 1
    return int(info["iterations"])


@pytest.mark.parametrize("far", [True, False], ids=["far", "full"])
def test_a_rejected_start_is_solved_cold_in_the_same_call(oscillator, far) -> None:
    """Every bound flagged active (more than the variables: DAQP's overdetermined initial
    working set) is retried from a fresh workspace, in the far workspace and in the full one
    (a relaxation within the horizon: the full workspace from the start)."""
    be = _backend(oscillator, 50)
    be._start_sense = np.ones_like(be._start_sense)
    be._far_start_sense = np.ones_like(be._far_start_sense)
    be.reset()
    r = be.solve(FAR_STARTS[0][0], free_from=None if far else 49)
    assert r.status is QPStatus.SOLVED
    assert be._far is far
    w_cold, it_cold = _cold(be)
    np.testing.assert_allclose(be.solution, w_cold, rtol=0.0, atol=1e-9)
    assert r.iterations >= (_cold_far(be) if far else it_cold)


def test_later_solves_stay_hot_started(oscillator) -> None:
    """Only the first solve after a reset uses the representative start: the second solve of
    the same problem starts from the first's optimal working set (no iteration to add)."""
    be = _backend(oscillator, 50)
    x0 = FAR_STARTS[0][0]
    be.solve(x0)
    r = be.solve(x0)
    assert r.status is QPStatus.SOLVED and r.iterations <= 1


def test_the_far_workspace_gives_the_full_qps_solution_along_a_descent(oscillator) -> None:
    """A descent from 15 m to the deck at the speed limit, solved in order by one backend: far
    from the deck in the far workspace (speed and jerk rows only), near it in the full one
    after the hand-over; every solution is the cold DAQP solution of the full QP (the oracle:
    DAQP's one-shot solve on all rows, from an empty working set). Far: to 1e-9 (measured
    1e-14); in the full workspace to 1e-6: hot-started and cold DAQP solves of the same QP
    differ by up to 2.8e-7 here (at 3.4 m; so does a single full workspace's), DAQP's primal
    tolerance being 1e-7."""
    be = _backend(oscillator, 50)
    far_steps = 0
    for height_m in np.linspace(15.0, 0.4, 40):
        x0 = np.array([0.01, 0.002, 0.0, height_m, -1.0, -1.0, 0.0])
        r = be.solve(x0)
        assert r.status is QPStatus.SOLVED
        atol = 1e-9 if be._far else 1e-6
        np.testing.assert_allclose(be.solution, _cold(be)[0], rtol=0.0, atol=atol)
        far_steps += be._far
    # both workspaces were used: far at first, then (for good) the full one
    assert 0 < far_steps < 40
    assert not be._far


def test_a_relaxation_moves_to_the_full_workspace(oscillator) -> None:
    """The contact cap's rows are not in the far workspace: a step with a relaxation within
    the horizon solves in the full one, with the same solution as the cold solve."""
    be = _backend(oscillator, 50)
    x0 = FAR_STARTS[0][0]
    be.solve(x0)
    assert be._far
    r = be.solve(x0, free_from=30)
    assert r.status is QPStatus.SOLVED and not be._far
    np.testing.assert_allclose(be.solution, _cold(be)[0], rtol=0.0, atol=1e-9)


def test_the_hand_over_step_shares_one_iteration_budget(oscillator) -> None:
    """The step that hands over solves twice (far, then full): both within the one iteration
    limit, the full solve getting what the far one left (`set_iteration_limit`)."""
    states = [np.array([0.01, 0.002, 0.0, h, -1.0, -1.0, 0.0]) for h in np.linspace(15, 0.4, 40)]
    be = _backend(oscillator, 50)
    far_flags = []
    totals = []
    for x0 in states:
        totals.append(be.solve(x0).iterations)
        far_flags.append(be._far)
    k = far_flags.index(False)  # the hand-over step, and its iterations (both solves)
    total = totals[k]
    probe = _backend(oscillator, 50)  # the far solve's share of that step
    for x0 in states[:k]:
        probe.solve(x0)
    probe._fill(states[k])
    _w, _flag, it_far = probe._solve_far()
    cut = total - 2
    assert not probe._far and 0 < it_far < cut
    be = _backend(oscillator, 50)
    for x0 in states[:k]:
        be.solve(x0)
    be.set_iteration_limit(cut)
    r = be.solve(states[k])
    assert r.status is QPStatus.TIMEOUT and it_far < r.iterations <= cut
