"""The deck scanner's rigid-body fit: heel and heave from one scan against a learnt profile.

A 2D scanner fixed to the crane scans the transverse plane of the crane's bay and returns points
``(y, z)`` in the crane's frame (``y`` across the ship, to port; ``z`` up from the gantry's
base) on the tops of the hatch covers and stacks. The ship moves them as one rigid body. With
the sign convention of `ship_model` (heel positive lifting the port side) and heave as in the
simulator's plant (``heave_m``: parallel sinkage, positive deeper), a point fixed in the ship at
``q`` (ship axes, relative to the *pivot*: her centreline at her waterline) is seen at::

    p = (pivot_y_m, pivot_z_m - heave_m) + R(heel_rad) @ q,   R(a) = [[cos a, -sin a],
                                                                      [sin a,  cos a]]

so a deck point's height is ``pivot_z_m - heave_m + q_z*cos(heel) + q_y*sin(heel)``, the deck
elevation of `ship_model.Ship.deck_elevation_m` with ``pivot_z_m`` the water level.

`learn_profile` turns reference scans into a `DeckProfile`: the profile ``q_z = f(q_y)`` in
ship axes, as bin means over ``q_y`` (bins of ``profile_bin_m``) joined by straight segments;
a segment across a step (a stack's side: neighbouring bins more than ``edge_jump_m`` apart, or
a bin whose points spread more than that) is an *edge* and gives no reference. The first scan's
pose is given (the ship's static heel, or 0 for a fit relative to the reference); each further
reference scan is fitted to the profile so far and its inliers pooled, so that the profile's own
noise averages down.

`fit_scan` fits ``(heel_rad, heave_m)`` to one scan by Gauss-Newton on the vertical residuals
``r_i = q_z,i - f(q_y,i)`` (``q_i`` the point mapped into ship axes at the candidate pose):

1. iteratively reweighted least squares with Tukey's biweight on the residuals normalised by
   their standard deviation, the scale the larger of 1 and the normalised residuals' MAD
   (x1.4826): returns off the profile (the container and the spreader hanging in the scan
   plane, spurious returns, a stack that changed) get weight 0;
2. residual gating: the inliers are the points within ``gate_sigma`` standard deviations (times
   the scale); weighted least squares on them gives the pose and its covariance
   ``(J' V^-1 J)^-1``, ``V`` the points' variances: the range noise ``range_noise_std_m``
   squared (vertical: conservative by ``1/cos`` of the ray's angle from the vertical, under 7 %
   within +-20 deg) plus the profile's own variance where the point falls.

Rates are not differentiated here: the pose, its covariance and the scan's time stamp are what a
filter on the roll model takes. Points far from every reference (outside the profile or on an
edge) are left out, not counted as outliers. A sway of the ship (not modelled) moves points
along the flat tops, which changes no residual; near the stacks' sides it is gated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar

import numpy as np

from ship_model.ranges import RangeTable, check_fields, interval

__all__ = [
    "DeckProfile",
    "DeckScanFitConfig",
    "ScanFit",
    "ScanQuality",
    "fit_scan",
    "learn_profile",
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


class ScanQuality(IntEnum):
    """How far a fit can be trusted; higher is worse (a fit reports the worst that applies)."""

    #: Converged on enough inliers with residuals as the noise predicts.
    OK = 0
    #: The robust iterations did not converge within ``max_iterations``.
    NOT_CONVERGED = 1
    #: Fewer inliers than ``min_inlier_fraction`` of the returns with a reference (inside the
    #: profile, off its edges), or residuals beyond ``max_residual_scale`` times the noise: the
    #: profile or the scanner changed.
    POOR_FIT = 2
    #: The scan's points are bit for bit those of the previous scan: a frozen scanner (noise
    #: makes two real scans differ).
    FROZEN = 3
    #: Fewer than ``min_points`` returns, or inliers: no pose (``nan``).
    FEW_POINTS = 4


@dataclass(frozen=True)
class DeckScanFitConfig:
    """Settings of the profile and the fit (see the module docstring).

    Parameters
    ----------
    range_noise_std_m : float
        The scanner's range noise (m), in (0, 1].
    gate_sigma : float
        Inlier gate in standard deviations (times the robust scale), in [2, 10].
    min_points : int
        Fewest inliers for a pose, in [3, 1000].
    min_inlier_fraction : float
        Fewer inliers than this fraction of the returns with a reference:
        `ScanQuality.POOR_FIT`, in [0, 1].
    max_residual_scale : float
        A robust residual scale (in standard deviations) above this: `ScanQuality.POOR_FIT`,
        in [1, 100].
    max_iterations : int
        Robust (reweighted) iterations at most, in [1, 100].
    profile_bin_m : float
        Width of the profile's bins across the ship (m), in (0, 5].
    edge_jump_m : float
        Height step between neighbouring bins (or spread inside one) that makes an edge (m),
        in (0, 10].
    max_segment_m : float
        Longest segment between neighbouring bins that is interpolated (m), in (0, 20].
    """

    range_noise_std_m: float = 0.007
    gate_sigma: float = 4.0
    min_points: int = 6
    min_inlier_fraction: float = 0.5
    max_residual_scale: float = 3.0
    max_iterations: int = 20
    profile_bin_m: float = 0.2
    edge_jump_m: float = 0.25
    max_segment_m: float = 2.0

    _RANGES: ClassVar[RangeTable] = {
        "range_noise_std_m": interval("(0, 1]", "m"),
        "gate_sigma": interval("[2, 10]"),
        "min_points": interval("[3, 1000]"),
        "min_inlier_fraction": interval("[0, 1]"),
        "max_residual_scale": interval("[1, 100]"),
        "max_iterations": interval("[1, 100]"),
        "profile_bin_m": interval("(0, 5]", "m"),
        "edge_jump_m": interval("(0, 10]", "m"),
        "max_segment_m": interval("(0, 20]", "m"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "deck_scan", self._RANGES)


@dataclass(frozen=True, eq=False)
class DeckProfile:
    """The reference profile in ship axes relative to the pivot (build with `learn_profile`).

    Parameters
    ----------
    y_m, z_m : ndarray, shape (n,)
        Bin centres ``q_y`` (increasing) and mean heights ``q_z`` (m).
    var_m2 : ndarray, shape (n,)
        Variance of each bin's mean height (m^2).
    segment_ok : ndarray of bool, shape (n - 1,)
        Whether the segment from bin ``j`` to ``j + 1`` is a reference (False: an edge).
    pivot_y_m, pivot_z_m : float
        The pivot (the ship's centreline at her waterline) in the crane's frame at zero heave.
    """

    y_m: np.ndarray
    z_m: np.ndarray
    var_m2: np.ndarray
    segment_ok: np.ndarray
    pivot_y_m: float
    pivot_z_m: float
    #: Per segment, with a segment of no reference before the first bin and after the last:
    #: rows start ``q_y``, height there, slope, variance there, its slope, 1.0 if a reference.
    _table: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        y, z, v, ok = self.y_m, self.z_m, self.var_m2, self.segment_ok
        dy = np.diff(y)
        dy = np.where(dy > 0, dy, 1.0)
        table = np.zeros((6, y.size + 1))
        table[0, 1:] = y
        table[1, 1:] = z
        table[3, 1:] = v
        table[2, 1:-1] = np.where(ok, np.diff(z) / dy, 0.0)
        table[4, 1:-1] = np.where(ok, np.diff(v) / dy, 0.0)
        table[5, 1:-1] = ok
        for a in (y, z, v, ok, table):
            a.setflags(write=False)
        object.__setattr__(self, "_table", table)

    @property
    def n_segments_ok(self) -> int:
        return int(np.count_nonzero(self.segment_ok))

    def lookup(self, q_y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The profile at ``q_y_m``: height, slope, variance and whether there is a reference
        (inside the profile and not on an edge; height, slope and variance 0 where not)."""
        y0, z0, slope, v0, dv, ok = self._table[:, np.searchsorted(self.y_m, q_y_m, "right")]
        d = q_y_m - y0
        return z0 + d * slope, slope, v0 + d * dv, ok > 0.0


@dataclass(frozen=True, eq=False)
class ScanFit:
    """One scan's fit (arrays read-only).

    Attributes
    ----------
    time_s : float
        The scan's time stamp (passed through), s.
    heel_rad, heave_m : float
        The pose (``nan`` with `ScanQuality.FEW_POINTS`); heave positive deeper.
    covariance : ndarray, shape (2, 2)
        Covariance of ``(heel_rad, heave_m)`` (rad^2, rad*m, m^2); ``inf`` without a pose.
    quality : ScanQuality
    n_points, n_inliers : int
        Finite returns, and those kept by the gate.
    inliers : ndarray of bool, shape (n,)
        Per point of the scan.
    residual_rms_m : float
        RMS of the inliers' residuals, m.
    scale : float
        Robust scale of the normalised residuals (1: as the noise predicts).
    iterations : int
        Gauss-Newton iterations done.
    """

    time_s: float
    heel_rad: float
    heave_m: float
    covariance: np.ndarray
    quality: ScanQuality
    n_points: int
    n_inliers: int
    inliers: np.ndarray
    residual_rms_m: float
    scale: float
    iterations: int

    @property
    def ok(self) -> bool:
        """Whether the pose may be used as a measurement (`ScanQuality.OK`)."""
        return self.quality is ScanQuality.OK


# ---------------------------------------------------------------------------- geometry
def to_ship_axes(
    y_m: np.ndarray,
    z_m: np.ndarray,
    heel_rad: float,
    heave_m: float,
    pivot_y_m: float,
    pivot_z_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Crane-frame points to ship axes relative to the pivot at the pose (the inverse of the
    module docstring's map)."""
    c, s = math.cos(heel_rad), math.sin(heel_rad)
    dy = y_m - pivot_y_m
    dz = z_m - (pivot_z_m - heave_m)
    return c * dy + s * dz, -s * dy + c * dz


def _residuals(
    profile: DeckProfile,
    y_m: np.ndarray,
    z_m: np.ndarray,
    theta: tuple[float, float],
    noise_var_m2: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Residuals, their Jacobian columns (heel, heave), variances and whether each has a
    reference, at the pose ``theta``."""
    heel, heave = theta
    qy, qz = to_ship_axes(y_m, z_m, heel, heave, profile.pivot_y_m, profile.pivot_z_m)
    f, df, var, ok = profile.lookup(qy)
    r = qz - f
    # dq/dheel = (q_z, -q_y), dq/dheave = (sin, cos); dr = dq_z - f' dq_y
    j_heel = -qy - df * qz
    j_heave = math.cos(heel) - df * math.sin(heel)
    return r, j_heel, j_heave, var + noise_var_m2, ok


def _solve(
    r: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray
) -> tuple[float, float, np.ndarray] | None:
    """The weighted Gauss-Newton step and ``(J' W J)^-1``; None if singular."""
    jw = np.stack((a * w, b * w))
    saa, sab, sbb = (jw @ np.stack((a, b)).T).ravel()[[0, 1, 3]].tolist()
    ga, gb = (jw @ r).tolist()
    det = saa * sbb - sab * sab
    if not det > 1e-12 * max(saa * sbb, 1e-300):
        return None
    i00, i01, i11 = sbb / det, -sab / det, saa / det
    inv = np.array([[i00, i01], [i01, i11]])
    return -(i00 * ga + i01 * gb), -(i01 * ga + i11 * gb), inv


def _no_pose(
    time_s: float, n: int, n_points: int, scale: float, iterations: int, quality: ScanQuality
) -> ScanFit:
    cov = np.full((2, 2), math.inf)
    inl = np.zeros(n, dtype=bool)
    cov.setflags(write=False)
    inl.setflags(write=False)
    return ScanFit(
        time_s, math.nan, math.nan, cov, quality, n_points, 0, inl, math.nan, scale, iterations
    )


# ---------------------------------------------------------------------------- the fit
def fit_scan(
    profile: DeckProfile,
    y_m: np.ndarray,
    z_m: np.ndarray,
    *,
    config: DeckScanFitConfig,
    time_s: float = math.nan,
    initial: tuple[float, float] = (0.0, 0.0),
    previous: tuple[np.ndarray, np.ndarray] | None = None,
) -> ScanFit:
    """Heel and heave from one scan (see the module docstring). Never raises on bad points.

    Parameters
    ----------
    profile : DeckProfile
        The reference.
    y_m, z_m : ndarray, shape (n,)
        The scan's points in the crane's frame, m; ``nan`` where a ray returned nothing.
    config : DeckScanFitConfig
    time_s : float
        The scan's time stamp, s (passed through to the result).
    initial : (float, float)
        Starting pose ``(heel_rad, heave_m)``: the previous fit's, or the reference's.
    previous : (ndarray, ndarray), optional
        The previous scan's points: identical points give `ScanQuality.FROZEN`.

    Returns
    -------
    ScanFit
    """
    y = np.asarray(y_m, dtype=float)
    z = np.asarray(z_m, dtype=float)
    n = y.size
    finite = np.isfinite(y) & np.isfinite(z)
    n_points = int(np.count_nonzero(finite))
    c = config
    if n_points < c.min_points or z.size != n:
        return _no_pose(time_s, n, n_points, math.nan, 0, ScanQuality.FEW_POINTS)
    yf, zf = y[finite], z[finite]
    noise_var = c.range_noise_std_m**2
    theta = (float(initial[0]), float(initial[1]))
    if not (math.isfinite(theta[0]) and math.isfinite(theta[1])):
        theta = (0.0, 0.0)
    scale = math.inf
    converged = False
    it = 0
    # 1. robust: Tukey's biweight on the normalised residuals, MAD scale; converged when the
    #    step is below ROBUST_TOLERANCE of the pose's standard deviation
    for it in range(1, c.max_iterations + 1):  # noqa: B007
        r, ja, jb, var, ok = _residuals(profile, yf, zf, theta, noise_var)
        n_ok = int(np.count_nonzero(ok))
        if n_ok < c.min_points:
            return _no_pose(time_s, n, n_points, scale, it, ScanQuality.FEW_POINTS)
        rn = np.abs(r) / np.sqrt(var)
        k = n_ok // 2
        scale = max(1.0, MAD_TO_STD * float(np.partition(rn[ok], k)[k]))
        u2 = (rn / (TUKEY_C * scale)) ** 2
        w = np.where(ok & (u2 < 1.0), (1.0 - u2) ** 2 / var, 0.0)
        step = _solve(r, ja, jb, w)
        if step is None:
            return _no_pose(time_s, n, n_points, scale, it, ScanQuality.FEW_POINTS)
        theta = (theta[0] + step[0], theta[1] + step[1])
        inv = step[2]
        if step[0] ** 2 < ROBUST_TOLERANCE**2 * inv[0, 0] and (
            step[1] ** 2 < ROBUST_TOLERANCE**2 * inv[1, 1]
        ):
            converged = True
            break
    # 2. gate, then weighted least squares on the inliers (Gauss-Newton to FINAL_TOLERANCE of
    #    the standard deviation, at most FINAL_ITERATIONS)
    gate2 = (c.gate_sigma * scale) ** 2
    inl = np.zeros(0, dtype=bool)
    inv = np.full((2, 2), math.inf)
    r = np.zeros(0)
    for _ in range(FINAL_ITERATIONS):
        r, ja, jb, var, ok = _residuals(profile, yf, zf, theta, noise_var)
        inl = ok & (r * r <= gate2 * var)
        if np.count_nonzero(inl) < c.min_points:
            return _no_pose(time_s, n, n_points, scale, it, ScanQuality.FEW_POINTS)
        step = _solve(r, ja, jb, np.where(inl, 1.0 / var, 0.0))
        if step is None:
            return _no_pose(time_s, n, n_points, scale, it, ScanQuality.FEW_POINTS)
        theta = (theta[0] + step[0], theta[1] + step[1])
        inv = step[2]
        if step[0] ** 2 < FINAL_TOLERANCE**2 * inv[0, 0] and (
            step[1] ** 2 < FINAL_TOLERANCE**2 * inv[1, 1]
        ):
            break
    n_inl = int(np.count_nonzero(inl))
    quality = ScanQuality.OK
    if not converged:
        quality = ScanQuality.NOT_CONVERGED
    # (the fraction of the points with a reference: those on an edge or outside the profile
    # say nothing about the fit)
    if n_inl < c.min_inlier_fraction * np.count_nonzero(ok) or scale > c.max_residual_scale:
        quality = ScanQuality.POOR_FIT
    if (
        previous is not None
        and np.array_equal(previous[0], y, equal_nan=True)
        and np.array_equal(previous[1], z, equal_nan=True)
    ):
        quality = ScanQuality.FROZEN
    inliers = np.zeros(n, dtype=bool)
    inliers[np.flatnonzero(finite)[inl]] = True
    inliers.setflags(write=False)
    inv.setflags(write=False)
    rms = math.sqrt(float(np.mean(r[inl] ** 2)))
    return ScanFit(
        time_s, theta[0], theta[1], inv, quality, n_points, n_inl, inliers, rms, scale, it
    )


# ---------------------------------------------------------------------------- the profile
def _binned(
    q_y: np.ndarray, q_z: np.ndarray, noise_var_m2: float, config: DeckScanFitConfig, pivot: tuple
) -> DeckProfile:
    """Bin means of the points in ship axes, edges marked."""
    keys = np.floor(q_y / config.profile_bin_m).astype(np.int64)
    uniq, inv = np.unique(keys, return_inverse=True)
    count = np.bincount(inv).astype(float)
    y = np.bincount(inv, weights=q_y) / count
    z = np.bincount(inv, weights=q_z) / count
    zmax = np.full(uniq.size, -np.inf)
    zmin = np.full(uniq.size, np.inf)
    np.maximum.at(zmax, inv, q_z)
    np.minimum.at(zmin, inv, q_z)
    clean = (zmax - zmin) <= config.edge_jump_m
    seg = (
        clean[:-1]
        & clean[1:]
        & (np.abs(np.diff(z)) <= config.edge_jump_m)
        & (np.diff(y) <= config.max_segment_m)
    )
    return DeckProfile(
        y_m=y,
        z_m=z,
        var_m2=noise_var_m2 / count,
        segment_ok=seg,
        pivot_y_m=float(pivot[0]),
        pivot_z_m=float(pivot[1]),
    )


def learn_profile(
    scans: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    config: DeckScanFitConfig,
    pivot_y_m: float,
    pivot_z_m: float,
    heel_rad: float = 0.0,
    heave_m: float = 0.0,
) -> DeckProfile:
    """The reference profile from one or more scans (see the module docstring).

    Parameters
    ----------
    scans : sequence of (ndarray, ndarray)
        Reference scans ``(y_m, z_m)`` in the crane's frame, ``nan`` for no return; at least one.
    config : DeckScanFitConfig
    pivot_y_m, pivot_z_m : float
        The pivot in the crane's frame at zero heave, m (the ship's centreline at her
        waterline: ``(0, water_level_m)`` in the simulator).
    heel_rad, heave_m : float
        The ship's pose at the first scan (fits are in this frame: zeros give the motion
        relative to the first scan).

    Raises
    ------
    ValueError
        With no scan, or when the first scan has fewer than ``min_points`` returns.
    """
    if not scans:
        raise ValueError("scans: need at least one reference scan")
    noise_var = config.range_noise_std_m**2
    pivot = (pivot_y_m, pivot_z_m)
    y0, z0 = (np.asarray(a, dtype=float) for a in scans[0])
    keep = np.isfinite(y0) & np.isfinite(z0)
    if np.count_nonzero(keep) < config.min_points:
        raise ValueError(
            f"scans[0]: {int(np.count_nonzero(keep))} returns, need at least "
            f"config.min_points = {config.min_points}"
        )
    qy, qz = to_ship_axes(y0[keep], z0[keep], heel_rad, heave_m, *pivot)
    profile = _binned(qy, qz, noise_var, config, pivot)
    if len(scans) == 1:
        return profile
    pool_y, pool_z = [qy], [qz]
    theta = (heel_rad, heave_m)
    for y, z in scans[1:]:
        y, z = np.asarray(y, dtype=float), np.asarray(z, dtype=float)
        fit = fit_scan(profile, y, z, config=config, initial=theta)
        if fit.quality >= ScanQuality.POOR_FIT:
            continue
        theta = (fit.heel_rad, fit.heave_m)
        py, pz = to_ship_axes(y[fit.inliers], z[fit.inliers], *theta, *pivot)
        pool_y.append(py)
        pool_z.append(pz)
    return _binned(np.concatenate(pool_y), np.concatenate(pool_z), noise_var, config, pivot)
