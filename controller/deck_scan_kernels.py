"""Compiled deck-scan fit: the profile lookup, the robust and the final Gauss-Newton loops and the
covariance of `controller.deck_scan.fit_scan`, in one call; and the scan's per-point checks.

`scan_fit` is `fit_scan`'s arithmetic (the module docstring of `controller.deck_scan` states the
method) as the loops it computes, on work arrays allocated once per call; `fit_scan` turns its
outcome into a `ScanFit`. Compiled by numba (``@njit(cache=True)``, explicit signatures, no
object mode) when this module is imported (with `controller`; from numba's on-disk cache after
the first process), never in a step. Its numpy reference is in
``tests/controller/test_deck_scan_kernels.py``, which holds the two to the same qualities,
inliers and iteration counts on the simulator's scans. The element-wise operations follow
numpy's order of operations, and the MAD's order statistic (Hoare's selection, `_select`) is the
element ``np.partition`` picks; the five sums of each Gauss-Newton step run in the order of the
points, not the BLAS kernels' order, so the pose and its covariance can differ from numpy's in
the last bits (at most 2.6e-13 relative on those scans; the test allows 1e-12).

The tuning constants of the fit live here (and are exported by `controller.deck_scan`), so that
numba's cache, keyed on this file, is rebuilt when one changes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

__all__ = [
    "FINAL_ITERATIONS",
    "FINAL_TOLERANCE",
    "FIT_CONVERGED",
    "FIT_FEW_POINTS",
    "FIT_NOT_CONVERGED",
    "MAD_TO_STD",
    "QUALITY_FEW_POINTS",
    "QUALITY_FROZEN",
    "QUALITY_NOT_CONVERGED",
    "QUALITY_OK",
    "QUALITY_POOR_FIT",
    "ROBUST_TOLERANCE",
    "TUKEY_C",
    "mask_scan",
    "masked_scan",
    "same_points",
    "scan_fit",
    "scan_fit_quality",
]

#: Tukey's biweight tuning constant (95 % efficiency under Gaussian noise).
TUKEY_C = 4.685
#: MAD to standard deviation under Gaussian noise.
MAD_TO_STD = 1.4826
#: The robust iterations stop when the step is below this fraction of the pose's standard
#: deviation in heel and in heave.
ROBUST_TOLERANCE = 0.01
#: The final least squares stop below this fraction (from 0.01, one Gauss-Newton step of the
#: nearly linear problem takes the error to about 1e-4 of it).
FINAL_TOLERANCE = 1e-4
#: Most Gauss-Newton iterations of the final least squares.
FINAL_ITERATIONS = 4

#: `scan_fit`'s outcomes: a pose from converged robust iterations, a pose from robust
#: iterations that did not converge within ``max_iterations``, no pose (too few returns,
#: references or inliers, or a singular step).
FIT_CONVERGED, FIT_NOT_CONVERGED, FIT_FEW_POINTS = 0, 1, 2
#: `scan_fit_quality`'s grades, the values of `controller.deck_scan.ScanQuality`.
QUALITY_OK, QUALITY_NOT_CONVERGED, QUALITY_POOR_FIT, QUALITY_FROZEN, QUALITY_FEW_POINTS = range(5)

_F1 = types.Array(types.float64, 1, "C", readonly=True)  # inputs: read-only arrays accepted
_F2 = types.Array(types.float64, 2, "C", readonly=True)


@njit(types.intp(_F1, types.float64), cache=True)
def _right_index(y_m: NDArray[np.float64], q_m: float) -> int:
    """``np.searchsorted(y_m, q_m, "right")`` on increasing ``y_m`` (``nan`` sorts last)."""
    n = y_m.shape[0]
    if math.isnan(q_m):
        return n
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if y_m[mid] <= q_m:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(
    types.intp(
        _F1, _F1, types.intp, _F1, _F2, types.float64, types.float64, types.float64,
        types.float64, types.float64, types.float64[::1], types.float64[::1],
        types.float64[::1], types.float64[::1], types.boolean[::1],
    ),
    cache=True,
)  # fmt: skip
def _residuals(
    y_m: NDArray[np.float64],
    z_m: NDArray[np.float64],
    m: int,
    bins_y_m: NDArray[np.float64],
    table: NDArray[np.float64],
    pivot_y_m: float,
    pivot_z_m: float,
    heel_rad: float,
    heave_m: float,
    noise_var_m2: float,
    r: NDArray[np.float64],
    j_heel: NDArray[np.float64],
    j_heave: NDArray[np.float64],
    var: NDArray[np.float64],
    ok: NDArray[np.bool_],
) -> int:
    """At the pose: each of the first ``m`` points' residual ``q_z - f(q_y)``, its Jacobian
    entries (heel, heave), its variance and whether it has a reference; how many have one.

    The point is mapped into ship axes about the pivot (`controller.deck_scan.to_ship_axes`)
    and looked up in the profile's table (`DeckProfile`: per segment its start, height, slope,
    variance, the variance's slope and 1.0 if a reference), in numpy's order of operations.
    """
    c, s = math.cos(heel_rad), math.sin(heel_rad)
    z_pivot = pivot_z_m - heave_m
    n_ok = 0
    for i in range(m):
        dy = y_m[i] - pivot_y_m
        dz = z_m[i] - z_pivot
        qy = c * dy + s * dz
        qz = -s * dy + c * dz
        k = _right_index(bins_y_m, qy)
        d = qy - table[0, k]
        slope = table[2, k]
        r[i] = qz - (table[1, k] + d * slope)
        j_heel[i] = -qy - slope * qz  # dq/dheel = (q_z, -q_y), dr = dq_z - f' dq_y
        j_heave[i] = c - slope * s  # dq/dheave = (sin, cos)
        var[i] = (table[3, k] + d * table[4, k]) + noise_var_m2
        ok[i] = table[5, k] > 0.0
        if ok[i]:
            n_ok += 1
    return n_ok


@njit(types.float64(types.float64[::1], types.intp, types.intp), cache=True)
def _select(a: NDArray[np.float64], n: int, k: int) -> float:
    """The ``k``-th smallest of the first ``n`` entries of ``a`` (0-based; ``a`` reordered):
    Hoare's selection, partitioning about the middle element of the range left."""
    lo, hi = 0, n - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        # now a[lo..j] <= pivot <= a[i..hi], and a[j+1..i-1] == pivot
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@njit(
    types.boolean(
        types.float64[::1], types.float64[::1], types.float64[::1], types.float64[::1],
        types.intp, types.float64[::1],
    ),
    cache=True,
)  # fmt: skip
def _gauss_newton_step(
    r: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    w: NDArray[np.float64],
    m: int,
    out: NDArray[np.float64],
) -> bool:
    """The weighted Gauss-Newton step of the first ``m`` residuals ``r`` with Jacobian columns
    ``a`` (heel) and ``b`` (heave) and weights ``w``, and ``(J' W J)^-1``: ``out`` = step in
    heel, in heave, then the inverse's entries 00, 01, 11. False (``out`` unwritten) if
    ``J' W J`` is singular to 1e-12 of ``saa sbb``, or not finite."""
    saa = 0.0
    sab = 0.0
    sbb = 0.0
    ga = 0.0
    gb = 0.0
    for i in range(m):  # every point, zero weights too (as numpy's products: nan stays nan)
        aw = a[i] * w[i]
        bw = b[i] * w[i]
        saa += aw * a[i]
        sab += aw * b[i]
        sbb += bw * b[i]
        ga += aw * r[i]
        gb += bw * r[i]
    det = saa * sbb - sab * sab
    if not det > 1e-12 * max(saa * sbb, 1e-300):
        return False
    i00, i01, i11 = sbb / det, -sab / det, saa / det
    out[0] = -(i00 * ga + i01 * gb)
    out[1] = -(i01 * ga + i11 * gb)
    out[2] = i00
    out[3] = i01
    out[4] = i11
    return True


#: `scan_fit`'s result: outcome, robust iterations, finite returns, returns with a reference
#: (at the last evaluation), inliers; heel (rad), heave (m), robust scale, inliers' RMS (m).
_FIT_RESULT = types.Tuple((types.intp,) * 5 + (types.float64,) * 4)


@njit(
    _FIT_RESULT(
        _F1, _F1, _F2, types.float64, types.float64, types.float64, types.float64,
        types.float64, types.float64, types.intp, types.intp, types.float64[:, ::1],
        types.boolean[::1],
    ),
    cache=True,
)  # fmt: skip
def scan_fit(
    y_m: NDArray[np.float64],
    z_m: NDArray[np.float64],
    table: NDArray[np.float64],
    pivot_y_m: float,
    pivot_z_m: float,
    heel_rad: float,
    heave_m: float,
    noise_var_m2: float,
    gate_sigma: float,
    min_points: int,
    max_iterations: int,
    covariance: NDArray[np.float64],
    inliers: NDArray[np.bool_],
) -> tuple[int, int, int, int, int, float, float, float, float]:
    """One scan's fit (`controller.deck_scan.fit_scan`'s steps 1 and 2).

    Parameters
    ----------
    y_m, z_m : ndarray, shape (n,)
        The scan's points in the crane's frame (m), ``nan`` where a ray returned nothing.
    table : ndarray, shape (6, nb + 1)
        The profile's segments (`DeckProfile`'s lookup table; ``table[0, 1:]`` are its bins'
        centres, increasing).
    pivot_y_m, pivot_z_m : float
        The profile's pivot (m).
    heel_rad, heave_m : float
        The starting pose (finite).
    noise_var_m2 : float
        The range noise's variance (m^2).
    gate_sigma : float
        The inlier gate in standard deviations (times the robust scale).
    min_points : int
        Fewest returns, references and inliers for a pose.
    max_iterations : int
        Robust iterations at most (>= 1).
    covariance : ndarray, shape (2, 2)
        Output with a pose: ``(J' V^-1 J)^-1`` of the inliers.
    inliers : ndarray of bool, shape (n,)
        Output: the points kept by the gate (all False without a pose).

    Returns
    -------
    outcome : int
        `FIT_CONVERGED`, `FIT_NOT_CONVERGED` or `FIT_FEW_POINTS`.
    iterations, n_points, n_reference, n_inliers : int
        The robust iterations done, the finite returns, those with a reference at the last
        evaluation, the inliers.
    heel_rad, heave_m : float
        The pose (``nan`` without one).
    scale : float
        The robust scale (``nan`` before the first iteration, ``inf`` in it).
    rms_m : float
        The inliers' RMS residual (``nan`` without a pose).
    """
    nan = math.nan
    n = y_m.shape[0]
    for i in range(n):
        inliers[i] = False
    bins_y = table[0, 1:]
    yf = np.empty(n)  # the finite returns, in order
    zf = np.empty(n)
    index = np.empty(n, dtype=np.intp)  # their places in the scan
    m = 0
    for i in range(n):
        if math.isfinite(y_m[i]) and math.isfinite(z_m[i]):
            yf[m] = y_m[i]
            zf[m] = z_m[i]
            index[m] = i
            m += 1
    if m < min_points:
        return FIT_FEW_POINTS, 0, m, 0, 0, nan, nan, nan, nan
    r = np.empty(m)
    ja = np.empty(m)
    jb = np.empty(m)
    var = np.empty(m)
    ok = np.empty(m, dtype=np.bool_)
    rn = np.empty(m)  # normalised |residual|
    w = np.empty(m)
    rn_ok = np.empty(m)  # those with a reference, for their median
    inl = np.zeros(m, dtype=np.bool_)  # the gate's inliers
    step = np.empty(5)
    heel, heave = heel_rad, heave_m
    scale = math.inf
    converged = False
    it = 0
    n_ok = 0
    # 1. robust: Tukey's biweight on the normalised residuals, MAD scale; converged when the
    #    step is below ROBUST_TOLERANCE of the pose's standard deviation
    for it in range(1, max_iterations + 1):
        n_ok = _residuals(
            yf, zf, m, bins_y, table, pivot_y_m, pivot_z_m, heel, heave, noise_var_m2,
            r, ja, jb, var, ok,
        )  # fmt: skip
        if n_ok < min_points:
            return FIT_FEW_POINTS, it, m, n_ok, 0, nan, nan, scale, nan
        k = 0
        for i in range(m):
            rn[i] = abs(r[i]) / math.sqrt(var[i])
            if ok[i]:
                rn_ok[k] = rn[i]
                k += 1
        # the MAD: the (n_ok // 2)-th smallest, the element np.partition picks
        scale = max(1.0, MAD_TO_STD * _select(rn_ok, n_ok, n_ok // 2))
        c = TUKEY_C * scale
        for i in range(m):
            u = rn[i] / c
            u2 = u * u
            if ok[i] and u2 < 1.0:
                v = 1.0 - u2
                w[i] = v * v / var[i]
            else:
                w[i] = 0.0
        if not _gauss_newton_step(r, ja, jb, w, m, step):
            return FIT_FEW_POINTS, it, m, n_ok, 0, nan, nan, scale, nan
        heel += step[0]
        heave += step[1]
        if step[0] ** 2 < ROBUST_TOLERANCE**2 * step[2] and (
            step[1] ** 2 < ROBUST_TOLERANCE**2 * step[4]
        ):
            converged = True
            break
    # 2. gate, then weighted least squares on the inliers (Gauss-Newton to FINAL_TOLERANCE of
    #    the standard deviation, at most FINAL_ITERATIONS)
    gate2 = (gate_sigma * scale) ** 2
    n_inl = 0
    for _ in range(FINAL_ITERATIONS):
        n_ok = _residuals(
            yf, zf, m, bins_y, table, pivot_y_m, pivot_z_m, heel, heave, noise_var_m2,
            r, ja, jb, var, ok,
        )  # fmt: skip
        n_inl = 0
        for i in range(m):
            inl[i] = ok[i] and r[i] * r[i] <= gate2 * var[i]
            if inl[i]:
                w[i] = 1.0 / var[i]
                n_inl += 1
            else:
                w[i] = 0.0
        if n_inl < min_points or not _gauss_newton_step(r, ja, jb, w, m, step):
            return FIT_FEW_POINTS, it, m, n_ok, 0, nan, nan, scale, nan
        heel += step[0]
        heave += step[1]
        if step[0] ** 2 < FINAL_TOLERANCE**2 * step[2] and (
            step[1] ** 2 < FINAL_TOLERANCE**2 * step[4]
        ):
            break
    covariance[0, 0] = step[2]
    covariance[0, 1] = step[3]
    covariance[1, 0] = step[3]
    covariance[1, 1] = step[4]
    ss = 0.0
    for i in range(m):  # (the last gate's inliers, at the pose before its step)
        if inl[i]:
            inliers[index[i]] = True
            ss += r[i] * r[i]
    outcome = FIT_CONVERGED if converged else FIT_NOT_CONVERGED
    return outcome, it, m, n_ok, n_inl, heel, heave, scale, math.sqrt(ss / n_inl)


@njit(types.boolean(_F1, _F1, _F1, _F1), cache=True)
def same_points(
    y_m: NDArray[np.float64],
    z_m: NDArray[np.float64],
    previous_y_m: NDArray[np.float64],
    previous_z_m: NDArray[np.float64],
) -> bool:
    """Whether a scan's points are those of the previous scan, ``nan`` equal to ``nan``
    (``np.array_equal(..., equal_nan=True)`` on both coordinates)."""
    n = y_m.shape[0]
    if previous_y_m.shape[0] != n or previous_z_m.shape[0] != n or z_m.shape[0] != n:
        return False
    for i in range(n):
        a, b = y_m[i], previous_y_m[i]
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            return False
        a, b = z_m[i], previous_z_m[i]
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            return False
    return True


#: `scan_fit_quality`'s result: grade, robust iterations, finite returns, inliers; heel (rad),
#: heave (m), robust scale, inliers' RMS (m), the covariance's entries 00, 01, 11.
_QUALITY_RESULT = types.Tuple((types.intp,) * 4 + (types.float64,) * 7)


@njit(
    _QUALITY_RESULT(
        _F1, _F1, _F1, _F1, _F2, types.float64, types.float64, types.float64, types.float64,
        types.float64, types.float64, types.intp, types.intp, types.float64, types.float64,
        types.float64[:, ::1], types.boolean[::1],
    ),
    cache=True,
)  # fmt: skip
def scan_fit_quality(
    y_m: NDArray[np.float64],
    z_m: NDArray[np.float64],
    previous_y_m: NDArray[np.float64],
    previous_z_m: NDArray[np.float64],
    table: NDArray[np.float64],
    pivot_y_m: float,
    pivot_z_m: float,
    heel_rad: float,
    heave_m: float,
    noise_var_m2: float,
    gate_sigma: float,
    min_points: int,
    max_iterations: int,
    min_inlier_fraction: float,
    max_residual_scale: float,
    covariance: NDArray[np.float64],
    inliers: NDArray[np.bool_],
) -> tuple[int, int, int, int, float, float, float, float, float, float, float]:
    """One scan's fit (`scan_fit`) and its grade (`controller.deck_scan.fit_scan`'s rules):
    `QUALITY_FEW_POINTS` without a pose, else `QUALITY_FROZEN` if the points are those of the
    previous scan (`same_points`), else `QUALITY_POOR_FIT` with fewer inliers than
    ``min_inlier_fraction`` of the returns with a reference or a robust scale above
    ``max_residual_scale``, else `QUALITY_NOT_CONVERGED` or `QUALITY_OK`.

    Parameters
    ----------
    y_m, z_m, table, pivot_y_m, pivot_z_m, heel_rad, heave_m, noise_var_m2, gate_sigma,
    min_points, max_iterations, covariance, inliers
        As `scan_fit` (``covariance`` written with a pose).
    previous_y_m, previous_z_m : ndarray, shape (n_prev,)
        The previous scan's points (empty if none).
    min_inlier_fraction, max_residual_scale : float
        The grade's thresholds (`controller.deck_scan.DeckScanFitConfig`).

    Returns
    -------
    quality, iterations, n_points, n_inliers : int
        The grade, the robust iterations, the finite returns, the inliers (0 without a pose).
    heel_rad, heave_m, scale, rms_m : float
        As `scan_fit`'s.
    c00, c01, c11 : float
        The pose's covariance (``inf`` without a pose).
    """
    outcome, iterations, n_points, n_ok, n_inl, heel, heave, scale, rms = scan_fit(
        y_m, z_m, table, pivot_y_m, pivot_z_m, heel_rad, heave_m, noise_var_m2, gate_sigma,
        min_points, max_iterations, covariance, inliers,
    )  # fmt: skip
    if outcome == FIT_FEW_POINTS:
        inf = math.inf
        return QUALITY_FEW_POINTS, iterations, n_points, 0, heel, heave, scale, rms, inf, inf, inf
    quality = QUALITY_NOT_CONVERGED if outcome == FIT_NOT_CONVERGED else QUALITY_OK
    # (the fraction of the points with a reference: those on an edge or outside the profile
    # say nothing about the fit)
    if n_inl < min_inlier_fraction * n_ok or scale > max_residual_scale:
        quality = QUALITY_POOR_FIT
    if previous_y_m.shape[0] > 0 and same_points(y_m, z_m, previous_y_m, previous_z_m):
        quality = QUALITY_FROZEN
    c00, c01, c11 = covariance[0, 0], covariance[0, 1], covariance[1, 1]
    return quality, iterations, n_points, n_inl, heel, heave, scale, rms, c00, c01, c11


@njit(types.void(types.float64[::1], types.float64[::1], types.float64), cache=True)
def mask_scan(y_m: NDArray[np.float64], z_m: NDArray[np.float64], max_abs_m: float) -> None:
    """In place: both coordinates of a point ``nan`` where either is not within ``max_abs_m``
    (``nan``, infinite, far; `controller.measurement`'s check of a scan)."""
    for i in range(y_m.shape[0]):
        if not (abs(y_m[i]) <= max_abs_m and abs(z_m[i]) <= max_abs_m):
            y_m[i] = math.nan
            z_m[i] = math.nan


@njit(types.UniTuple(types.float64[::1], 2)(_F1, _F1, types.float64), cache=True)
def masked_scan(
    y_m: NDArray[np.float64], z_m: NDArray[np.float64], max_abs_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Copies of a scan's coordinates, masked as `mask_scan` does (over the points both
    have; two arrays of different lengths are copied as they are beyond that)."""
    y = y_m.copy()
    z = z_m.copy()
    for i in range(min(y.shape[0], z.shape[0])):
        if not (abs(y[i]) <= max_abs_m and abs(z[i]) <= max_abs_m):
            y[i] = math.nan
            z[i] = math.nan
    return y, z
