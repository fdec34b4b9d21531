"""The active-set backend (`controller.qp_active_set`) on the landing QP.

Oracle: DAQP on the same condensed problem at ``primal_tol`` 1e-12 (an independent
implementation, solved cold with a tolerance that leaves no accepted violation), in lock
step with the controller's own DAQP backend on every QP of the bundled scenarios' closed
loops (the free-from relaxations and known inputs included).
"""

from __future__ import annotations

import dataclasses

import daqp
import numpy as np
import pytest

from controller.config import MPCConfig, SolverSettings
from controller.qp import LandingQP, QPCost, QPLimits, QPStatus, make_backend
from controller.qp_active_set import ActiveSetBackend
from controller.qp_daqp import DAQPBackend
from sim.scenario import list_scenarios, load_scenario

#: The plans' tolerance against the exact optimum (m/s; measured: 2.1e-14 over the four
#: closed loops, the solver's `PRIMAL_TOL` 1e-9 leaving no violation that moves the plan).
PLAN_TOL_M_S = 1e-9


def exact_solution(be: ActiveSetBackend | DAQPBackend) -> np.ndarray:
    """DAQP at ``primal_tol`` 1e-12 on the problem ``be`` last filled, cold."""
    model = daqp.Model()
    sense = np.zeros(be._bu.shape[0], dtype=np.int32)
    model.setup(be._H.copy(), be._f.copy(), be._A.copy(), be._bu.copy(), be._bl.copy(), sense)
    model.settings = {"primal_tol": 1e-12, "iter_limit": 100_000}
    model.update(f=be._f.copy(), bupper=be._bu.copy(), blower=be._bl.copy())
    w, _fval, flag, _info = model.solve()
    assert flag == 1
    return np.asarray(w)


class LockStep:
    """The controller's DAQP backend, with the active-set backend solving every QP beside it
    (the closed loop follows DAQP's plans); per QP the statuses and both plans' distance to
    the exact optimum."""

    def __init__(self, inner: DAQPBackend, cfg: MPCConfig) -> None:
        self._inner = inner
        self.other = ActiveSetBackend(inner.qp, cfg, time_limit_s=1e6)
        self.qp = inner.qp
        self.rows: list[tuple[QPStatus, QPStatus, float, float, bool]] = []

    def reset(self) -> None:
        self._inner.reset()
        self.other.reset()

    def update_matrices(self) -> None:
        self._inner.update_matrices()
        self.other.update_matrices()

    @property
    def solution(self) -> np.ndarray:
        return self._inner.solution

    def solve(self, x0, free_from=None, known=None):  # noqa: ANN001, ANN201 - the protocol's
        kw = {} if known is None else {"known": known}
        a = self._inner.solve(x0, free_from, **kw)
        b = self.other.solve(x0, free_from, **kw)
        N = self.qp.N
        d_ours = d_daqp = np.nan
        if b.status is QPStatus.SOLVED:
            w = exact_solution(self.other)[:N]
            d_ours = float(np.max(np.abs(b.du_m_s - w)))
            if a.status is QPStatus.SOLVED:
                d_daqp = float(np.max(np.abs(a.du_m_s - w)))
        self.rows.append((a.status, b.status, d_ours, d_daqp, free_from is not None))
        return a


@pytest.mark.parametrize("scenario", list_scenarios())
def test_every_qp_of_a_closed_loop_is_solved_to_the_exact_optimum(scenario) -> None:
    from benchmarks.solve_time import scenario_variant
    from sim.closed_loop import make_controller, run

    sc = scenario_variant(load_scenario(scenario), backend="daqp", horizon_steps=50)
    ctl = make_controller("mpc", sc)
    lock = LockStep(ctl.backend, ctl.config)
    ctl.set_backend(lock)
    run(sc, ctl, controller_name="mpc")
    rows = lock.rows
    assert len(rows) > 200 and any(r[4] for r in rows)  # the relaxed QPs are among them
    assert [r[1] for r in rows] == [r[0] for r in rows]  # DAQP's statuses
    d_ours = np.array([r[2] for r in rows])
    assert np.nanmax(d_ours) < PLAN_TOL_M_S
    # DAQP at the controller's primal_tol is as close as its tolerance lets it be
    assert np.nanmax(np.array([r[3] for r in rows])) < 1e-5


def _cfg(N: int, **solver) -> MPCConfig:
    return MPCConfig(horizon_steps=N, dt_s=0.05, deadline_s=0.05, solver=SolverSettings(**solver))


#: States of an approach: far (the ramps), braking towards the deck, near it (the envelope).
STATES = [
    np.array([0.026, -8.7e-5, 1.7e-6, 15.2, -0.0024, -0.0024, 0.0]),
    np.array([-0.01, 0.002, 0.0, 9.0, -0.6, -0.6, -0.01]),
    np.array([0.015, 0.003, 0.002, 1.2, -1.0, -1.0, 0.0]),
    np.array([0.01, 0.002, 0.0, 0.3, -0.3, -0.3, 0.02]),
]


@pytest.mark.parametrize("blocks", [0, 12], ids=["unblocked", "blocked"])
def test_the_first_solve_and_a_sequence_are_exact_and_reset_repeats_them(
    oscillator, blocks
) -> None:
    cfg = _cfg(60, daqp_move_blocks=blocks)
    be = ActiveSetBackend(oscillator.qp(cfg), cfg, time_limit_s=30.0)
    runs = []
    for _ in range(2):  # after construction, then after a reset
        out = []
        for x0 in STATES:
            r = be.solve(x0)
            assert r.status is QPStatus.SOLVED
            w = exact_solution(be)
            if blocks:
                w = be._T @ w
            np.testing.assert_allclose(be.solution, w, rtol=0.0, atol=PLAN_TOL_M_S)
            out.append((r.du_m_s.copy(), r.iterations))
        runs.append(out)
        be.reset()
    for (du0, it0), (du1, it1) in zip(*runs, strict=True):
        assert np.array_equal(du0, du1) and it0 == it1  # a fresh start plans the same


def test_the_representative_start_saves_iterations(oscillator) -> None:
    cfg = _cfg(100)
    qp = oscillator.qp(cfg)
    be = ActiveSetBackend(qp, cfg, time_limit_s=30.0)
    r = be.solve(STATES[0])
    cold = ActiveSetBackend(qp, cfg, time_limit_s=30.0)
    cold.solver.reset()
    rc = cold.solve(STATES[0])
    assert r.status is rc.status is QPStatus.SOLVED
    np.testing.assert_allclose(r.du_m_s, rc.du_m_s, rtol=0.0, atol=1e-12)
    assert rc.iterations > 50 and r.iterations < 0.2 * rc.iterations, (r.iterations, rc)


def test_relaxation_known_inputs_and_acceleration_scale_are_daqps_problem(oscillator) -> None:
    cfg = _cfg(40)
    qp = oscillator.qp(cfg)
    ours, ref = ActiveSetBackend(qp, cfg, time_limit_s=30.0), DAQPBackend(qp, cfg)
    known = np.zeros(qp.nk)
    known[5:15] = 2e6  # a known heeling moment from sample 5 on (N*m)
    x0 = STATES[2]
    for be in (ours, ref):
        be.set_acceleration_scale(0.7)
    for free_from, kv in ((None, None), (12, None), (12, known), (None, known)):
        kw = {} if kv is None else {"known": kv}
        r = ours.solve(x0, free_from, **kw)
        ref.solve(x0, free_from, **kw)
        assert r.status is QPStatus.SOLVED
        np.testing.assert_array_equal(ours._v, ref._v)  # the same vectors
        np.testing.assert_allclose(ours.solution, exact_solution(ours), atol=PLAN_TOL_M_S)


def test_a_new_drive_lag_solves_like_a_fresh_backend(oscillator) -> None:
    cfg = _cfg(30)
    qp = oscillator.qp(cfg)
    be = ActiveSetBackend(qp, cfg, time_limit_s=30.0)
    for x0 in STATES:
        be.solve(x0)
    new = oscillator.model(drive_lag_s=0.3)
    qp.set_model(new)
    be.update_matrices()
    fresh = LandingQP(new, QPCost.from_config(cfg), QPLimits.from_config(cfg), 30)
    ref = ActiveSetBackend(fresh, cfg, time_limit_s=30.0)
    for x0 in STATES:
        r, rr = be.solve(x0), ref.solve(x0)
        assert r.status is rr.status is QPStatus.SOLVED
        np.testing.assert_allclose(r.du_m_s, rr.du_m_s, rtol=0.0, atol=1e-10)
    be.reset()  # the representative start, re-factorised on the new matrices
    np.testing.assert_allclose(be.solve(STATES[0]).du_m_s, ref.solve(STATES[0]).du_m_s, atol=1e-10)


def test_a_cut_iteration_limit_times_out_and_none_or_reset_restores_it(oscillator) -> None:
    cfg = _cfg(40)
    qp = oscillator.qp(cfg)
    x0 = np.array([0.015, 0.003, 0.002, 6.0, -1.2, -1.2, -0.01])
    full = ActiveSetBackend(qp, cfg, time_limit_s=30.0).solve(x0)
    assert full.status is QPStatus.SOLVED and full.iterations >= 4
    be = ActiveSetBackend(qp, cfg, time_limit_s=30.0)
    be.set_iteration_limit(full.iterations // 2)
    short = be.solve(x0)
    assert short.status is QPStatus.TIMEOUT and 0 < short.iterations <= full.iterations // 2
    be.reset()
    again = be.solve(x0)
    assert again.status is QPStatus.SOLVED and again.iterations == full.iterations
    assert np.array_equal(again.du_m_s, full.du_m_s)


def test_bad_measurements_fail_the_solve_without_raising(oscillator) -> None:
    cfg = _cfg(30)
    be = ActiveSetBackend(oscillator.qp(cfg), cfg, time_limit_s=30.0)
    bad = STATES[1].copy()
    bad[3] = np.nan
    r = be.solve(bad)
    assert r.status is QPStatus.FAILED and np.all(r.du_m_s == 0.0)
    assert be.solve(STATES[1]).status is QPStatus.SOLVED  # and the next one is fine


def test_the_config_names_the_backend() -> None:
    assert dataclasses.replace(_cfg(20), backend="active_set").backend == "active_set"
    with pytest.raises(ValueError, match="active_set"):
        MPCConfig(backend="activeset")


def test_make_backend_builds_it(oscillator) -> None:
    cfg = MPCConfig(horizon_steps=20, backend="active_set")
    assert type(make_backend(oscillator.qp(cfg), cfg)) is ActiveSetBackend


def test_crossed_bounds_fail_the_solve_and_keep_the_working_set(oscillator) -> None:
    """A previous change of the speed reference beyond what the jerk window can bring back
    within the acceleration bound (the first input's bounds cross): an infeasible QP,
    `QPStatus.FAILED` without an iteration; the next step's solve is hot as before."""
    cfg = _cfg(40)
    qp = oscillator.qp(cfg)
    be, ref = (ActiveSetBackend(qp, cfg, time_limit_s=30.0) for _ in range(2))
    x0 = np.array([0.015, 0.003, 0.002, 6.0, -1.2, -1.2, -0.01])
    ref.solve(x0)
    be.solve(x0)
    crossed = x0.copy()
    crossed[6] = -5.0 * qp.limits.du_max_m_s
    r = be.solve(crossed)
    assert r.status is QPStatus.FAILED and r.iterations == 0
    assert be._bl[0] > be._bu[0]
    a, b = be.solve(x0), ref.solve(x0)
    assert a.status is QPStatus.SOLVED and a.iterations == b.iterations
    assert np.array_equal(a.du_m_s, b.du_m_s)
