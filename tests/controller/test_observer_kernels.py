"""The observer stage's kernels (`controller.observer_kernels`) against numpy references and
against `controller.kernels.kalman_filter_step`, whose operations `filter_sample` repeats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.kernels import kalman_filter_step
from controller.observer_kernels import (
    IO_CLOSING,
    IO_DECK_SLOPE,
    IO_FINITE,
    IO_GAP_EXTRA,
    IO_GAP_PREDICTED,
    IO_GATE2,
    IO_MASK,
    IO_MAX_REJECTED,
    IO_MOMENT,
    IO_OUTCOME,
    IO_READINGS,
    IO_SIZE,
    IO_SPEED_REF,
    IO_STEADY,
    IO_STEPS,
    M_A,
    M_B,
    M_H,
    M_Q,
    M_VECTORS,
    SWELL_ACC_ROWS,
    SWELL_B0,
    SWELL_B1,
    SWELL_DET,
    SWELL_M00,
    SWELL_M01,
    SWELL_M11,
    SWELL_RAW_DET,
    SWELL_SUM_ROWS,
    filter_sample,
    model_stack,
    steady_stack,
    swell_basis,
    swell_best,
    swell_candidate_sums,
    swell_push,
)

_NO_STEADY = steady_stack(5, {})


def _problem(seed: int, n: int):
    """A random filter: stable-ish ``A``, inputs, SPD ``P`` and ``Q``, the five sensors' rows
    (gap, position, speed, heel, heel rate), their input terms, offsets and noises."""
    rng = np.random.default_rng(seed)
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, 2))
    L = rng.normal(size=(n, n))
    P = L @ L.T + n * np.eye(n)
    Mq = rng.normal(size=(n, n))
    Q = 0.01 * (Mq @ Mq.T)
    H = np.zeros((5, n))
    H[0], H[1, 3], H[2, 4], H[3, 0], H[4] = rng.normal(size=n), 1.0, 1.0, 1.0, rng.normal(size=n)
    HU = rng.normal(size=(5, 2)) * np.array([[1.0], [0.0], [0.0], [1.0], [1.0]])
    offset = np.array([-5.0, 0.0, 0.0, 0.02, 0.0])
    R = np.array([1e-4, 1e-6, 1e-4, 1e-6, 1e-6])
    p0 = np.full(n, 1e-3)
    return rng.normal(size=n), P, A, B, Q, H, HU, offset, R, p0


def _io(r, m, steps, readings, extra, gate2, max_rejected, c):
    io = np.full(IO_SIZE, np.nan)
    io[IO_SPEED_REF], io[IO_MOMENT], io[IO_STEPS] = r, m, steps
    io[IO_READINGS : IO_READINGS + 5] = readings
    io[IO_GAP_EXTRA], io[IO_GATE2], io[IO_MAX_REJECTED], io[IO_DECK_SLOPE] = (
        extra, gate2, max_rejected, c,
    )  # fmt: skip
    return io


def test_model_stack_holds_each_matrix_in_its_slab() -> None:
    x, P, A, B, Q, H, HU, offset, R, p0 = _problem(1, 7)
    M = model_stack(A, B, Q, H, HU, offset, R, p0)
    assert M.shape == (5, 7, 7) and M.flags.c_contiguous
    assert np.array_equal(M[M_A], A) and np.array_equal(M[M_Q], Q)
    assert np.array_equal(M[M_B][:, :2], B) and not M[M_B][:, 2:].any()
    assert np.array_equal(M[M_H][:5], H) and not M[M_H][5:].any()
    v = M[M_VECTORS]
    assert np.array_equal(v[0], p0) and np.array_equal(v[1, :5], offset)
    assert np.array_equal(v[2, :5], R) and np.array_equal(v[3:5, :5], HU.T)
    with pytest.raises(ValueError, match="at least 5 states"):
        model_stack(A[:4, :4], B[:4], Q[:4, :4], H[:, :4], HU, offset, R, p0[:4])


@pytest.mark.parametrize("n", [5, 7])
@pytest.mark.parametrize(
    "readings",
    [
        [2.0, 1.5, -0.2, np.nan, 0.01],  # no inclinometer
        [np.nan, 1.5, -0.2, 0.003, np.nan],  # no laser
        [1e3, 1.5, -0.2, 0.003, 0.01],  # the laser far off: rejected
    ],
)
def test_filter_sample_is_kalman_filter_step_to_the_bit(n: int, readings: list[float]) -> None:
    """The estimate, covariance, rejection counts and outcome of `kalman_filter_step`, bit for
    bit, over three samples (the third in a row of a far-off laser reading: accepted as a
    genuine change, the covariance of what it sees reset)."""
    x, P, A, B, Q, H, HU, offset, R, p0 = _problem(3 + n, n)
    seen = np.ascontiguousarray(np.abs(H) > 0.0)
    M = model_stack(A, B, Q, H, HU, offset, R, p0)
    x2, P2 = x.copy(), P.copy()
    rej, rej2 = np.zeros(5, dtype=np.int64), np.zeros(5, dtype=np.int64)
    z = np.array(readings)
    r, m, extra, gate2 = 0.4, 1.0e3, -0.003, 9.0
    for steps in (2, 1, 1):
        ref = kalman_filter_step(
            x, P, A, B, Q, steps, r, m, z, extra, H, HU, offset, R, gate2, rej, 3, seen, p0
        )
        io = _io(r, m, steps, z, extra, gate2, 3, -0.4)
        out = filter_sample(x2, P2, M, seen, rej2, *steady_stack(n, {}), io)
        assert out == ref == io[IO_OUTCOME]
        assert np.array_equal(x2, x) and np.array_equal(P2, P) and np.array_equal(rej2, rej)
    if readings[0] == 1e3:
        assert ref & (1 << 1)  # the third rejection: accepted, reset (RESET_BIT of the gap)


def test_filter_sample_outputs_are_the_observers_numbers() -> None:
    """The gap's prediction after the update (the delayed row, its input term, offset and
    sinkage), the closing speed ``c p - v``, the sensor set and finiteness, against numpy."""
    x, P, A, B, Q, H, HU, offset, R, p0 = _problem(21, 5)
    seen = np.ascontiguousarray(np.abs(H) > 0.0)
    M = model_stack(A, B, Q, H, HU, offset, R, p0)
    r, m, extra, c = -0.3, 2.0e3, 0.002, -0.45
    io = _io(r, m, 1, [2.0, 1.5, -0.2, np.nan, 0.01], extra, 1e12, 3, c)
    assert filter_sample(x, P, M, seen, np.zeros(5, dtype=np.int64), *_NO_STEADY, io) == 0
    expected = H[0] @ x + HU[0] @ np.array([r, m]) + offset[0] + extra
    assert io[IO_GAP_PREDICTED] == pytest.approx(expected, rel=1e-14, abs=1e-14)
    assert io[IO_CLOSING] == c * x[1] - x[4]
    assert io[IO_MASK] == 0b10111  # gap, position, speed, heel rate
    assert io[IO_FINITE] == 1.0
    io[IO_READINGS : IO_READINGS + 5] = [math.inf, np.nan, np.nan, np.nan, np.nan]
    io[IO_GATE2] = math.inf  # (the infinite reading passes the gate)
    filter_sample(x, P, M, seen, np.zeros(5, dtype=np.int64), *_NO_STEADY, io)
    assert io[IO_FINITE] == 0.0 and io[IO_MASK] == 0b1


def test_filter_sample_takes_the_steady_covariance_within_its_tolerance() -> None:
    """A clean sample whose sensor set has a steady state takes its covariance when every
    upper-triangle entry is within the tolerance (`within_tolerance`'s test), else keeps its
    own; a set without one, or a rejected reading, never does."""
    from controller.kernels import within_tolerance

    x, P, A, B, Q, H, HU, offset, R, p0 = _problem(8, 5)
    seen = np.ascontiguousarray(np.abs(H) > 0.0)
    M = model_stack(A, B, Q, H, HU, offset, R, p0)
    readings = [2.0, 1.5, -0.2, np.nan, np.nan]  # the set 0b111
    x1, P1 = x.copy(), P.copy()
    filter_sample(
        x1,
        P1,
        M,
        seen,
        np.zeros(5, dtype=np.int64),
        *_NO_STEADY,
        _io(0.1, 0.0, 1, readings, 0.0, 1e12, 3, 0.0),
    )
    P_st = P1 + 1e-3 * np.eye(5)
    for scale, expected in ((2e-3, True), (5e-4, False)):
        tol = np.full((5, 5), scale)
        steady, known = steady_stack(5, {0b111: (P_st, tol), 0b11: (P_st, np.full((5, 5), 1.0))})
        assert within_tolerance(P1, P_st, tol) is expected
        x2, P2 = x.copy(), P.copy()
        io = _io(0.1, 0.0, 1, readings, 0.0, 1e12, 3, 0.0)
        filter_sample(x2, P2, M, seen, np.zeros(5, dtype=np.int64), steady, known, io)
        assert io[IO_STEADY] == float(expected)
        assert np.array_equal(P2, P_st if expected else P1) and np.array_equal(x2, x1)
    io = _io(0.1, 0.0, 1, [1e3, 1.5, -0.2, np.nan, np.nan], 0.0, 9.0, 3, 0.0)  # rejected
    filter_sample(x.copy(), P.copy(), M, seen, np.zeros(5, dtype=np.int64), steady, known, io)
    assert io[IO_OUTCOME] != 0 and io[IO_STEADY] == 0.0


# ---------------------------------------------------------------------------- swell detector
def _free_columns_reference(t, decay, wd):
    """numpy: the offset and free-roll basis (`SwellDetector._free_columns`'s formula)."""
    tau = t - t[-1]
    env = np.exp(-decay * tau)
    c, s = env * np.cos(wd * tau), env * np.sin(wd * tau)
    u = tau / max(t[-1] - t[0], 1.0)
    return np.column_stack((np.ones(t.size), c, s, u * c, u * s, u * u * c, u * u * s))


@pytest.mark.parametrize(("n", "window_s"), [(40, 100.0), (40, 12.0), (30, 7.0)])
def test_swell_basis_is_the_windows_orthonormal_free_basis_and_residual(
    n: int, window_s: float
) -> None:
    """The window (the blocks within ``window_s`` of the newest), an orthonormal basis of its
    free columns (the projection ``Q Q'`` equals numpy's least squares on them) and the roll's
    residual after it; a window under 16 blocks is not fitted."""
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.45, 0.55, size=n))
    y = 0.01 * np.sin(0.7 * t) + 1e-3 * rng.normal(size=n)
    q0, r0 = np.full((n, 7), np.nan), np.full(n, np.nan)
    first, rss0 = swell_basis(t, y, window_s, 0.03, 0.52, q0, r0)
    keep = t >= t[-1] - window_s
    assert first == int(np.argmax(keep)) and keep[first:].all()
    m = n - first
    if m < 16:
        assert rss0 == 0.0 and np.isnan(r0).all()
        return
    F = _free_columns_reference(t[first:], 0.03, 0.52)
    coef, *_ = np.linalg.lstsq(F, y[first:], rcond=None)
    r_ref = y[first:] - F @ coef
    Q = q0[:m]
    np.testing.assert_allclose(Q.T @ Q, np.eye(7), atol=1e-12)
    np.testing.assert_allclose(Q @ (Q.T @ F), F, atol=1e-10)  # spans the free columns
    np.testing.assert_allclose(r0[:m], r_ref, atol=1e-12)
    assert rss0 == pytest.approx(float(r_ref @ r_ref), rel=1e-9)


@pytest.mark.parametrize("shares", [1, 3, 6])
def test_swell_candidate_sums_are_the_projected_gram_matrices(shares: int) -> None:
    """Every candidate's projected Gram matrix, correlations with the residual and the two
    determinants, against numpy's matrix products; the same to the bit however the blocks are
    shared out."""
    rng = np.random.default_rng(5)
    m, nc = 37, 64
    q0, _ = np.linalg.qr(rng.normal(size=(m, 7)))
    q0 = np.ascontiguousarray(q0)
    y = rng.normal(size=m)
    r0 = y - q0 @ (q0.T @ y)
    C, S = rng.normal(size=(m, nc)), rng.normal(size=(m, nc))
    acc = np.full((SWELL_ACC_ROWS, nc), np.nan)
    sums = np.full((SWELL_SUM_ROWS, nc), np.nan)
    for k in range(shares):
        swell_candidate_sums(q0, r0, C, S, k * m // shares, (k + 1) * m // shares, acc, sums)
    qc, qs = q0.T @ C, q0.T @ S
    cc, ss, cs = (C * C).sum(0), (S * S).sum(0), (C * S).sum(0)
    m00, m11, m01 = cc - (qc * qc).sum(0), ss - (qs * qs).sum(0), cs - (qc * qs).sum(0)
    expected = {
        SWELL_M00: m00, SWELL_M11: m11, SWELL_M01: m01, SWELL_B0: r0 @ C, SWELL_B1: r0 @ S,
        SWELL_DET: m00 * m11 - m01 * m01, SWELL_RAW_DET: cc * ss - cs * cs,
    }  # fmt: skip
    for row, ref in expected.items():
        np.testing.assert_allclose(sums[row], ref, rtol=1e-11, atol=1e-11)
    one = np.full_like(sums, np.nan)
    swell_candidate_sums(q0, r0, C, S, 0, m, np.zeros_like(acc), one)
    assert np.array_equal(one, sums)


def test_swell_push_writes_both_slots_of_the_doubled_ring() -> None:
    cap, nc = 5, 64
    t, y = np.zeros(2 * cap), np.zeros(2 * cap)
    C, S = np.zeros((2 * cap, nc)), np.zeros((2 * cap, nc))
    omega = 2.0 * np.pi / np.geomspace(4.0, 30.0, nc)
    swell_push(t, y, C, S, omega, 3, 12.25, -0.004, 0.25)
    assert t[3] == t[3 + cap] == 12.25 and y[3] == y[3 + cap] == -0.004
    np.testing.assert_allclose(C[[3, 3 + cap]], np.cos(omega * 12.0)[None].repeat(2, 0), atol=1e-15)
    np.testing.assert_allclose(S[[3, 3 + cap]], np.sin(omega * 12.0)[None].repeat(2, 0), atol=1e-15)
    assert not np.delete(C, [3, 3 + cap], axis=0).any() and not np.delete(t, [3, 3 + cap]).any()


def _swell_best_reference(sums, periods, span, min_det_fraction, min_periods):
    """numpy: the reductions, ``np.argmax`` and the interior parabola's shift."""
    m00, m11, m01, b0, b1, det, raw = (sums[r] for r in range(SWELL_SUM_ROWS))
    distinct = (det > min_det_fraction * raw) & (span >= min_periods * periods)
    if not distinct.any():
        return -1, False, 0.0
    safe = np.where(distinct, det, 1.0)
    a0, a1 = (m11 * b0 - m01 * b1) / safe, (m00 * b1 - m01 * b0) / safe
    red = np.where(distinct, a0 * b0 + a1 * b1, -np.inf)
    k = int(np.argmax(red))
    if not 0 < k < red.size - 1 or np.isinf(red[k - 1]) or np.isinf(red[k + 1]):
        return k, False, 0.0
    curv = red[k - 1] - 2.0 * red[k] + red[k + 1]
    if not curv < 0.0:
        return k, False, 0.0
    return k, True, 0.5 * (red[k - 1] - red[k + 1]) / curv


@pytest.mark.parametrize("seed", range(6))
def test_swell_best_is_numpys_argmax_and_parabola(seed: int) -> None:
    """Random sums with a peaked line (interior or at an edge), some candidates not distinct,
    and none distinct: the same candidate, interior flag and shift as numpy."""
    rng = np.random.default_rng(seed)
    nc = 64
    periods = np.geomspace(4.0, 30.0, nc)
    sums = np.empty((SWELL_SUM_ROWS, nc))
    sums[SWELL_M00] = rng.uniform(1.0, 2.0, nc)
    sums[SWELL_M11] = rng.uniform(1.0, 2.0, nc)
    sums[SWELL_M01] = rng.uniform(-0.2, 0.2, nc)
    peak = [20, 0, 63, 40, 5, 30][seed]
    line = np.exp(-0.5 * ((np.arange(nc) - peak - rng.uniform(-0.4, 0.4)) / 3.0) ** 2)
    sums[SWELL_B0], sums[SWELL_B1] = line + 0.01 * rng.normal(size=nc), 0.01 * rng.normal(size=nc)
    sums[SWELL_DET] = sums[SWELL_M00] * sums[SWELL_M11] - sums[SWELL_M01] ** 2
    sums[SWELL_RAW_DET] = 2.0 * sums[SWELL_DET]
    sums[SWELL_DET, rng.choice(nc, size=8, replace=False)] = 0.0  # not distinct
    span = [100.0, 100.0, 100.0, 60.0, 100.0, 1.0][seed]  # 60 s: only periods <= 24 s
    a0, a1, red = np.zeros(nc), np.zeros(nc), np.zeros(nc)
    got = swell_best(sums, periods, span, 0.0625, 2.5, a0, a1, red)
    ref = _swell_best_reference(sums, periods, span, 0.0625, 2.5)
    assert got[:2] == ref[:2]
    assert got[2] == pytest.approx(ref[2], rel=1e-12, abs=1e-15)
    if seed == 5:
        assert got == (-1, False, 0.0)  # a 1 s window spans no period: none distinct


def test_the_kernels_were_compiled_with_this_kernels_module() -> None:
    """numba's cache of these kernels is keyed on controller/observer_kernels.py alone, and
    they hold controller/kernels.py's filter updates: when that file changes, set
    `KERNELS_SOURCE_SHA256` to the hash this test prints (which rebuilds the cache)."""
    import hashlib
    from pathlib import Path

    import controller.kernels
    from controller.observer_kernels import KERNELS_SOURCE_SHA256

    digest = hashlib.sha256(Path(controller.kernels.__file__).read_bytes()).hexdigest()
    assert digest == KERNELS_SOURCE_SHA256, (
        f"controller/kernels.py changed: set KERNELS_SOURCE_SHA256 = {digest!r} in "
        "controller/observer_kernels.py"
    )
