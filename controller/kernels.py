"""Compiled per-tick kernels: the plan's outputs, the DAQP far workspace's check, the Kalman
filter and the swell fit (the condensed QP's vectors: `controller.plan_kernels`).

Each kernel is a pure function on preallocated arrays, written as the loops it computes, and
compiled by numba (``@njit(cache=True)``, no object mode) with an explicit signature: the
compilation happens when this module is imported (from numba's on-disk cache after the first
process; controller/README.md §5 states the cost), never in a step. Each has a numpy
reference of the same function in ``tests/controller/test_kernels.py``.

The kernels replace chains of small numpy calls (about 1.5 µs each on a 7-vector) by one call;
the sums run in the order of the loops, which is not the BLAS kernels' order, so results can
differ from numpy's in the last bits (the replay's tolerance, tests/controller/test_replay.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "all_finite",
    "kalman_filter_step",
    "kalman_filter_step_scans",
    "kalman_predict",
    "kalman_readings",
    "kalman_scan_updates",
    "kalman_update",
    "plan_outputs",
    "relaxation_holds",
    "scan_z_scores",
    "swell_reductions",
    "within_tolerance",
]


@njit(
    "boolean(float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[::1],"
    " float64[::1], float64[::1], float64[::1], float64[::1], int64)",
    cache=True,
)
def relaxation_holds(
    w: NDArray[np.float64],
    A_gap: NDArray[np.float64],  # noqa: N803 - the rows' textbook name
    A_cap: NDArray[np.float64],  # noqa: N803
    kappa: NDArray[np.float64],
    bl_gap: NDArray[np.float64],
    bu_gap: NDArray[np.float64],
    bu_env: NDArray[np.float64],
    bl_cap: NDArray[np.float64],
    bu_cap: NDArray[np.float64],
    i_sg: int,
) -> bool:
    """Whether the condensed solution ``w`` meets the gap, envelope and contact-cap rows.

    The envelope rows are not multiplied out: the row of segment ``i`` at sample ``k`` is
    ``-v_k - kappa_i h_k - se`` (`controller.qp`), the cap row ``-v_k - se`` and the gap row
    ``h_k + sg``, so it is ``cap_k - kappa_i (gap_k - sg)``: two rows' products per sample
    instead of ``2 + S``. The envelope rows' lower bounds are ``-INF`` (not checked).

    Parameters
    ----------
    w : ndarray, shape (nc,)
        The condensed variables ``[u; sg; se]``.
    A_gap, A_cap : ndarray, shape (N, nc)
        The gap and contact-cap rows.
    kappa : ndarray, shape (S + 1,)
        The envelope segments' gains (1/s), in the rows' order.
    bl_gap, bu_gap : ndarray, shape (N,)
        The gap rows' bounds.
    bu_env : ndarray, shape ((S + 1) N,)
        The envelope rows' upper bounds, segment by segment.
    bl_cap, bu_cap : ndarray, shape (N,)
        The cap rows' bounds.
    i_sg : int
        The index of ``sg`` in ``w``.
    """
    N, nc = A_gap.shape
    sg = w[i_sg]
    for k in range(N):
        g = 0.0
        c = 0.0
        for j in range(nc):
            g += A_gap[k, j] * w[j]
            c += A_cap[k, j] * w[j]
        if g < bl_gap[k] or g > bu_gap[k] or c < bl_cap[k] or c > bu_cap[k]:
            return False
        h = g - sg
        for i in range(kappa.shape[0]):
            if c - kappa[i] * h > bu_env[i * N + k]:
                return False
    return True


@njit(
    "UniTuple(float64, 2)(float64[::1], float64[:, ::1], float64[:, ::1], float64[::1],"
    " float64[::1])",
    cache=True,
)
def plan_outputs(
    x0: NDArray[np.float64],
    YxT: NDArray[np.float64],  # noqa: N803 - the map's textbook name
    YuT: NDArray[np.float64],  # noqa: N803
    du: NDArray[np.float64],
    y: NDArray[np.float64],
) -> tuple[float, float]:
    """The plan's outputs ``y = x0 @ YxT + du @ YuT`` and its first contact.

    ``y`` holds three blocks of ``N + 1`` samples (k = 0..N): the gap, the relative velocity
    and the speed reference (`controller.qp.LandingQP`'s output maps). The contact is the
    first sample ``k >= 1`` whose gap is at or below zero, interpolated linearly from ``k - 1``
    (a gap at or below zero at ``k = 0`` is no contact of the plan).

    Parameters
    ----------
    x0 : ndarray, shape (nx,)
    YxT : ndarray, shape (nx, 3 (N + 1))
        The output map of the initial state, transposed (``Yx.T``).
    YuT : ndarray, shape (N, 3 (N + 1))
        The output map of the inputs, transposed (``Yu.T``).
    du : ndarray, shape (N,)
        The planned changes of the speed reference (m/s).
    y : ndarray, shape (3 (N + 1),)
        Output.

    Returns
    -------
    k_contact : float
        Samples from ``k = 0`` to the contact (nan: no contact).
    v_contact_m_s : float
        The relative velocity there (m/s; nan without a contact).
    """
    nx, ny = YxT.shape
    for j in range(ny):
        y[j] = 0.0
    for i in range(nx):  # row by row of the transposed maps: contiguous inner loops
        for j in range(ny):
            y[j] += x0[i] * YxT[i, j]
    for i in range(du.shape[0]):
        for j in range(ny):
            y[j] += du[i] * YuT[i, j]
    n1 = ny // 3
    k = 0
    while k < n1 and not y[k] <= 0.0:
        k += 1
    if k == 0 or k == n1:
        return math.nan, math.nan
    g0, g1 = y[k - 1], y[k]
    w = g0 / (g0 - g1) if g0 > g1 else 1.0
    v0, v1 = y[n1 + k - 1], y[n1 + k]
    return k - 1 + w, v0 + w * (v1 - v0)


# ---------------------------------------------------------------------------- Kalman filter
# The ship-motion filter's time-varying path (`controller.estimator`): the covariance ``P`` is
# a full symmetric (n, n) array; each product computes its upper triangle and mirrors it, so
# ``P`` stays exactly symmetric. The sums run over the states in index order, which for the
# five-state filter's structured ``Ae`` (exact zeros outside `controller.prediction.AE_MASK`)
# are the terms, in the order, that a hand-expanded product would add: the same bits.


@njit(
    "void(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],"
    " float64, float64)",
    cache=True,
)
def kalman_predict(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    A: NDArray[np.float64],  # noqa: N803
    B: NDArray[np.float64],  # noqa: N803
    Q: NDArray[np.float64],  # noqa: N803
    speed_ref_m_s: float,
    moment_n_m: float,
) -> None:
    """One prediction in place: ``x = A x + B u``, ``P = A P A' + Q``, ``u = [r, dM]``.

    Parameters
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
        Symmetric; the result is symmetric to the bit.
    A, Q : ndarray, shape (n, n)
        Transition and process noise (``Q`` symmetric: its upper triangle is read).
    B : ndarray, shape (n, 2)
        Input map of the speed reference (m/s) and the known heeling moment (N*m).
    speed_ref_m_s, moment_n_m : float
        The inputs held over the sample.
    """
    n = x.shape[0]
    xn = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += A[i, k] * x[k]
        xn[i] = s + B[i, 0] * speed_ref_m_s + B[i, 1] * moment_n_m
    T = np.empty((n, n))  # A P
    for i in range(n):
        for k in range(n):
            s = 0.0
            for j in range(n):
                s += A[i, j] * P[j, k]
            T[i, k] = s
    for i in range(n):
        x[i] = xn[i]
        for j in range(i, n):  # (A P) A' on the upper triangle
            s = 0.0
            for k in range(n):
                s += T[i, k] * A[j, k]
            P[i, j] = s + Q[i, j]
            P[j, i] = P[i, j]


@njit(
    "int64(float64[::1], float64[:, ::1], float64[::1], float64, float64, float64, int64[::1],"
    " int64, int64, boolean[::1], float64[::1])",
    cache=True,
)
def kalman_update(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    h: NDArray[np.float64],
    nu: float,
    variance: float,
    gate2: float,
    rejected: NDArray[np.int64],
    sensor: int,
    max_rejected: int,
    seen: NDArray[np.bool_],
    p0_diag: NDArray[np.float64],
) -> int:
    """One scalar measurement ``h x`` with the innovation gate, in place (the filter's
    `_SensorGate` rules).

    Parameters
    ----------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    h : ndarray, shape (n,)
        The measurement's row.
    nu : float
        The innovation: the reading less its prediction.
    variance : float
        The reading's noise variance.
    gate2 : float
        The gate on ``nu^2 / S`` (``S = h P h' + variance``).
    rejected : ndarray of int64
        Consecutive rejections per sensor (updated); ``sensor`` indexes it.
    max_rejected : int
        Rejections in a row after which a reading is accepted as a genuine change.
    seen : ndarray of bool, shape (n,)
        The states whose covariance is reset to ``p0_diag`` (uncorrelated) on that acceptance.
    p0_diag : ndarray, shape (n,)
        The initial variances.

    Returns
    -------
    int
        0 accepted, 1 rejected as an outlier, 2 accepted after ``max_rejected`` rejections
        in a row, with the covariance of the ``seen`` states reset.
    """
    n = x.shape[0]
    ph = np.empty(n)  # P h'
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += P[i, k] * h[k]
        ph[i] = s
    S = 0.0
    for k in range(n):
        S += h[k] * ph[k]
    S += variance
    outcome = 0
    if nu * nu > gate2 * S:
        rejected[sensor] += 1
        if rejected[sensor] < max_rejected:
            return 1
        outcome = 2
    rejected[sensor] = 0
    if outcome == 2:
        for i in range(n):
            if seen[i]:
                for j in range(n):
                    P[i, j] = 0.0
                    P[j, i] = 0.0
        for i in range(n):
            if seen[i]:
                P[i, i] = p0_diag[i]
        for i in range(n):
            s = 0.0
            for k in range(n):
                s += P[i, k] * h[k]
            ph[i] = s
        S = 0.0
        for k in range(n):
            S += h[k] * ph[k]
        S += variance
    inv = 1.0 / S
    for i in range(n):  # x += K nu, P -= K (P h')' with K = P h' / S
        k_i = ph[i] * inv
        x[i] += k_i * nu
        for j in range(i, n):
            P[i, j] = P[i, j] - k_i * ph[j]
            P[j, i] = P[i, j]
    return outcome


@njit(cache=True, inline="always")
def kalman_readings(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    readings: NDArray[np.float64],
    gap_extra_m: float,
    speed_ref_m_s: float,
    moment_n_m: float,
    H: NDArray[np.float64],  # noqa: N803
    hu_r: NDArray[np.float64],
    hu_m: NDArray[np.float64],
    offset: NDArray[np.float64],
    R: NDArray[np.float64],  # noqa: N803
    gate2: float,
    rejected: NDArray[np.int64],
    max_rejected: int,
    seen: NDArray[np.bool_],
    p0_diag: NDArray[np.float64],
) -> tuple[int, int]:
    """Each finite reading's gated update (`kalman_update`) in the order position, speed, gap,
    heel, heel rate, the prediction ``H[s] x + hu_r[s] r + hu_m[s] dM + offset[s]`` (+ the
    deck's sinkage for the gap) formed against the state as the earlier readings left it: the
    update part of `kalman_filter_step` and of `controller.observer_kernels.filter_sample`
    (inlined into both by numba, ``inline="always"``, so each compiles to the loop it held
    before; the observer stage's median with it and without it, alternating runs of
    `benchmarks.step_profile` in one checkout: 13.2 and 10.8 against 16.4 and 15.1 µs, no
    cost; arguments as `kalman_filter_step`'s, ``hu_r``, ``hu_m`` the columns of its ``HU``).

    Returns
    -------
    tuple of int
        The outcome bits (as `kalman_filter_step`'s) and the mask of the readings present
        (bit ``s`` for sensor ``s``).
    """
    n = x.shape[0]
    out = 0
    mask = 0
    for s in (1, 2, 0, 3, 4):  # position, speed, gap, heel, heel rate
        value = readings[s]
        if math.isnan(value):
            continue
        mask |= 1 << s
        y = 0.0
        for k in range(n):
            y += H[s, k] * x[k]
        y += hu_r[s] * speed_ref_m_s + hu_m[s] * moment_n_m
        y += offset[s]
        if s == 0:
            y += gap_extra_m
        res = kalman_update(
            x, P, H[s], value - y, R[s], gate2, rejected, s, max_rejected, seen[s], p0_diag
        )
        if res == 1:
            out |= 1 << (2 * s)
        elif res == 2:
            out |= 1 << (2 * s + 1)
    return out, mask


@njit(
    "int64(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],"
    " int64, float64, float64, float64[::1], float64, float64[:, ::1], float64[:, ::1],"
    " float64[::1], float64[::1], float64, int64[::1], int64, boolean[:, ::1], float64[::1])",
    cache=True,
)
def kalman_filter_step(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    A: NDArray[np.float64],  # noqa: N803
    B: NDArray[np.float64],  # noqa: N803
    Q: NDArray[np.float64],  # noqa: N803
    steps: int,
    speed_ref_m_s: float,
    moment_n_m: float,
    readings: NDArray[np.float64],
    gap_extra_m: float,
    H: NDArray[np.float64],  # noqa: N803
    HU: NDArray[np.float64],  # noqa: N803
    offset: NDArray[np.float64],
    R: NDArray[np.float64],  # noqa: N803
    gate2: float,
    rejected: NDArray[np.int64],
    max_rejected: int,
    seen: NDArray[np.bool_],
    p0_diag: NDArray[np.float64],
) -> int:
    """``steps`` predictions (`kalman_predict`), then each finite reading in the order
    position, speed, gap, heel, heel rate (`kalman_update`); the outcome bits.

    Parameters
    ----------
    x, P, A, B, Q, speed_ref_m_s, moment_n_m
        As `kalman_predict`.
    steps : int
        Samples to predict (>= 0).
    readings : ndarray, shape (5,)
        Indexed by `controller.estimator.Sensor` (gap, position, speed, heel, heel rate);
        nan: absent.
    gap_extra_m : float
        The deck's sinkage under the weight on it (m), added to the gap's prediction.
    H : ndarray, shape (5, n)
        Each sensor's row as its reading arrives (with its latency).
    HU : ndarray, shape (5, 2)
        The rows' coefficients of the inputs ``[r, dM]``.
    offset : ndarray, shape (5,)
        Each reading's value at the zero state and inputs.
    R : ndarray, shape (5,)
        Noise variances.
    gate2, rejected, max_rejected, p0_diag
        As `kalman_update`.
    seen : ndarray of bool, shape (5, n)
        Per sensor, the states a genuine change resets (`kalman_update`).

    Returns
    -------
    int
        Bit ``2 s`` for sensor ``s`` rejected, ``2 s + 1`` for one accepted after repeated
        rejections (`controller.estimator.REJECTED_BIT`, `RESET_BIT`).
    """
    for _ in range(steps):
        kalman_predict(x, P, A, B, Q, speed_ref_m_s, moment_n_m)
    out, _ = kalman_readings(
        x,
        P,
        readings,
        gap_extra_m,
        speed_ref_m_s,
        moment_n_m,
        H,
        HU[:, 0],
        HU[:, 1],
        offset,
        R,
        gate2,
        rejected,
        max_rejected,
        seen,
        p0_diag,
    )
    return out


# A scan's two scalar readings of the roll (`controller.observer.ScanReading`: value, row
# (h0, h1) on the heel deviation and the roll rate, offset, variance, gate), one call for both.
_SCAN_PAIR = (
    "float64, float64, float64, float64, float64, int64,"
    " float64, float64, float64, float64, float64, int64"
)


@njit(
    "int64(float64[::1], float64[:, ::1], float64[::1], " + _SCAN_PAIR + ", float64, int64[::1],"
    " int64, boolean[::1], float64[::1])",
    cache=True,
)
def kalman_scan_updates(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    h: NDArray[np.float64],
    value0: float,
    h00: float,
    h01: float,
    offset0: float,
    variance0: float,
    gate0: int,
    value1: float,
    h10: float,
    h11: float,
    offset1: float,
    variance1: float,
    gate1: int,
    gate2: float,
    rejected: NDArray[np.int64],
    max_rejected: int,
    seen: NDArray[np.bool_],
    p0_diag: NDArray[np.float64],
) -> int:
    """Two scan readings ``offset + h0 dphi + h1 p`` in turn (`kalman_update` each, the
    second on the state the first left), in place: the filters' ``update_scan`` twice.

    Parameters
    ----------
    x, P, gate2, max_rejected, seen, p0_diag
        As `kalman_update`.
    h : ndarray, shape (n,)
        Work row: entries 0 and 1 are overwritten, the others must be 0.
    value0, h00, h01, offset0, variance0, gate0 : float, float, float, float, float, int
        The first reading: its value, its row on the heel deviation and the roll rate, its
        value at ``dphi = p = 0``, its noise variance and the index of its gate in
        ``rejected``.
    value1, h10, h11, offset1, variance1, gate1
        The second reading.
    rejected : ndarray of int64
        Consecutive rejections per gate (updated).

    Returns
    -------
    int
        The two outcomes of `kalman_update`, ``outcome0 + 4 * outcome1``.
    """
    nu = value0 - (offset0 + h00 * x[0] + h01 * x[1])
    h[0] = h00
    h[1] = h01
    out0 = kalman_update(
        x, P, h, nu, variance0, gate2, rejected, gate0, max_rejected, seen, p0_diag
    )
    nu = value1 - (offset1 + h10 * x[0] + h11 * x[1])
    h[0] = h10
    h[1] = h11
    out1 = kalman_update(
        x, P, h, nu, variance1, gate2, rejected, gate1, max_rejected, seen, p0_diag
    )
    return out0 + 4 * out1


@njit(
    "UniTuple(float64, 3)(float64[::1], float64[:, ::1], " + _SCAN_PAIR + ", boolean)",
    cache=True,
)
def scan_z_scores(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    value0: float,
    h00: float,
    h01: float,
    offset0: float,
    variance0: float,
    gate0: int,
    value1: float,
    h10: float,
    h11: float,
    offset1: float,
    variance1: float,
    gate1: int,
    quadratic_form: bool,
) -> tuple[float, float, float]:
    """The normalised innovations ``nu / sqrt(S)`` of two scan readings (as
    `kalman_scan_updates` takes them) against the filter, which is left unchanged.

    ``nu = value - (offset + h0 x0 + h1 x1)``; ``S = h0 (P h')_0 + h1 (P h')_1 + variance``, or
    with ``quadratic_form`` ``h0^2 P00 + 2 h0 h1 P01 + h1^2 P11 + variance`` (the two filters'
    ``scan_innovation``, in their orders of operations).

    Returns
    -------
    z_gate0, z_gate1 : float
        The score of the reading of gate 0 and of gate 1 (``nan`` where ``S <= 0`` or no
        reading has that gate; the later reading's where both have it).
    worst : float
        The largest finite ``|z|`` of the two (0 if neither is).
    """
    z = (math.nan, math.nan)
    worst = 0.0
    p00, p01, p10, p11 = P[0, 0], P[0, 1], P[1, 0], P[1, 1]
    for k in range(2):
        if k == 0:
            value, h0, h1, offset, variance, gate = value0, h00, h01, offset0, variance0, gate0
        else:
            value, h0, h1, offset, variance, gate = value1, h10, h11, offset1, variance1, gate1
        nu = value - (offset + h0 * x[0] + h1 * x[1])
        if quadratic_form:
            S = h0 * h0 * p00 + 2.0 * h0 * h1 * p01 + h1 * h1 * p11 + variance
        else:
            S = h0 * (p00 * h0 + p01 * h1) + h1 * (p10 * h0 + p11 * h1) + variance
        if S > 0.0:
            zk = nu / math.sqrt(S)
            z = (zk, z[1]) if gate == 0 else (z[0], zk)
            if abs(zk) > worst:
                worst = abs(zk)
    return z[0], z[1], worst


@njit(
    "UniTuple(int64, 2)(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],"
    " float64[:, ::1], int64, float64, float64, float64[::1], float64, float64, float64,"
    " float64, float64, float64, float64[:, ::1],"
    " float64[:, ::1], float64[::1], float64[::1], float64, int64[::1], int64,"
    " boolean[:, ::1], float64[::1], float64[::1], " + _SCAN_PAIR + ", int64[::1], boolean[::1])",
    cache=True,
)
def kalman_filter_step_scans(
    x: NDArray[np.float64],
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    A: NDArray[np.float64],  # noqa: N803
    B: NDArray[np.float64],  # noqa: N803
    Q: NDArray[np.float64],  # noqa: N803
    steps: int,
    speed_ref_m_s: float,
    moment_n_m: float,
    readings: NDArray[np.float64],
    gap_m: float,
    position_m: float,
    speed_m_s: float,
    heel_rad: float,
    heel_rate_rad_s: float,
    gap_extra_m: float,
    H: NDArray[np.float64],  # noqa: N803
    HU: NDArray[np.float64],  # noqa: N803
    offset: NDArray[np.float64],
    R: NDArray[np.float64],  # noqa: N803
    gate2: float,
    rejected: NDArray[np.int64],
    max_rejected: int,
    seen: NDArray[np.bool_],
    p0_diag: NDArray[np.float64],
    h: NDArray[np.float64],
    value0: float,
    h00: float,
    h01: float,
    offset0: float,
    variance0: float,
    gate0: int,
    value1: float,
    h10: float,
    h11: float,
    offset1: float,
    variance1: float,
    gate1: int,
    scan_rejected: NDArray[np.int64],
    scan_seen: NDArray[np.bool_],
) -> tuple[int, int]:
    """`kalman_filter_step` of the readings ``gap_m`` ... ``heel_rate_rad_s`` (``nan``: absent;
    written into the buffer ``readings`` in `controller.estimator.Sensor`'s order), then a
    scan's two readings (`kalman_scan_updates`, with the same ``gate2`` and ``max_rejected``,
    the scan's own rejection counts ``scan_rejected`` and the states ``scan_seen`` its genuine
    change resets): both outcomes, in one call."""
    readings[0] = gap_m
    readings[1] = position_m
    readings[2] = speed_m_s
    readings[3] = heel_rad
    readings[4] = heel_rate_rad_s
    out = kalman_filter_step(
        x, P, A, B, Q, steps, speed_ref_m_s, moment_n_m, readings, gap_extra_m, H, HU,
        offset, R, gate2, rejected, max_rejected, seen, p0_diag,
    )  # fmt: skip
    scans = kalman_scan_updates(
        x, P, h,
        value0, h00, h01, offset0, variance0, gate0,
        value1, h10, h11, offset1, variance1, gate1,
        gate2, scan_rejected, max_rejected, scan_seen, p0_diag,
    )  # fmt: skip
    return out, scans


@njit("boolean(float64[:, ::1], float64[:, ::1], float64[:, ::1])", cache=True, inline="always")
def within_tolerance(
    P: NDArray[np.float64],  # noqa: N803 - textbook name
    P_ref: NDArray[np.float64],  # noqa: N803
    tol: NDArray[np.float64],
) -> bool:
    """Whether every entry of the upper triangle of ``P`` is within ``tol`` of ``P_ref``'s."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i, n):
            if abs(P[i, j] - P_ref[i, j]) > tol[i, j]:
                return False
    return True


@njit("boolean(float64[::1], float64[:, ::1])", cache=True, inline="always")
def all_finite(x: NDArray[np.float64], P: NDArray[np.float64]) -> bool:  # noqa: N803
    """Whether every entry of ``x`` and ``P`` is finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
        for j in range(P.shape[1]):
            if not math.isfinite(P[i, j]):
                return False
    return True


@njit(
    "boolean(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64[::1], float64, float64, float64, float64[::1], float64[::1],"
    " float64[::1])",
    cache=True,
)
def swell_reductions(
    m00: NDArray[np.float64],
    m11: NDArray[np.float64],
    m01: NDArray[np.float64],
    b0: NDArray[np.float64],
    b1: NDArray[np.float64],
    det: NDArray[np.float64],
    raw_det: NDArray[np.float64],
    periods_s: NDArray[np.float64],
    span_s: float,
    min_det_fraction: float,
    min_periods: float,
    a0: NDArray[np.float64],
    a1: NDArray[np.float64],
    reduction: NDArray[np.float64],
) -> bool:
    """Each swell candidate's least-squares pair and the residual's reduction by it
    (`controller.swell.SwellDetector`'s fit), element by element in numpy's order of
    operations (each element is one IEEE operation chain, so the results are numpy's to the
    bit).

    A candidate is distinct if ``det > min_det_fraction * raw_det`` and the window spans
    ``min_periods`` of its periods; ``[a0, a1]`` solves its projected 2 x 2 Gram system
    ``[[m00, m01], [m01, m11]] a = [b0, b1]`` and its reduction is ``a0 b0 + a1 b1`` (``-inf``
    where not distinct; ``a0, a1`` there are those of a determinant 1).

    Parameters
    ----------
    m00, m11, m01, b0, b1, det, raw_det : ndarray, shape (n,)
        The projected Gram matrices, the correlations with the residual and the Gram
        determinants with and without the projection.
    periods_s : ndarray, shape (n,)
        The candidates' periods (s).
    span_s : float
        The window's span (s).
    min_det_fraction, min_periods : float
        The distinctness thresholds.
    a0, a1, reduction : ndarray, shape (n,)
        Output.

    Returns
    -------
    bool
        Whether any candidate is distinct (if none, the outputs are not written).
    """
    n = m00.shape[0]
    any_distinct = False
    for j in range(n):
        if det[j] > min_det_fraction * raw_det[j] and span_s >= min_periods * periods_s[j]:
            any_distinct = True
            break
    if not any_distinct:
        return False
    for j in range(n):
        distinct = det[j] > min_det_fraction * raw_det[j] and span_s >= min_periods * periods_s[j]
        safe = det[j] if distinct else 1.0
        a0[j] = (m11[j] * b0[j] - m01[j] * b1[j]) / safe
        a1[j] = (m00[j] * b1[j] - m01[j] * b0[j]) / safe
        reduction[j] = a0[j] * b0[j] + a1[j] * b1[j] if distinct else -math.inf
    return True
