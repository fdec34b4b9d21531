"""The plan's compiled kernels (`controller.plan_kernels`) against numpy references.

References: the QP's own numpy vectors (`LandingQP.condensed_vectors`, with the move blocking's
``T`` applied in numpy), the outputs as ``Yx x0 + Yk kv + Yu (T w)`` in numpy, and the solver
called from Python (`ActiveSetQP.solve`) for the fused `active_set_plan`.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

import controller.active_set
from controller.config import MPCConfig
from controller.plan_kernels import (
    SOLVER_SOURCE_SHA256,
    active_set_plan,
    pack_plan_maps,
    plan_from_solution,
    plan_vectors,
)
from controller.qp import QPStatus
from controller.qp_active_set import ActiveSetBackend
from controller.qp_condensed import NO_KNOWN
from controller.qp_daqp import DAQPBackend

#: States of an approach: far, braking towards the deck, near it, at it.
STATES = [
    np.array([0.026, -8.7e-5, 1.7e-6, 15.2, -0.0024, -0.0024, 0.0]),
    np.array([-0.01, 0.002, 0.0, 9.0, -0.6, -0.6, -0.01]),
    np.array([0.015, 0.003, 0.002, 1.2, -1.0, -1.0, 0.0]),
    np.array([0.01, 0.002, 0.0, 0.3, -0.3, -0.3, 0.02]),
]


def _cfg(blocks: int = 0) -> MPCConfig:
    return MPCConfig.from_dict(
        {"dt_s": 0.1, "horizon_steps": 20, "solver": {"daqp_move_blocks": blocks}}
    )


def vectors_reference(be, x0, free_from, known):
    """numpy: ``[f; bu; bl]`` of the backend's (blocked) QP from `LandingQP.condensed_vectors`."""
    qp = be.qp
    ng = qp.Ag.shape[0]
    f, lb, ub = np.zeros(qp.nc), np.zeros(qp.nc), np.zeros(qp.nc)
    lg, ug = np.zeros(ng), np.zeros(ng)
    qp.condensed_vectors(x0, f, lb, ub, lg, ug, free_from=free_from, known=known)
    keep = np.concatenate([be._first, [qp.N, qp.N + 1]])  # each block's first step, the slacks
    f = be._T.T @ f
    return f, np.concatenate([ub[keep], ug]), np.concatenate([lb[keep], lg])


def outputs_reference(be, x0, known, w):
    """numpy: the plan ``T w``, its outputs and the first contact (k >= 1, gap <= 0)."""
    qp = be.qp
    u = be._T @ w
    y = qp.Yx @ x0 + qp.Yu @ u[: qp.N]
    if known is not None:
        y = y + qp.Yk @ known
    n1 = qp.N + 1
    gap = y[:n1]
    hits = np.flatnonzero(gap <= 0.0)
    if hits.size == 0 or hits[0] == 0:
        return u, y, math.nan, math.nan
    k = int(hits[0])
    a = gap[k - 1] / (gap[k - 1] - gap[k]) if gap[k - 1] > gap[k] else 1.0
    return u, y, k - 1 + a, y[n1 + k - 1] + a * (y[n1 + k] - y[n1 + k - 1])


def _known(qp, rng):
    n1 = qp.N + 1
    return np.concatenate([rng.normal(0.0, 3e6, n1), rng.normal(0.0, 0.02, n1)])


@pytest.mark.parametrize("blocks", [0, 6], ids=["unblocked", "blocked"])
@pytest.mark.parametrize("free_from", [None, 1, 7])
@pytest.mark.parametrize("with_known", [False, True], ids=["x0", "known"])
def test_plan_vectors_are_the_qps_numpy_vectors(oscillator, blocks, free_from, with_known):
    cfg = _cfg(blocks)
    be = DAQPBackend(oscillator.qp(cfg), cfg)
    be.set_acceleration_scale(0.7)  # (the scaled bounds are in the maps)
    rng = np.random.default_rng(3)
    for x0 in STATES:
        x0 = x0 * rng.uniform(0.5, 2.0, 7)
        known = _known(be.qp, rng) if with_known else None
        out = np.full(7, np.nan)
        plan_vectors(
            *map(float, x0), be.qp.N if free_from is None else free_from,
            NO_KNOWN if known is None else known, out, be._maps, be._lay, be._v,
        )  # fmt: skip
        np.testing.assert_array_equal(out, x0)
        f, bu, bl = vectors_reference(be, x0, free_from, known)
        lim = be.qp.limits
        n = be._nu
        bu[:n] *= 0.7
        bl[:n] *= 0.7
        bu[0] = min(lim.du_max_m_s * 0.7, x0[6] + lim.ddu_max_m_s)
        bl[0] = max(-lim.du_max_m_s * 0.7, x0[6] - lim.ddu_max_m_s)
        np.testing.assert_allclose(be._f, f, rtol=1e-13, atol=1e-9 if with_known else 1e-12)
        np.testing.assert_allclose(be._bu, bu, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(be._bl, bl, rtol=1e-13, atol=1e-12)
        if free_from is not None:  # the relaxed rows: floor and envelope off, the cap on
            assert np.all(
                be._bl[be._nc + 2 * be.qp.N - 1 + free_from :][: be.qp.N - free_from] == -1e30
            )


@pytest.mark.parametrize("blocks", [0, 6], ids=["unblocked", "blocked"])
@pytest.mark.parametrize("with_known", [False, True], ids=["x0", "known"])
def test_plan_from_solution_is_the_numpy_plan_and_contact(oscillator, blocks, with_known):
    cfg = _cfg(blocks)
    be = DAQPBackend(oscillator.qp(cfg), cfg)
    rng = np.random.default_rng(5)
    for x0 in STATES:
        known = _known(be.qp, rng) if with_known else None
        w = rng.normal(0.0, 0.02, be._nc)
        w[-2:] = [-1e-12, 0.03]  # (round-off below zero is no slack)
        out = np.full(be._n_out, np.nan)
        ok, sg, se, k, v = plan_from_solution(
            w, x0, NO_KNOWN if known is None else known, be._maps, be._lay, out
        )
        u, y, k_ref, v_ref = outputs_reference(be, x0, known, w)
        N = be.qp.N
        assert ok and (sg, se) == (0.0, 0.03)
        np.testing.assert_array_equal(out[: N + 2], u)
        np.testing.assert_allclose(out[N + 2 :], y, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose([k, v], [k_ref, v_ref], rtol=1e-11, atol=1e-12)


def test_plan_from_solution_finds_the_interpolated_contact_and_rejects_nan(oscillator) -> None:
    """A descent at 1 m/s from 0.25 m: contact a quarter of the way past k = 2 (dt 0.1 s)."""
    cfg = _cfg()
    be = DAQPBackend(oscillator.qp(cfg), cfg)
    x0 = np.array([0.0, 0.0, 0.0, 0.25, -1.0, -1.0, 0.0])
    w = np.zeros(be._nc)
    out = np.empty(be._n_out)
    ok, _sg, _se, k, v = plan_from_solution(w, x0, NO_KNOWN, be._maps, be._lay, out)
    _u, y, k_ref, v_ref = outputs_reference(be, x0, None, w)
    assert ok and k == pytest.approx(k_ref, abs=1e-12) and v == pytest.approx(v_ref, abs=1e-12)
    assert 2.0 < k < 3.0
    w[0] = np.nan
    out[:] = 7.0
    ok, *_ = plan_from_solution(w, x0, NO_KNOWN, be._maps, be._lay, out)
    assert not ok and np.all(out == 7.0)  # (nothing written)


def test_pack_plan_maps_checks_the_shapes() -> None:
    z = np.zeros
    args = dict(
        FT=z((7, 4)), f0=z(4), GT=z((7, 5)), ub0=z(4), lb0=z(4), ug0=z(5), lg0=z(5),
        FkT=z((6, 4)), GkT=z((6, 5)), YxT=z((7, 9)), YkT=z((6, 9)), YuT=z((2, 9)),
        blocks=np.array([1, 1]), ub_first=1.0, lb_first=-1.0, ddu_m_s=0.1, cap_speed_m_s=0.02,
        g_gap=1, n_env=1,
    )  # fmt: skip
    pack_plan_maps(**args)
    with pytest.raises(ValueError, match="blocks"):
        pack_plan_maps(**{**args, "blocks": np.array([1, 2])})
    with pytest.raises(ValueError, match="output maps"):
        pack_plan_maps(**{**args, "YxT": z((7, 8))})


@pytest.mark.parametrize("blocks", [0, 6], ids=["unblocked", "blocked"])
def test_active_set_plan_is_the_vectors_the_solver_and_the_plan_in_turn(oscillator, blocks):
    """The fused call against its three parts called from Python, on two backends fed the
    same sequence (hot starts included): the same exit flags, iterations and bits."""
    cfg = _cfg(blocks)
    qp = oscillator.qp(cfg)
    fused, parts = ActiveSetBackend(qp, cfg), ActiveSetBackend(qp, cfg)
    rng = np.random.default_rng(11)
    seq = [(x0, None, None) for x0 in STATES]
    seq += [(STATES[3], 5, None), (STATES[2], None, _known(qp, rng)), (STATES[0], 2, None)]
    for x0, free_from, known in seq:
        kn = NO_KNOWN if known is None else known
        ff = qp.N if free_from is None else free_from
        out_a, out_b = np.empty(fused._n_out), np.empty(parts._n_out)
        xa, xb = np.empty(7), np.empty(7)
        flag_a, *rest_a = active_set_plan(
            *map(float, x0), ff, kn, xa, fused._maps, fused._lay, fused._v, out_a,
            *fused._solver_arrays(),
        )  # fmt: skip
        plan_vectors(*map(float, x0), ff, kn, xb, parts._maps, parts._lay, parts._v)
        flag_b = parts.solver.solve(parts._f, parts._bu, parts._bl)
        rest_b = plan_from_solution(parts.solver.w, xb, kn, parts._maps, parts._lay, out_b)
        assert flag_a == flag_b == controller.active_set.EXIT_OPTIMAL
        assert fused.solver.iterations == parts.solver.iterations
        np.testing.assert_array_equal(fused._v, parts._v)
        np.testing.assert_array_equal(np.array(rest_a, float), np.array(rest_b, float))
        np.testing.assert_array_equal(out_a, out_b)


@pytest.mark.parametrize("backend", ["daqp", "active_set"])
def test_solve_plan_is_solve_then_the_planners_outputs(oscillator, backend) -> None:
    """`solve_plan` against `solve` and the outputs formed from its plan in numpy, on two
    backends fed the same sequence; a bad state fails it without outputs."""
    from controller.qp import make_backend

    cfg = MPCConfig.from_dict({"dt_s": 0.1, "horizon_steps": 20, "backend": backend})
    qp = oscillator.qp(cfg)
    a, b = make_backend(qp, cfg, time_limit_s=1e6), make_backend(qp, cfg, time_limit_s=1e6)
    rng = np.random.default_rng(2)
    for x0, free_from in [(s, None) for s in STATES] + [(STATES[3], 4), (STATES[1], None)]:
        known = _known(qp, rng) if free_from == 4 else None
        x = np.empty(7)
        ps = a.solve_plan(x, *map(float, x0), free_from, known)
        res = b.solve(x0, free_from, known)
        np.testing.assert_array_equal(x, x0)
        assert ps.result.status is res.status is QPStatus.SOLVED
        assert ps.result.iterations == res.iterations and ps.result.raw_status == res.raw_status
        np.testing.assert_array_equal(ps.result.du_m_s, res.du_m_s)
        assert (ps.result.gap_slack_m, ps.result.envelope_slack_m_s) == (
            res.gap_slack_m, res.envelope_slack_m_s,
        )  # fmt: skip
        np.testing.assert_array_equal(a.solution, b.solution)
        y = qp.Yx @ x0 + qp.Yu @ res.du_m_s + (0.0 if known is None else qp.Yk @ known)
        np.testing.assert_array_equal(ps.plan[: qp.N], res.du_m_s)
        np.testing.assert_allclose(ps.plan[qp.N + 2 :], y, rtol=1e-13, atol=1e-12)
        assert not ps.plan.flags.writeable and not ps.result.du_m_s.flags.writeable
    bad = a.solve_plan(np.empty(7), *map(float, STATES[0][:6]), math.nan)
    assert bad.result.status is QPStatus.FAILED and bad.plan is None
    assert math.isnan(bad.k_contact)


def test_the_fused_kernel_was_compiled_with_this_solver() -> None:
    """numba's cache of `active_set_plan` is keyed on controller/plan_kernels.py alone, and
    the kernel holds `ldp_solve`'s code: when controller/active_set.py changes, set
    `SOLVER_SOURCE_SHA256` to the hash this test prints (which rebuilds the cache)."""
    source = Path(controller.active_set.__file__).read_bytes()
    digest = hashlib.sha256(source).hexdigest()
    assert digest == SOLVER_SOURCE_SHA256, (
        f"controller/active_set.py changed: set SOLVER_SOURCE_SHA256 = {digest!r} in "
        "controller/plan_kernels.py"
    )


@pytest.mark.parametrize("backend", ["daqp", "active_set"])
def test_solve_plan_reports_a_timeout_and_crossed_bounds_as_solve_does(oscillator, backend):
    """A cut iteration limit (`QPStatus.TIMEOUT`) and a previous change the jerk window cannot
    bring back within the acceleration bound (`QPStatus.FAILED`, no iteration): the statuses,
    iterations and exit flags of `solve`, no outputs; the next solve is hot as before."""
    from controller.qp import make_backend

    cfg = MPCConfig.from_dict({"dt_s": 0.1, "horizon_steps": 40, "backend": backend})
    qp = oscillator.qp(cfg)
    a, b = make_backend(qp, cfg, time_limit_s=30.0), make_backend(qp, cfg, time_limit_s=30.0)
    x0 = np.array([0.015, 0.003, 0.002, 6.0, -1.2, -1.2, -0.01])
    crossed = x0.copy()
    crossed[6] = -5.0 * qp.limits.du_max_m_s
    for be in (a, b):
        be.set_iteration_limit(1)
    for state in (x0, crossed):
        ps = a.solve_plan(np.empty(7), *map(float, state))
        res = b.solve(state)
        assert ps.result.status is res.status is not QPStatus.SOLVED and ps.plan is None
        assert (ps.result.iterations, ps.result.raw_status) == (res.iterations, res.raw_status)
        assert np.all(ps.result.du_m_s == 0.0)
    for be in (a, b):
        be.set_iteration_limit(None)
    ps, res = a.solve_plan(np.empty(7), *map(float, x0)), b.solve(x0)
    assert ps.result.status is res.status is QPStatus.SOLVED
    assert ps.result.iterations == res.iterations
    np.testing.assert_array_equal(ps.result.du_m_s, res.du_m_s)


@pytest.mark.parametrize("backend", ["daqp", "active_set"])
def test_the_controller_plans_the_same_through_solve_plan_and_through_a_proxys_solve(lin, backend):
    """The planner solves a condensed backend through `solve_plan`, and a proxy that forwards
    its other attributes to that backend (as `benchmarks.solve_time`'s recorder does) through
    the proxy's `solve`, with the outputs formed in the planner: the same commands to the
    last bits (the same kernels), the proxy called every solve."""
    from controller.mpc import LandingController
    from sim.task import bound_by_iterations

    class Proxy:
        def __init__(self, inner):
            self.inner, self.calls = inner, 0

        def solve(self, x0, free_from=None, known=None):
            self.calls += 1
            return self.inner.solve(x0, free_from, known)

        def __getattr__(self, name):
            return getattr(self.inner, name)

    cfg = MPCConfig(dt_s=0.1, horizon_steps=30, backend=backend)
    ctls = [LandingController(cfg, lin.model()) for _ in range(2)]
    for ctl in ctls:
        bound_by_iterations(ctl)
    proxy = Proxy(ctls[1].backend)
    ctls[1].set_backend(proxy)
    plants = [lin.Plant(seed=4) for _ in ctls]
    for _ in range(60):
        a, b = (ctl.step(p.measure()) for ctl, p in zip(ctls, plants, strict=True))
        for cmd, p in ((a, plants[0]), (b, plants[1])):
            p.advance(cmd.hoist_speed_ref_m_s)
        assert (a.status, a.iterations) == (b.status, b.iterations)
        assert a.hoist_speed_ref_m_s == b.hoist_speed_ref_m_s
        np.testing.assert_array_equal(a.plan_gap_m, b.plan_gap_m)
        np.testing.assert_array_equal(a.plan_speed_ref_m_s, b.plan_speed_ref_m_s)
        np.testing.assert_array_equal(
            [a.touchdown_time_s, a.touchdown_rel_velocity_m_s],
            [b.touchdown_time_s, b.touchdown_rel_velocity_m_s],
        )
    assert proxy.calls >= 50
