"""The compiled kernels (`controller.kernels`) against numpy references of the same functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.kernels import (
    plan_outputs,
    relaxation_holds,
    swell_reductions,
)


def plan_outputs_reference(x0, YxT, Yu, du):
    """numpy: the outputs and the first contact (k >= 1, gap <= 0), interpolated from k - 1."""
    y = x0 @ YxT + Yu @ du
    n1 = y.shape[0] // 3
    gap = y[:n1]
    hits = np.flatnonzero(gap <= 0.0)
    if hits.size == 0 or hits[0] == 0:
        return y, math.nan, math.nan
    k = int(hits[0])
    w = gap[k - 1] / (gap[k - 1] - gap[k]) if gap[k - 1] > gap[k] else 1.0
    v = y[n1 + k - 1] + w * (y[n1 + k] - y[n1 + k - 1])
    return y, k - 1 + w, v


@pytest.mark.parametrize("seed", range(5))
def test_plan_outputs_and_the_contact_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    N = 12
    n1 = N + 1
    x0, YxT, Yu, du = (
        rng.normal(size=7), rng.normal(size=(7, 3 * n1)), rng.normal(size=(3 * n1, N)),
        rng.normal(size=N),
    )  # fmt: skip
    y = np.empty(3 * n1)
    k, v = plan_outputs(x0, YxT, np.ascontiguousarray(Yu.T), du, y)
    y_ref, k_ref, v_ref = plan_outputs_reference(x0, YxT, Yu, du)
    np.testing.assert_allclose(y, y_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose([k, v], [k_ref, v_ref], rtol=1e-12, atol=1e-12)


def _descent(gaps_m: list[float]) -> tuple[np.ndarray, ...]:
    """``x0``, ``Yx.T``, ``Yu.T`` and ``du`` whose outputs are ``gaps_m`` (gap), ``-1 - k``
    (relative velocity) and zeros."""
    n1 = len(gaps_m)
    YxT = np.zeros((7, 3 * n1))
    YxT[0, :n1] = gaps_m
    YxT[0, n1 : 2 * n1] = -1.0 - np.arange(n1)
    x0 = np.zeros(7)
    x0[0] = 1.0
    return x0, YxT, np.zeros((n1 - 1, 3 * n1)), np.zeros(n1 - 1)


def test_plan_outputs_interpolates_the_first_contact() -> None:
    # gap 3, 2, 1, -1, -2: contact half way between k = 2 and 3, where v_rel = -3.5
    x0, YxT, Yu, du = _descent([3.0, 2.0, 1.0, -1.0, -2.0])
    k, v = plan_outputs(x0, YxT, Yu, du, np.empty(YxT.shape[1]))
    assert (k, v) == (2.5, -3.5)


@pytest.mark.parametrize("gaps", [[1.0, 0.5, 0.2, 0.1], [0.0, 1.0, -1.0, 2.0]])
def test_plan_outputs_without_a_contact_is_nan(gaps: list[float]) -> None:
    # no gap at or below zero, or one at k = 0 only counting (not a contact of the plan)
    x0, YxT, Yu, du = _descent(gaps)
    k, v = plan_outputs(x0, YxT, Yu, du, np.empty(YxT.shape[1]))
    assert math.isnan(k) and math.isnan(v)


@pytest.mark.parametrize("free_from", [None, 7])
def test_daqp_backend_vectors_are_the_qps_reference_vectors(oscillator, free_from) -> None:
    """`DAQPBackend`'s vectors (the kernel) against `LandingQP.condensed_vectors` (numpy)."""
    from controller.config import MPCConfig
    from controller.qp_daqp import DAQPBackend

    cfg = MPCConfig.from_dict({"dt_s": 0.1, "horizon_steps": 20})
    qp = oscillator.qp(cfg)
    be = DAQPBackend(qp, cfg)
    rng = np.random.default_rng(7)
    ng = qp.Ag.shape[0]
    for _ in range(5):
        x0 = np.array([0.01, -0.002, 0.001, 1.0, -0.5, -0.5, 0.01]) * rng.uniform(0.5, 2.0, 7)
        f, lb, ub = np.zeros(qp.nc), np.zeros(qp.nc), np.zeros(qp.nc)
        lg, ug = np.zeros(ng), np.zeros(ng)
        qp.condensed_vectors(x0, f, lb, ub, lg, ug, free_from=free_from)
        be._fill(x0, free_from)
        np.testing.assert_allclose(be._f, f, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(be._bu, np.concatenate([ub, ug]), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(be._bl, np.concatenate([lb, lg]), rtol=1e-13, atol=1e-12)


# ---------------------------------------------------------------------------- Kalman filter
def _filter_problem(seed: int, n: int = 5):
    """A random stable-ish transition, inputs, symmetric positive definite P, Q."""
    rng = np.random.default_rng(seed)
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, 2))
    L = rng.normal(size=(n, n))
    P = L @ L.T + n * np.eye(n)
    M = rng.normal(size=(n, n))
    Q = 0.01 * (M @ M.T)
    return rng, A, B, P, Q, rng.normal(size=n)


def kalman_update_reference(x, P, h, nu, variance, gate2, count, max_rejected, seen, p0_diag):
    """numpy: the gated scalar update; ``(x, P, outcome, count)``."""
    P = P.copy()
    S = h @ P @ h + variance
    outcome = 0
    if nu * nu > gate2 * S:
        count += 1
        if count < max_rejected:
            return x, P, 1, count
        outcome = 2
    count = 0
    if outcome == 2:
        idx = np.flatnonzero(seen)
        P[idx, :] = 0.0
        P[:, idx] = 0.0
        P[idx, idx] = p0_diag[idx]
        S = h @ P @ h + variance
    K = P @ h / S
    return x + K * nu, P - S * np.outer(K, K), outcome, count


@pytest.mark.parametrize("n", [5, 7])
def test_kalman_predict_is_a_x_plus_b_u_and_a_p_a_t_plus_q(n: int) -> None:
    from controller.kernels import kalman_predict

    _, A, B, P, Q, x = _filter_problem(n, n)
    x_ref, P_ref = A @ x + B @ np.array([0.3, -2.0]), A @ P @ A.T + Q
    kalman_predict(x, P, A, B, Q, 0.3, -2.0)
    np.testing.assert_allclose(x, x_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(P, P_ref, rtol=1e-13, atol=1e-13)
    assert np.array_equal(P, P.T)  # the upper triangle, mirrored


@pytest.mark.parametrize(("nu", "count", "expected"), [(0.5, 2, 0), (50.0, 0, 1), (50.0, 2, 2)])
def test_kalman_update_gates_and_resets_as_numpy(nu: float, count: int, expected: int) -> None:
    """Accepted (the count cleared), rejected (counted), and accepted as a genuine change at
    the third rejection in a row (the seen states' covariance reset to the initial one)."""
    from controller.kernels import kalman_update

    _, _, _, P, _, x = _filter_problem(3)
    h = np.array([-0.4, 0.0, 0.0, 1.0, 0.0])
    seen = np.array([True, True, True, True, False])
    p0 = np.array([1e-4, 1e-5, 1e-4, 1e-6, 1e-4])
    rejected = np.array([0, 0, count, 0, 0], dtype=np.int64)
    x_ref, P_ref, out_ref, count_ref = kalman_update_reference(
        x, P, h, nu, 0.01, 9.0, count, 3, seen, p0
    )
    out = kalman_update(x, P, h, nu, 0.01, 9.0, rejected, 2, 3, seen, p0)
    assert (out, int(rejected[2])) == (expected, count_ref) and out_ref == expected
    np.testing.assert_allclose(x, x_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-15)
    assert np.array_equal(P, P.T)


def test_kalman_filter_step_is_predictions_then_the_readings_in_order() -> None:
    """Two predictions, then position, speed, gap (with its input term, offset and sinkage)
    and heel rate in that order (the heel absent), against numpy step by step."""
    from controller.kernels import kalman_filter_step

    _, A, B, P, Q, x = _filter_problem(11)
    rng = np.random.default_rng(12)
    H = np.zeros((5, 5))
    H[0], H[1, 3], H[2, 4], H[3, 0], H[4] = rng.normal(size=5), 1.0, 1.0, 1.0, rng.normal(size=5)
    HU = rng.normal(size=(5, 2)) * np.array([[1.0], [0.0], [0.0], [1.0], [1.0]])
    offset = np.array([-5.0, 0.0, 0.0, 0.02, 0.0])
    R = np.array([1e-4, 1e-6, 1e-4, 1e-6, 1e-6])
    seen = np.abs(H) > 0.0
    p0 = np.full(5, 1e-3)
    r, m, extra = 0.4, 1.0e3, -0.003
    xr, Pr = x.copy(), P.copy()
    for _ in range(2):
        xr, Pr = A @ xr + B @ np.array([r, m]), A @ Pr @ A.T + Q
    readings = np.array([2.0, 1.5, -0.2, np.nan, 0.01])
    count = 0
    for s in (1, 2, 0, 4):
        y = H[s] @ xr + HU[s] @ np.array([r, m]) + offset[s] + (extra if s == 0 else 0.0)
        xr, Pr, _, count = kalman_update_reference(
            xr, Pr, H[s], readings[s] - y, R[s], 1e12, count, 3, seen[s], p0
        )
    rejected = np.zeros(5, dtype=np.int64)
    out = kalman_filter_step(
        x, P, A, B, Q, 2, r, m, readings, extra, H, HU, offset, R, 1e12, rejected, 3, seen, p0
    )
    assert out == 0
    np.testing.assert_allclose(x, xr, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(P, Pr, rtol=1e-11, atol=1e-14)


def test_kalman_filter_step_reports_a_rejected_reading_by_its_bit() -> None:
    from controller.kernels import kalman_filter_step

    _, A, B, P, Q, x = _filter_problem(4)
    H = np.eye(5)[[3, 3, 4, 0, 1]]
    readings = np.array([1e6, np.nan, np.nan, np.nan, np.nan])  # the gap, far off
    rejected = np.zeros(5, dtype=np.int64)
    z = np.zeros((5, 2))
    args = (H, z, np.zeros(5), np.full(5, 1e-4), 9.0, rejected, 3, np.abs(H) > 0, np.ones(5))
    assert kalman_filter_step(x, P, A, B, Q, 1, 0.0, 0.0, readings, 0.0, *args) == 1 << 0
    assert rejected[0] == 1


def test_within_tolerance_and_all_finite() -> None:
    from controller.kernels import all_finite, within_tolerance

    P = np.eye(3)
    tol = np.full((3, 3), 0.1)
    assert within_tolerance(P, P + 0.05, tol) and not within_tolerance(P, P + 0.2, tol)
    Q = P.copy()
    Q[2, 0] = 5.0  # the lower triangle is not read
    assert within_tolerance(Q, P, tol)
    assert all_finite(np.zeros(3), P)
    P[1, 2] = math.inf
    assert not all_finite(np.zeros(3), P)


def relaxation_holds_reference(
    w, A_gap, A_cap, kappa, bl_gap, bu_gap, bu_env, bl_cap, bu_cap, i_sg
):
    """numpy: every gap, envelope (``cap - kappa_i (gap - e_sg)``, multiplied out) and cap
    row within its bounds."""
    N = A_gap.shape[0]
    e_sg = np.zeros(w.shape[0])
    e_sg[i_sg] = 1.0
    A_env = np.vstack([A_cap - k * (A_gap - e_sg) for k in kappa])
    return bool(
        np.all(A_gap @ w >= bl_gap) and np.all(A_gap @ w <= bu_gap)
        and np.all(A_env @ w <= bu_env)
        and np.all(A_cap @ w >= bl_cap) and np.all(A_cap @ w <= bu_cap)
    ) and bu_env.shape[0] == kappa.shape[0] * N  # fmt: skip


@pytest.mark.parametrize("seed", range(40))
def test_relaxation_holds_matches_numpy(seed: int) -> None:
    """Random rows and a solution, with bounds at or near the rows' values, so that about
    half the cases hold; the kernel and the multiplied-out rows agree."""
    rng = np.random.default_rng(seed)
    N, nc, S = 8, 10, 3
    w = rng.normal(size=nc)
    A_gap, A_cap = rng.normal(size=(N, nc)), rng.normal(size=(N, nc))
    kappa = np.sort(rng.uniform(0.2, 2.0, size=S + 1))[::-1].copy()
    g, c = A_gap @ w, A_cap @ w
    env = np.concatenate([c - k * (g - w[nc - 2]) for k in kappa])
    slack = 0.05 if seed % 2 else 1.0  # (a small slack: some draw below breaks a bound)
    bl_gap = g - np.abs(rng.normal(size=N))
    bu_gap = np.full(N, 1e30)
    bu_env = env + slack * rng.normal(size=env.shape[0]) + 0.1
    bl_cap, bu_cap = np.full(N, -1e30), c + np.abs(rng.normal(size=N))
    args = (w, A_gap, A_cap, kappa, bl_gap, bu_gap, bu_env, bl_cap, bu_cap, nc - 2)
    assert relaxation_holds(*args) is relaxation_holds_reference(*args)
    # a gap or cap row broken alone is seen
    bl_broken = bl_gap.copy()
    bl_broken[N - 1] = g[N - 1] + 1e-9
    broken = (w, A_gap, A_cap, kappa, bl_broken, bu_gap, bu_env + 10.0, bl_cap, bu_cap, nc - 2)
    assert relaxation_holds(*broken) is False


def swell_reductions_reference(m00, m11, m01, b0, b1, det, raw_det, periods_s, span_s, f, p):
    """numpy: the swell fit's candidates (`controller.swell`'s arithmetic in whole arrays)."""
    distinct = (det > f * raw_det) & (span_s >= p * periods_s)
    safe = np.where(distinct, det, 1.0)
    a0 = (m11 * b0 - m01 * b1) / safe
    a1 = (m00 * b1 - m01 * b0) / safe
    return distinct.any(), a0, a1, np.where(distinct, a0 * b0 + a1 * b1, -math.inf)


@pytest.mark.parametrize("seed", range(10))
def test_swell_reductions_are_numpys_to_the_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 64
    m00, m11 = rng.uniform(1.0, 50.0, size=(2, n))
    m01 = rng.uniform(-5.0, 5.0, size=n)
    b0, b1 = rng.normal(size=(2, n))
    det = m00 * m11 - m01 * m01
    raw_det = det * rng.uniform(1.0, 40.0, size=n)  # some below the distinctness threshold
    periods_s = np.geomspace(4.0, 30.0, n)
    span_s = float(rng.uniform(20.0, 80.0))
    f, p = 0.0625, 2.5
    a0, a1, red = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    args = (m00, m11, m01, b0, b1, det, raw_det, periods_s, span_s, f, p)
    got = swell_reductions(*args, a0, a1, red)
    any_ref, a0_ref, a1_ref, red_ref = swell_reductions_reference(*args)
    assert got is bool(any_ref) and 0 < np.sum(red_ref == -math.inf) < n
    assert np.array_equal(a0, a0_ref) and np.array_equal(a1, a1_ref)
    assert np.array_equal(red, red_ref)


def test_swell_reductions_without_a_distinct_candidate_writes_nothing() -> None:
    n = 8
    ones = np.ones(n)
    out = [np.full(n, 7.0) for _ in range(3)]
    # every candidate's period longer than the window allows
    assert not swell_reductions(
        ones, ones, ones, ones, ones, ones, ones, np.full(n, 100.0), 10.0, 0.0, 2.5, *out
    )
    assert all(np.all(o == 7.0) for o in out)
