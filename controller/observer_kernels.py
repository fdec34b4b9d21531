"""Compiled kernels of the observer stage: the Kalman filter's sample in one call, and the
swell detector's fit.

`filter_sample` is `controller.kernels.kalman_filter_step` (the predictions, then each finite
reading) with the numbers the observer stage reads right after it: the gap's prediction after
the update (the gap-trust monitor's residual), the closing speed, the sensor set, whether the
estimate is finite, and the return to the steady path (`controller.kernels.within_tolerance`'s
test against the sensor set's steady covariance, `steady_stack`). It takes the filter's model
as one stack of (n, n) slabs (`model_stack`) and its scalars through one float64 array
(`IO_*`), so that the call passes eight arguments, not nineteen and a second call: a numba call
costs about 0.1 µs an argument on this machine (1.9 µs for `kalman_filter_step`'s nineteen,
0.6 µs for six). It runs `kalman_predict` and `kalman_readings` (the readings' updates) as
`kalman_filter_step` does, so the estimate and the covariance are `kalman_filter_step`'s to
the bit.

`swell_push`, `swell_basis`, `swell_candidate_sums` and `swell_best` are the swell detector's
staged fit (`controller.swell`): a completed block into the ring, the window's free basis and
residual, the candidates' sums a share of the window's blocks a sample, and the best candidate
(figures in `controller.swell`'s docstring).

Compiled at import from numba's on-disk cache (``cache=True``, explicit signatures), as
`controller.kernels`; tested against numpy references in
``tests/controller/test_observer_kernels.py``. numba keys a function's cache on its own file
alone, and these kernels hold `controller.kernels`' `kalman_predict`, `kalman_readings`,
`within_tolerance`, `all_finite` and `swell_reductions` compiled into them:
`KERNELS_SOURCE_SHA256` is the hash of the ``controller/kernels.py`` they were compiled with,
and a test fails when that file changes alone (updating the hash changes this file, which
rebuilds the cache), as `controller.plan_kernels.SOLVER_SOURCE_SHA256` does for the solver.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controller.kernels import (
    all_finite,
    kalman_predict,
    kalman_readings,
    swell_reductions,
    within_tolerance,
)

#: sha256 of controller/kernels.py, whose kernels these are compiled with (module docstring).
KERNELS_SOURCE_SHA256 = "f8fa76d382f19357f5d2b0963c0b5c4b326fc448f934c8d68b1fd7dbcae7f573"

__all__ = [
    "KERNELS_SOURCE_SHA256",
    "IO_CLOSING",
    "IO_DECK_SLOPE",
    "IO_FINITE",
    "IO_GAP",
    "IO_GAP_EXTRA",
    "IO_GAP_PREDICTED",
    "IO_GATE2",
    "IO_HEEL",
    "IO_HEEL_RATE",
    "IO_MASK",
    "IO_MAX_REJECTED",
    "IO_MOMENT",
    "IO_OUTCOME",
    "IO_POSITION",
    "IO_READINGS",
    "IO_SIZE",
    "IO_SPEED",
    "IO_SPEED_REF",
    "IO_STEADY",
    "IO_STEPS",
    "M_A",
    "M_B",
    "M_H",
    "M_Q",
    "M_VECTORS",
    "N_SENSOR_SETS",
    "SWELL_ACC_ROWS",
    "SWELL_B0",
    "SWELL_B1",
    "SWELL_DET",
    "SWELL_M00",
    "SWELL_M01",
    "SWELL_M11",
    "SWELL_N_FREE",
    "SWELL_RAW_DET",
    "SWELL_SUM_ROWS",
    "filter_sample",
    "model_stack",
    "steady_stack",
    "swell_basis",
    "swell_best",
    "swell_candidate_sums",
    "swell_push",
]

# `filter_sample`'s io array: inputs
IO_SPEED_REF = 0  #: speed reference held over the sample, m/s
IO_MOMENT = 1  #: known heeling moment, N*m
IO_STEPS = 2  #: samples to predict (a whole number)
#: 3..7: the readings in `Sensor` order (nan: absent): gap, position, speed, heel, heel rate
IO_READINGS = 3
IO_GAP, IO_POSITION, IO_SPEED, IO_HEEL, IO_HEEL_RATE = range(IO_READINGS, IO_READINGS + 5)
IO_GAP_EXTRA = 8  #: the deck's sinkage under the weight on it, m (added to the gap's row)
IO_GATE2 = 9  #: the innovation gate on nu^2 / S
IO_MAX_REJECTED = 10  #: rejections in a row accepted as a genuine change
IO_DECK_SLOPE = 11  #: the deck's slope dz/dphi at the landing point, m/rad
# outputs
IO_OUTCOME = 12  #: `kalman_filter_step`'s outcome bits
IO_GAP_PREDICTED = 13  #: the gap's prediction (as it arrives) after the update, m
IO_CLOSING = 14  #: deck speed less container speed, c*p - v (m/s)
IO_MASK = 15  #: the sensor set read (bit 1 << Sensor per finite reading)
IO_FINITE = 16  #: 1.0 if the estimate and the covariance are finite, else 0.0
#: 1.0 if the sample was clean and the covariance reached the sensor set's steady state (and
#: was set to it), else 0.0
IO_STEADY = 17
IO_SIZE = 18
#: Sensor sets (bit ``1 << Sensor`` per reading): the first index of `filter_sample`'s
#: ``steady`` stack.
N_SENSOR_SETS = 32

# the slabs of `model_stack`, each (n, n)
M_A = 0  #: Ae
M_B = 1  #: Be in columns 0 (speed reference) and 1 (moment)
M_Q = 2  #: Qd
M_H = 3  #: the sensors' delayed rows (rows 0..4, `Sensor` order)
#: rows: 0 the initial variances, 1 the readings' offsets, 2 their noise variances, 3 and 4
#: the delayed rows' coefficients of the speed reference and of the moment (columns 0..4)
M_VECTORS = 4
_N_SLABS = 5
_NS = 5  # sensors


def steady_stack(
    n: int, steady: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """`filter_sample`'s ``steady`` and ``steady_known`` from ``{sensor set: (P, tol)}`` (each
    (n, n); an empty dict for a filter without a steady path)."""
    stack = np.zeros((N_SENSOR_SETS, 2, n, n))
    known = np.zeros(N_SENSOR_SETS, dtype=bool)
    for mask, (P, tol) in steady.items():  # noqa: N806
        stack[mask, 0] = P
        stack[mask, 1] = tol
        known[mask] = True
    return stack, known


def model_stack(
    Ae: NDArray[np.float64],  # noqa: N803 - textbook names
    Be: NDArray[np.float64],  # noqa: N803
    Qd: NDArray[np.float64],  # noqa: N803
    H: NDArray[np.float64],  # noqa: N803
    HU: NDArray[np.float64],  # noqa: N803
    offset: NDArray[np.float64],
    R: NDArray[np.float64],  # noqa: N803
    p0_diag: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The filter's model as `filter_sample` takes it: a C-contiguous (5, n, n) stack of slabs
    (`M_A`, `M_B`, `M_Q`, `M_H`, `M_VECTORS`), zero where a slab is not full (n >= 5).

    Parameters
    ----------
    Ae, Qd : ndarray, shape (n, n)
    Be : ndarray, shape (n, 2)
    H : ndarray, shape (5, n)
    HU : ndarray, shape (5, 2)
    offset, R : ndarray, shape (5,)
    p0_diag : ndarray, shape (n,)
    """
    n = Ae.shape[0]
    if n < _NS:
        raise ValueError(f"model_stack: the filter needs at least {_NS} states, got {n}")
    M = np.zeros((_N_SLABS, n, n))
    M[M_A] = Ae
    M[M_B, :, :2] = Be
    M[M_Q] = Qd
    M[M_H, :_NS] = H
    v = M[M_VECTORS]
    v[0] = p0_diag
    v[1, :_NS] = offset
    v[2, :_NS] = R
    v[3, :_NS] = HU[:, 0]
    v[4, :_NS] = HU[:, 1]
    return M


@njit(
    "int64(float64[::1], float64[:, ::1], float64[:, :, ::1], boolean[:, ::1], int64[::1],"
    " float64[:, :, :, ::1], boolean[::1], float64[::1])",
    cache=True,
)
def filter_sample(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    M: NDArray[np.float64],  # noqa: N803
    seen: NDArray[np.bool_],
    rejected: NDArray[np.int64],
    steady: NDArray[np.float64],
    steady_known: NDArray[np.bool_],
    io: NDArray[np.float64],
) -> int:
    """One time-varying sample of the filter in place, and what the observer reads after it.

    ``steps`` predictions (`kalman_predict`), then each finite reading in the order position,
    speed, gap, heel, heel rate (`kalman_update`, gated): `kalman_filter_step`'s operations in
    its order. A clean sample (no reading rejected or reset) whose sensor set has a steady
    state takes its covariance if every upper-triangle entry is within the tolerance
    (`controller.kernels.within_tolerance`'s test; `controller.estimator.KalmanFilter`'s return
    to the steady path). Then into ``io``: the outcome bits, the gap's prediction ``h_gap x +
    hu_gap u + offset + extra`` after the update, the closing speed ``c*p - v``, the sensor
    set, whether ``x`` and ``P`` are finite and whether the steady state was reached.

    Parameters
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    M : ndarray, shape (5, n, n)
        The model (`model_stack`).
    seen : ndarray of bool, shape (5, n)
        Per sensor, the states a genuine change resets (`kalman_update`).
    rejected : ndarray of int64, shape (5,)
        Consecutive rejections per sensor (updated).
    steady : ndarray, shape (N_SENSOR_SETS, 2, n, n)
        Per sensor set, its steady covariance and the tolerance of each entry.
    steady_known : ndarray of bool, shape (N_SENSOR_SETS,)
        The sensor sets that have a steady state.
    io : ndarray, shape (IO_SIZE,)
        The inputs (`IO_SPEED_REF` .. `IO_DECK_SLOPE`); the outputs are written (`IO_OUTCOME`
        .. `IO_STEADY`).

    Returns
    -------
    int
        The outcome bits: ``1 << 2 s`` for sensor ``s`` rejected, ``1 << (2 s + 1)`` for one
        accepted after repeated rejections (`controller.estimator.REJECTED_BIT`, `RESET_BIT`).
    """
    A, B, Q, H, vec = M[M_A], M[M_B], M[M_Q], M[M_H], M[M_VECTORS]
    p0_diag, offset, R, hu_r, hu_m = vec[0], vec[1], vec[2], vec[3], vec[4]
    r, m = io[IO_SPEED_REF], io[IO_MOMENT]
    gap_extra = io[IO_GAP_EXTRA]
    gate2, max_rejected = io[IO_GATE2], int(io[IO_MAX_REJECTED])
    for _ in range(int(io[IO_STEPS])):
        kalman_predict(x, P, A, B, Q, r, m)
    out, mask = kalman_readings(
        x,
        P,
        io[IO_READINGS : IO_READINGS + 5],
        gap_extra,
        r,
        m,
        H,
        hu_r,
        hu_m,
        offset,
        R,
        gate2,
        rejected,
        max_rejected,
        seen,
        p0_diag,
    )
    n = x.shape[0]
    reached = False
    if out == 0 and steady_known[mask]:
        P_st = steady[mask, 0]  # noqa: N806
        reached = within_tolerance(P, P_st, steady[mask, 1])
        if reached:
            P[:, :] = P_st
    io[IO_STEADY] = 1.0 if reached else 0.0
    # the gap's prediction after the update (`KalmanFilter.predicted_measurement`'s sums)
    y = 0.0
    for k in range(n):
        y += H[0, k] * x[k]
    y += hu_r[0] * r + hu_m[0] * m
    io[IO_GAP_PREDICTED] = y + offset[0] + gap_extra
    io[IO_CLOSING] = io[IO_DECK_SLOPE] * x[1] - x[4]
    io[IO_OUTCOME] = out
    io[IO_MASK] = mask
    io[IO_FINITE] = 1.0 if all_finite(x, P) else 0.0
    return out


# ---------------------------------------------------------------------------- swell detector
#: Columns of the swell fit's offset and free-roll basis (`controller.swell.N_FREE`).
SWELL_N_FREE = 7
#: Rows of `swell_candidate_sums`' output: each candidate's projected Gram matrix ``m00, m11,
#: m01``, its correlations ``b0, b1`` with the residual, and the Gram determinants with and
#: without the projection.
SWELL_M00, SWELL_M11, SWELL_M01, SWELL_B0, SWELL_B1, SWELL_DET, SWELL_RAW_DET = range(7)
SWELL_SUM_ROWS = 7


@njit(
    "Tuple((int64, float64))(float64[::1], float64[::1], float64, float64, float64,"
    " float64[:, ::1], float64[::1])",
    cache=True,
)
def swell_basis(
    t_s: NDArray[np.float64],
    y: NDArray[np.float64],
    window_s: float,
    decay_1_s: float,
    wd_rad_s: float,
    q0: NDArray[np.float64],
    r0: NDArray[np.float64],
) -> tuple[int, float]:
    """The window of a swell fit, its free basis' orthonormal columns and the roll's residual.

    The window is the blocks within ``window_s`` of the newest. Its basis is
    `controller.swell.SwellDetector._free_columns` (the offset, the free roll
    ``e^(-decay tau) (cos, sin)(wd tau)`` and those times ``u`` and ``u^2``, ``u`` the time to
    the newest block over the span), made orthonormal by LAPACK's QR (``np.linalg.qr``, the
    same ``dgeqrf`` and ``dorgqr`` as `controller.swell._orthonormal`); the residual is
    ``y - Q0 (Q0' y)``.

    Parameters
    ----------
    t_s, y : ndarray, shape (n,)
        The blocks' times (s, increasing) and roll (rad).
    window_s : float
        The window's length, s.
    decay_1_s, wd_rad_s : float
        The free roll's decay rate (1/s) and damped frequency (rad/s).
    q0 : ndarray, shape (>= n, 7)
        Output: rows ``first .. n - 1`` less ``first`` hold the window's orthonormal basis.
    r0 : ndarray, shape (>= n,)
        Output: likewise the residual.

    Returns
    -------
    first : int
        The window's first block (``t_s[first:]``; ``n - first < 16``: too short, nothing
        written).
    rss0 : float
        The residual's sum of squares.
    """
    n = t_s.shape[0]
    newest = t_s[n - 1]
    first = 0
    while first < n and not t_s[first] >= newest - window_s:
        first += 1
    m = n - first
    if m < 16:
        return first, 0.0
    span = newest - t_s[first]
    scale = max(span, 1.0)
    free = np.empty((m, SWELL_N_FREE))
    for i in range(m):
        tau = t_s[first + i] - newest  # <= 0: the free roll's envelope grows into the past
        env = math.exp(-decay_1_s * tau)
        c = env * math.cos(wd_rad_s * tau)
        s = env * math.sin(wd_rad_s * tau)
        u = tau / scale
        free[i, 0] = 1.0
        free[i, 1] = c
        free[i, 2] = s
        free[i, 3] = u * c
        free[i, 4] = u * s
        free[i, 5] = u * u * c
        free[i, 6] = u * u * s
    q, _ = np.linalg.qr(free)
    proj = np.zeros(SWELL_N_FREE)  # Q0' y
    for i in range(m):
        for k in range(SWELL_N_FREE):
            proj[k] += q[i, k] * y[first + i]
    rss0 = 0.0
    for i in range(m):
        fit = 0.0
        for k in range(SWELL_N_FREE):
            q0[i, k] = q[i, k]
            fit += q[i, k] * proj[k]
        r0[i] = y[first + i] - fit
        rss0 += r0[i] * r0[i]
    return first, rss0


#: Rows of `swell_candidate_sums`' accumulators: ``Q0'C`` (7 rows), ``Q0'S`` (7), ``C'C``,
#: ``S'S``, ``C'S``, ``r0'C``, ``r0'S``, each per candidate (columns).
SWELL_ACC_ROWS = 2 * SWELL_N_FREE + 5


@njit(
    "void(float64[:, ::1], float64[::1], float64[:, ::1], float64[:, ::1], int64, int64,"
    " float64[:, ::1], float64[:, ::1])",
    cache=True,
)
def swell_candidate_sums(
    q0: NDArray[np.float64],
    r0: NDArray[np.float64],
    C: NDArray[np.float64],  # noqa: N803 - the columns' names in the fit
    S: NDArray[np.float64],  # noqa: N803
    i0: int,
    i1: int,
    acc: NDArray[np.float64],
    sums: NDArray[np.float64],
) -> None:
    """Blocks ``i0 .. i1 - 1`` of every swell candidate's sums (``C[:, j]``, ``S[:, j]``: the
    cosine and sine of candidate ``j`` at the window's blocks), added into ``acc``; from the
    last share (``i1`` = the window's length) each candidate's projected Gram matrix into
    ``sums``.

    With ``qc = Q0' C_j``, ``qs = Q0' S_j`` (the columns on the free basis): ``m00 = C'C -
    |qc|^2``, ``m11 = S'S - |qs|^2``, ``m01 = C'S - qc.qs``, ``b0 = r0'C``, ``b1 = r0'S``,
    ``det = m00 m11 - m01^2`` and ``raw_det = C'C S'S - (C'S)^2`` (`controller.swell._FitJob`;
    ``r0`` is orthogonal to ``Q0``). The loops run over the blocks outside and the candidates
    inside, along the rows (the candidates' sums side by side: SIMD), each sum in the blocks'
    order whatever the shares.

    Parameters
    ----------
    q0 : ndarray, shape (m, 7)
        The window's orthonormal free basis (`swell_basis`).
    r0 : ndarray, shape (m,)
        The roll's residual after it.
    C, S : ndarray, shape (m, n_candidates)
        The candidates' cosines and sines at the window's blocks.
    i0, i1 : int
        The blocks of this share (``0 <= i0 <= i1 <= m``; ``i0 = 0`` clears ``acc`` first).
    acc : ndarray, shape (SWELL_ACC_ROWS, n_candidates)
        The sums so far (updated).
    sums : ndarray, shape (SWELL_SUM_ROWS, n_candidates)
        Output when ``i1 = m``: rows `SWELL_M00` .. `SWELL_RAW_DET`.
    """
    m, nc = q0.shape[0], C.shape[1]
    nf = SWELL_N_FREE
    cc, ss, cs, bc, bs = 2 * nf, 2 * nf + 1, 2 * nf + 2, 2 * nf + 3, 2 * nf + 4
    if i0 == 0:
        acc[:, :] = 0.0
    for i in range(i0, i1):
        ci, si, ri = C[i], S[i], r0[i]
        for k in range(nf):
            qik = q0[i, k]
            a_c, a_s = acc[k], acc[nf + k]
            for j in range(nc):
                a_c[j] += qik * ci[j]
                a_s[j] += qik * si[j]
        a_cc, a_ss, a_cs, a_bc, a_bs = acc[cc], acc[ss], acc[cs], acc[bc], acc[bs]
        for j in range(nc):
            a_cc[j] += ci[j] * ci[j]
            a_ss[j] += si[j] * si[j]
            a_cs[j] += ci[j] * si[j]
            a_bc[j] += ri * ci[j]
            a_bs[j] += ri * si[j]
    if i1 < m:
        return
    for j in range(nc):
        pcc = 0.0
        pss = 0.0
        pcs = 0.0
        for k in range(nf):
            qc, qs = acc[k, j], acc[nf + k, j]
            pcc += qc * qc
            pss += qs * qs
            pcs += qc * qs
        m00 = acc[cc, j] - pcc
        m11 = acc[ss, j] - pss
        m01 = acc[cs, j] - pcs
        sums[SWELL_M00, j] = m00
        sums[SWELL_M11, j] = m11
        sums[SWELL_M01, j] = m01
        sums[SWELL_B0, j] = acc[bc, j]
        sums[SWELL_B1, j] = acc[bs, j]
        sums[SWELL_DET, j] = m00 * m11 - m01 * m01
        sums[SWELL_RAW_DET, j] = acc[cc, j] * acc[ss, j] - acc[cs, j] * acc[cs, j]


@njit(
    "void(float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], int64,"
    " float64, float64, float64)",
    cache=True,
)
def swell_push(
    t_s: NDArray[np.float64],
    y: NDArray[np.float64],
    C: NDArray[np.float64],  # noqa: N803 - the columns' names in the fit
    S: NDArray[np.float64],  # noqa: N803
    omega_rad_s: NDArray[np.float64],
    slot: int,
    block_t_s: float,
    block_y: float,
    origin_s: float,
) -> None:
    """A completed block into the swell detector's doubled ring (capacity ``t_s.size // 2``),
    at ``slot`` and ``slot + capacity``: its time, its roll, and each candidate's
    ``cos(w (t - origin))`` and ``sin(w (t - origin))`` (`controller.swell.SwellDetector`).

    Parameters
    ----------
    t_s, y : ndarray, shape (2 capacity,)
    C, S : ndarray, shape (2 capacity, n_candidates)
    omega_rad_s : ndarray, shape (n_candidates,)
        The candidates' angular frequencies.
    slot : int
        In ``[0, capacity)``.
    block_t_s, block_y : float
        The block's mean time (s) and roll (rad).
    origin_s : float
        The sinusoids' time origin (s).
    """
    cap = t_s.shape[0] // 2
    t_s[slot] = t_s[slot + cap] = block_t_s
    y[slot] = y[slot + cap] = block_y
    dt = block_t_s - origin_s
    for j in range(omega_rad_s.shape[0]):
        ph = omega_rad_s[j] * dt
        C[slot, j] = C[slot + cap, j] = math.cos(ph)
        S[slot, j] = S[slot + cap, j] = math.sin(ph)


@njit(
    "Tuple((int64, boolean, float64))(float64[:, ::1], float64[::1], float64, float64,"
    " float64, float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def swell_best(
    sums: NDArray[np.float64],
    periods_s: NDArray[np.float64],
    span_s: float,
    min_det_fraction: float,
    min_periods: float,
    a0: NDArray[np.float64],
    a1: NDArray[np.float64],
    reduction: NDArray[np.float64],
) -> tuple[int, bool, float]:
    """The best swell candidate of a fit's sums (`controller.swell.SwellDetector._best`):
    each candidate's pair and reduction (`controller.kernels.swell_reductions`), the largest
    reduction (the first one, as ``np.argmax``; a ``nan`` first), and whether it is a line
    inside the range (both neighbours distinct, the reductions concave there) with the
    parabola's shift of its peak in grid steps.

    Parameters
    ----------
    sums : ndarray, shape (SWELL_SUM_ROWS, n)
        The candidates' sums (`swell_candidate_sums`).
    periods_s : ndarray, shape (n,)
    span_s, min_det_fraction, min_periods : float
        As `controller.kernels.swell_reductions`.
    a0, a1, reduction : ndarray, shape (n,)
        Output (`controller.kernels.swell_reductions`).

    Returns
    -------
    k : int
        The best candidate, -1 if none is distinct.
    interior : bool
    shift : float
        The peak's shift from ``k`` (grid steps; 0 unless interior).
    """
    if not swell_reductions(
        sums[SWELL_M00], sums[SWELL_M11], sums[SWELL_M01], sums[SWELL_B0], sums[SWELL_B1],
        sums[SWELL_DET], sums[SWELL_RAW_DET], periods_s, span_s, min_det_fraction,
        min_periods, a0, a1, reduction,
    ):  # fmt: skip
        return -1, False, 0.0
    n = reduction.shape[0]
    k = 0
    for j in range(n):
        if math.isnan(reduction[j]):
            k = j
            break
        if reduction[j] > reduction[k]:
            k = j
    if not (0 < k < n - 1) or reduction[k - 1] == -math.inf or reduction[k + 1] == -math.inf:
        return k, False, 0.0  # (the neighbours distinct: only a candidate that is not has -inf)
    r_m, r_0, r_p = reduction[k - 1], reduction[k], reduction[k + 1]
    curv = r_m - 2.0 * r_0 + r_p
    if not curv < 0.0:
        return k, False, 0.0
    return k, True, 0.5 * (r_m - r_p) / curv
