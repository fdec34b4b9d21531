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

The arithmetic of both steps runs as one compiled kernel (`controller.deck_scan_kernels`, whose
module holds the tuning constants ``TUKEY_C``, ``MAD_TO_STD``, ``ROBUST_TOLERANCE``,
``FINAL_TOLERANCE`` and ``FINAL_ITERATIONS``, exported here).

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
from typing import ClassVar, NamedTuple

import numpy as np

from controller.deck_scan_kernels import (
    FINAL_ITERATIONS,
    FINAL_TOLERANCE,
    MAD_TO_STD,
    QUALITY_FEW_POINTS,
    ROBUST_TOLERANCE,
    TUKEY_C,
    scan_fit_quality,
)
from ship_model.ranges import RangeTable, check_fields, interval

__all__ = [
    "FINAL_ITERATIONS",
    "FINAL_TOLERANCE",
    "MAD_TO_STD",
    "ROBUST_TOLERANCE",
    "TUKEY_C",
    "DeckProfile",
    "DeckScanFitConfig",
    "ScanFit",
    "ScanQuality",
    "fit_pose",
    "fit_scan",
    "learn_profile",
]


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


class ScanFit(NamedTuple):
    """One scan's fit (arrays read-only; a named tuple, as the pipeline's other per-step
    records).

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


_new_fit = tuple.__new__  # (`ScanFit` from a tuple without its keyword-argument layer)


def _no_pose(
    time_s: float, n: int, n_points: int, scale: float, iterations: int, quality: ScanQuality
) -> ScanFit:
    cov = np.full((2, 2), math.inf)
    inl = np.zeros(n, dtype=bool)
    cov.setflags(write=False)
    inl.setflags(write=False)
    return _new_fit(
        ScanFit,
        (time_s, math.nan, math.nan, cov, quality, n_points, 0, inl, math.nan, scale, iterations),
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
    y = np.ascontiguousarray(y_m, dtype=np.float64).ravel()
    z = np.ascontiguousarray(z_m, dtype=np.float64).ravel()
    n = y.size
    if z.size != n:
        return _no_pose(time_s, n, 0, math.nan, 0, ScanQuality.FEW_POINTS)
    if previous is None:
        py = pz = _NO_POINTS
    else:
        py = np.ascontiguousarray(previous[0], dtype=np.float64).ravel()
        pz = np.ascontiguousarray(previous[1], dtype=np.float64).ravel()
    cov = np.empty((2, 2))
    inliers = np.empty(n, dtype=bool)
    q, iterations, n_points, n_inl, heel, heave, scale, rms, *_ = fit_pose(
        profile, y, z, py, pz, config=config, initial=initial, covariance=cov, inliers=inliers
    )
    if q == QUALITY_FEW_POINTS:
        return _no_pose(time_s, n, n_points, scale, iterations, ScanQuality.FEW_POINTS)
    inliers.setflags(write=False)
    cov.setflags(write=False)
    return _new_fit(
        ScanFit,
        (time_s, heel, heave, cov, _QUALITIES[q], n_points, n_inl, inliers, rms, scale, iterations),
    )


#: No previous scan (`fit_pose`).
_NO_POINTS = np.empty(0)
_NO_POINTS.setflags(write=False)
_QUALITIES = tuple(ScanQuality)


def fit_pose(
    profile: DeckProfile,
    y_m: np.ndarray,
    z_m: np.ndarray,
    previous_y_m: np.ndarray,
    previous_z_m: np.ndarray,
    *,
    config: DeckScanFitConfig,
    initial: tuple[float, float],
    covariance: np.ndarray,
    inliers: np.ndarray,
) -> tuple[int, int, int, int, float, float, float, float, float, float, float]:
    """`fit_scan`'s fit as plain numbers, on the caller's buffers (the observer's per-scan
    path: no `ScanFit`, no arrays allocated).

    ``y_m``, ``z_m`` and the previous scan's points (empty if none) are 1-D contiguous float64
    arrays, the scan's two of one length; ``covariance`` (2, 2) float64 and ``inliers`` (n,)
    bool are written (`controller.deck_scan_kernels.scan_fit_quality`, whose tuple this
    returns: the grade as a `ScanQuality` value, iterations, returns, inliers, heel, heave,
    scale, RMS, covariance 00, 01, 11).
    """
    heel0, heave0 = initial
    if not (math.isfinite(heel0) and math.isfinite(heave0)):
        heel0, heave0 = 0.0, 0.0
    c = config
    return scan_fit_quality(
        y_m,
        z_m,
        previous_y_m,
        previous_z_m,
        profile._table,
        profile.pivot_y_m,
        profile.pivot_z_m,
        float(heel0),
        float(heave0),
        c.range_noise_std_m**2,
        c.gate_sigma,
        int(c.min_points),
        int(c.max_iterations),
        c.min_inlier_fraction,
        c.max_residual_scale,
        covariance,
        inliers,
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
