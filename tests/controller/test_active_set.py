"""The compiled dual active-set solver (`controller.active_set`) on random strictly convex QPs.

Oracles: the KKT conditions of the returned point and multipliers (stationarity, primal and
dual feasibility, complementarity, each to 1e-9), checked in numpy on the original data; DAQP's
one-shot ``daqp.solve`` (a cold start, an independent implementation); a cold solve of the
same problem for each hot start. Degenerate and infeasible problems give a flag, never an
exception.
"""

from __future__ import annotations

import daqp
import numpy as np
import pytest

from controller.active_set import (
    EXIT_INFEASIBLE,
    EXIT_ITERLIMIT,
    EXIT_NONFINITE,
    EXIT_OPTIMAL,
    ActiveSetQP,
    ldp_solve,
)
from ship_model.errors import ConfigError

INF = 1e30
#: KKT residuals accepted (the problems' data are of order 1).
KKT_TOL = 1e-9


def random_qp(rng: np.random.Generator, n: int, mg: int, ms: int) -> dict:
    """A strictly convex QP with ``ms`` simple bounds and ``mg`` two-sided rows, feasible (an
    interior point ``w0``), a fifth of the bounds infinite."""
    X = rng.normal(size=(n, n))
    H = X @ X.T + 0.1 * np.eye(n)
    A = rng.normal(size=(mg, n))
    w0 = rng.normal(size=n)
    c = np.concatenate([w0[:ms], A @ w0])
    bu = c + rng.uniform(0.05, 2.0, ms + mg)
    bl = c - rng.uniform(0.05, 2.0, ms + mg)
    bu[rng.random(ms + mg) < 0.2] = INF
    bl[rng.random(ms + mg) < 0.2] = -INF
    return {"H": H, "A": A, "ms": ms, "f": 3.0 * rng.normal(size=n), "bu": bu, "bl": bl}


def kkt_residuals(p: dict, w: np.ndarray, lam: np.ndarray) -> dict[str, float]:
    """The KKT residuals of ``w`` with the row multipliers ``lam`` (positive: upper bound)."""
    n, ms = p["H"].shape[0], p["ms"]
    C = np.vstack([np.eye(n)[:ms], p["A"]])
    vals = C @ w
    bu, bl = p["bu"], p["bl"]
    slack_hi = np.append(np.where(bu < 1e29, bu - vals, np.inf), np.inf)  # (never empty)
    slack_lo = np.append(np.where(bl > -1e29, vals - bl, np.inf), np.inf)
    lam = np.append(lam, 0.0)
    return {
        "stationarity": float(np.max(np.abs(p["H"] @ w + p["f"] + C.T @ lam[:-1]))),
        "primal": float(max(0.0, -np.min(slack_hi), -np.min(slack_lo))),
        # a positive multiplier only on an upper bound that holds with equality, and so on
        "complementarity": float(
            np.max(np.abs(np.maximum(lam, 0.0) * np.minimum(slack_hi, 1e3)))
            + np.max(np.abs(np.minimum(lam, 0.0) * np.minimum(slack_lo, 1e3)))
        ),
        # no multiplier on an infinite bound
        "dual": float(
            np.max(
                np.abs(lam[:-1])
                * ((lam[:-1] > 0.0) & (bu >= 1e29) | (lam[:-1] < 0.0) & (bl <= -1e29))
            )
            if lam.size > 1
            else 0.0
        ),
    }


def _solve(p: dict, **kw) -> tuple[ActiveSetQP, int]:
    qp = ActiveSetQP(p["H"], p["A"], p["ms"], **kw)
    return qp, qp.solve(p["f"], p["bu"], p["bl"])


@pytest.mark.parametrize("seed", range(40))
def test_random_qps_meet_the_kkt_conditions_and_equal_daqp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    p = random_qp(rng, n, int(rng.integers(0, 3 * n)), int(rng.integers(0, n + 1)))
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    res = kkt_residuals(p, qp.w, qp.multipliers)
    assert max(res.values()) < KKT_TOL, res
    sense = np.zeros(p["bu"].shape[0], dtype=np.int32)
    w, _fval, dflag, _info = daqp.solve(
        p["H"].copy(), p["f"].copy(), p["A"].copy(), p["bu"].copy(), p["bl"].copy(), sense
    )
    assert dflag == 1
    np.testing.assert_allclose(qp.w, w, rtol=0.0, atol=1e-8)


@pytest.mark.parametrize("seed", range(10))
def test_a_hot_started_sequence_equals_cold_solves(seed: int) -> None:
    """The linear term and the bounds drift from solve to solve (as a receding horizon's do):
    each hot solve, from the previous working set, factor and reference values, gives the
    solution of a cold solve of the same problem."""
    rng = np.random.default_rng(100 + seed)
    p = random_qp(rng, 30, 80, 30)
    hot = ActiveSetQP(p["H"], p["A"], p["ms"])
    cold = ActiveSetQP(p["H"], p["A"], p["ms"])
    f, bu, bl = p["f"].copy(), p["bu"].copy(), p["bl"].copy()
    finite_u, finite_l = bu < 1e29, bl > -1e29
    hot_its, cold_its = [], []
    for _ in range(30):
        f += 0.3 * rng.normal(size=f.shape)
        shift = 0.05 * rng.normal(size=bu.shape)
        bu[finite_u] += shift[finite_u]
        bl[finite_l] += shift[finite_l]
        assert hot.solve(f, bu, bl) == EXIT_OPTIMAL
        cold.reset()
        assert cold.solve(f, bu, bl) == EXIT_OPTIMAL
        np.testing.assert_allclose(hot.w, cold.w, rtol=0.0, atol=1e-10)
        hot_its.append(hot.iterations)
        cold_its.append(cold.iterations)
    assert sum(hot_its) < sum(cold_its)  # the point of the hot start


def test_a_bound_that_becomes_infinite_leaves_the_working_set() -> None:
    """A relaxation (a row's active bound set to infinity, as the post-contact rows are)
    between two solves: the hot solve drops the row and equals a cold one."""
    rng = np.random.default_rng(7)
    p = random_qp(rng, 20, 40, 20)
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    rows, upper = qp.working_set()
    general = [(r, u) for r, u in zip(rows.tolist(), upper.tolist(), strict=True) if r >= p["ms"]]
    assert general, "the test needs an active general row"
    bu, bl = p["bu"].copy(), p["bl"].copy()
    for r, u in general:
        if u:
            bu[r] = INF
        else:
            bl[r] = -INF
    assert qp.solve(p["f"], bu, bl) == EXIT_OPTIMAL
    rows, upper = qp.working_set()
    assert not set(zip(rows.tolist(), upper.tolist(), strict=True)) & set(general)
    cold = ActiveSetQP(p["H"], p["A"], p["ms"])
    assert cold.solve(p["f"], bu, bl) == EXIT_OPTIMAL
    np.testing.assert_allclose(qp.w, cold.w, rtol=0.0, atol=1e-10)


def test_dependent_rows_are_resolved() -> None:
    """Rows that repeat others (a row twice, a row equal to the sum of two simple bounds),
    all active at the optimum: the solution is the KKT point, as DAQP's."""
    rng = np.random.default_rng(3)
    n = 6
    X = rng.normal(size=(n, n))
    H = X @ X.T + np.eye(n)
    A = np.zeros((4, n))
    A[0, :2] = 1.0  # w0 + w1
    A[1] = A[0]  # the same row again
    A[2, 2] = 2.0  # a simple bound again, scaled
    A[3, :3] = [1.0, 1.0, 1.0]
    ms = n
    bu = np.array([1.0, 1.0, 0.5, INF, INF, INF, 2.0, 2.0, 1.0, 2.5])
    bl = -bu
    f = -10.0 * np.ones(n)  # pushes every variable up against its bounds
    p = {"H": H, "A": A, "ms": ms, "f": f, "bu": bu, "bl": bl}
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    res = kkt_residuals(p, qp.w, qp.multipliers)
    assert max(res.values()) < KKT_TOL, res
    w, _fval, dflag, _info = daqp.solve(
        H.copy(), f.copy(), A.copy(), bu.copy(), bl.copy(), np.zeros(bu.shape[0], dtype=np.int32)
    )
    assert dflag == 1
    np.testing.assert_allclose(qp.w, w, rtol=0.0, atol=1e-8)


def test_equal_bounds_hold_the_row_at_its_value() -> None:
    rng = np.random.default_rng(5)
    p = random_qp(rng, 8, 5, 8)
    c = 0.3
    p["bu"][8], p["bl"][8] = c, c  # the first general row fixed
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    assert abs(p["A"][0] @ qp.w - c) < 1e-9
    assert max(kkt_residuals(p, qp.w, qp.multipliers).values()) < KKT_TOL


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("crossed bounds", EXIT_INFEASIBLE),
        ("conflicting rows", EXIT_INFEASIBLE),
        ("nan in f", EXIT_NONFINITE),
        ("nan in a bound", EXIT_NONFINITE),
        ("iteration limit", EXIT_ITERLIMIT),
    ],
)
def test_bad_problems_give_a_flag_not_an_exception(case: str, expected: int) -> None:
    n = 4
    H = np.eye(n)
    A = np.array([[1.0, 1.0, 0.0, 0.0]])
    f = np.array([-5.0, -5.0, -5.0, -5.0])
    bu = np.array([1.0, 1.0, 1.0, 1.0, INF])
    bl = np.array([-1.0, -1.0, -1.0, -1.0, -INF])
    kw = {}
    if case == "crossed bounds":
        bl[2] = 2.0
    elif case == "conflicting rows":
        bl[4] = 3.0  # w0 + w1 >= 3 with w0, w1 <= 1
    elif case == "nan in f":
        f[1] = np.nan
    elif case == "nan in a bound":
        bu[4] = np.nan
    else:
        kw = {"iteration_limit": 1}
    qp = ActiveSetQP(H, A, n, **kw)
    assert qp.solve(f, bu, bl) == expected
    # the workspace stays usable: the good problem solves after it
    qp.set_iteration_limit(100)
    good = (np.full(n, -5.0), np.array([1.0, 1.0, 1.0, 1.0, INF]), np.full(n + 1, -1.0))
    assert qp.solve(*good) == EXIT_OPTIMAL
    np.testing.assert_allclose(qp.w, np.ones(n), rtol=0.0, atol=1e-12)


def test_zero_rows_are_ignored() -> None:
    """A zero row (as a jerk row inside a move block) never joins the working set."""
    H = np.eye(3)
    A = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    qp = ActiveSetQP(H, A, 0)
    flag = qp.solve(np.array([-3.0, 0.0, 0.0]), np.array([1.0, 2.0]), np.array([-1.0, -2.0]))
    assert flag == EXIT_OPTIMAL
    np.testing.assert_allclose(qp.w, [2.0, 0.0, 0.0], rtol=0.0, atol=1e-12)


def test_new_matrices_keep_the_working_set_that_stays_independent() -> None:
    rng = np.random.default_rng(11)
    p = random_qp(rng, 15, 30, 15)
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    H2 = p["H"] + 0.5 * np.eye(15)
    qp.set_matrices(H2, p["A"])
    assert qp.working_set()[0].size > 0
    assert qp.solve(p["f"], p["bu"], p["bl"]) == EXIT_OPTIMAL
    cold = ActiveSetQP(H2, p["A"], p["ms"])
    assert cold.solve(p["f"], p["bu"], p["bl"]) == EXIT_OPTIMAL
    np.testing.assert_allclose(qp.w, cold.w, rtol=0.0, atol=1e-10)


def test_a_snapshot_of_other_matrices_restores_its_working_set_refactorised() -> None:
    """A snapshot taken before `set_matrices` (its factor and reference values those of the
    old matrices): restored, the next solve is the new problem's, as a cold solve's."""
    rng = np.random.default_rng(17)
    p = random_qp(rng, 20, 60, 20)
    qp, flag = _solve(p)
    assert flag == EXIT_OPTIMAL
    snap = qp.snapshot()
    A2 = p["A"]  # the same rows, a new H: new rows M in the solver's coordinates
    H2 = p["H"] + np.diag(rng.uniform(0.0, 5.0, 20))
    qp.set_matrices(H2, A2)
    qp.restore(snap)
    assert qp.working_set()[0].size > 0
    bu = p["bu"].copy()
    bl = p["bl"].copy()
    cold = ActiveSetQP(H2, A2, 20)
    for k in range(3):
        f = p["f"] + k
        assert qp.solve(f, bu, bl) == EXIT_OPTIMAL
        cold.reset()
        assert cold.solve(f, bu, bl) == EXIT_OPTIMAL
        np.testing.assert_allclose(qp.w, cold.w, rtol=0.0, atol=1e-10)


def test_snapshot_and_restore_repeat_a_solve_bit_for_bit() -> None:
    rng = np.random.default_rng(13)
    p = random_qp(rng, 20, 50, 20)
    qp = ActiveSetQP(p["H"], p["A"], p["ms"])
    snap = qp.snapshot()
    runs = []
    for _ in range(2):
        qp.restore(snap)
        out = []
        for k in range(5):
            assert qp.solve(p["f"] + k, p["bu"], p["bl"]) == EXIT_OPTIMAL
            out.append((qp.w.copy(), qp.iterations))
        runs.append(out)
    for (w0, i0), (w1, i1) in zip(*runs, strict=True):
        assert np.array_equal(w0, w1) and i0 == i1


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"H": -np.eye(3)}, "not positive definite"),
        ({"H": np.ones((3, 2))}, "H: shape"),
        ({"A": np.ones((2, 4))}, "A: shape"),
        ({"ms": 4}, "ms: 4"),
        ({"primal_tol": 0.1}, "primal_tol"),
        ({"iteration_limit": 0}, "iterations"),
        ({"refresh_fraction": 1.5}, "refresh_fraction"),
        ({"H": np.full((3, 3), np.nan)}, "must be finite"),
    ],
)
def test_bad_construction_names_the_field(kwargs: dict, needle: str) -> None:
    args = {"H": np.eye(3), "A": np.ones((2, 3)), "ms": 3, **kwargs}
    with pytest.raises(ConfigError, match=needle):
        ActiveSetQP(args.pop("H"), args.pop("A"), args.pop("ms"), **args)


def test_a_solve_allocates_nothing_beyond_its_arguments() -> None:
    """numba's allocation counter over 20 hot solves (in a child process: the counter is
    switched on before numba starts): one allocation per array argument (numba's wrapper of
    each, 6 per call, as for any jitted function, measured beside it), none in the solve."""
    import os
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(
        """
        import numpy as np
        from numba import njit
        from numba.core.runtime import rtsys
        from controller.active_set import ActiveSetQP

        rng = np.random.default_rng(1)
        n, mg = 30, 80
        X = rng.normal(size=(n, n))
        H = X @ X.T + 0.1 * np.eye(n)
        A = rng.normal(size=(mg, n))
        w0 = rng.normal(size=n)
        c = np.concatenate([w0, A @ w0])
        bu, bl = c + 0.5, c - 0.5
        qp = ActiveSetQP(H, A, n)
        f = rng.normal(size=n)
        qp.solve(f, bu, bl)

        @njit
        def six(a, b, c, d, e, g):
            return a.shape[0]

        x = np.zeros(3)
        six(x, x, x, x, x, x)
        s0 = rtsys.get_allocation_stats().alloc
        for _ in range(20):
            six(x, x, x, x, x, x)
        s1 = rtsys.get_allocation_stats().alloc
        for k in range(20):
            assert qp.solve(f + 0.05 * k, bu, bl) == 1
        s2 = rtsys.get_allocation_stats().alloc
        print(s1 - s0, s2 - s1)
        """
    )
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    wrappers, solves = (int(v) for v in out.stdout.split())
    assert wrappers == 120 and solves == wrappers


def _drifting_sequence(rng: np.random.Generator, p: dict, steps: int):
    """``steps`` problems whose linear term and finite bounds drift (a receding horizon's)."""
    f, bu, bl = p["f"].copy(), p["bu"].copy(), p["bl"].copy()
    finite_u, finite_l = bu < 1e29, bl > -1e29
    for _ in range(steps):
        f += 0.3 * rng.normal(size=f.shape)
        shift = 0.05 * rng.normal(size=bu.shape)
        bu[finite_u] += shift[finite_u]
        bl[finite_l] += shift[finite_l]
        yield f.copy(), bu.copy(), bl.copy()


@pytest.mark.parametrize("seed", range(6))
def test_the_screening_changes_the_work_not_the_pivots(seed: int) -> None:
    """Against the plain search (``refresh_fraction`` 0: every row computed at every
    screening, DAQP's), a hot sequence with the screening takes the same pivots: the same
    iterations and working sets, the same solutions bit for bit (a row's value is the same
    dot product either way), for fewer row products."""
    rng = np.random.default_rng(100 + seed)
    p = random_qp(rng, 30, 80, 30)
    screened = ActiveSetQP(p["H"], p["A"], p["ms"])
    plain = ActiveSetQP(p["H"], p["A"], p["ms"], refresh_fraction=0.0)
    work_screened = work_plain = 0
    for f, bu, bl in _drifting_sequence(rng, p, 30):
        assert screened.solve(f, bu, bl) == plain.solve(f, bu, bl) == EXIT_OPTIMAL
        assert screened.iterations == plain.iterations
        assert np.array_equal(screened.w, plain.w)
        for a, b in zip(screened.working_set(), plain.working_set(), strict=True):
            assert np.array_equal(a, b)
        passes, dots = screened.row_work
        work_screened += passes * screened.m + dots
        passes, dots = plain.row_work
        work_plain += passes * plain.m + dots
    assert work_screened < work_plain


def test_the_screening_on_a_landing_approach_takes_the_plain_searchs_pivots(oscillator) -> None:
    """The landing QP (N = 50, the envelope's many rows near their bounds) along an approach
    from 15 m to 0.3 m above the deck: as above, bit for bit against the plain search."""
    from controller.config import MPCConfig
    from controller.qp_active_set import ActiveSetBackend

    cfg = MPCConfig(horizon_steps=50, dt_s=0.05, deadline_s=0.05)
    be = ActiveSetBackend(oscillator.qp(cfg), cfg, time_limit_s=30.0)
    screened = ActiveSetQP(be._H, be._A, be._nc, primal_tol=1e-9)
    plain = ActiveSetQP(be._H, be._A, be._nc, primal_tol=1e-9, refresh_fraction=0.0)
    far = np.array([0.026, -8.7e-5, 1.7e-6, 15.2, -0.0024, -0.0024, 0.0])
    near = np.array([0.01, 0.002, 0.0, 0.3, -0.3, -0.3, 0.02])
    iterations = 0
    for t in np.linspace(0.0, 1.0, 40):
        be._fill((1.0 - t) * far + t * near)
        assert screened.solve(be._f, be._bu, be._bl) == EXIT_OPTIMAL
        assert plain.solve(be._f, be._bu, be._bl) == EXIT_OPTIMAL
        assert screened.iterations == plain.iterations
        assert np.array_equal(screened.w, plain.w)
        iterations += screened.iterations
    assert iterations > 80  # the working set changed along the way


def test_the_compiled_callers_entry_equals_the_workspaces() -> None:
    """`ldp_solve` (the matrices one by one, for compiled callers) and `ActiveSetQP.solve`
    (`ldp_solve_ws`, one matrix array) on a hot sequence: bit for bit."""
    rng = np.random.default_rng(31)
    p = random_qp(rng, 20, 60, 20)
    a = ActiveSetQP(p["H"], p["A"], p["ms"])
    b = ActiveSetQP(p["H"], p["A"], p["ms"])
    for f, bu, bl in _drifting_sequence(rng, p, 10):
        flag = ldp_solve(
            b._M, b._R_inv, b._L, b._scale, f, bu, bl, b._fw, b._iw, b._tol
        )  # fmt: skip
        assert flag == a.solve(f, bu, bl) == EXIT_OPTIMAL
        assert a.iterations == b.iterations and np.array_equal(a.w, b.w)
