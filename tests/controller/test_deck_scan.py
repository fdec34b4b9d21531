"""The deck scan's rigid-body fit (`controller.deck_scan`) against independent oracles.

The scans here are made by hand from a stepped profile (flat tops of stacks of different
heights) moved by a known heel and heave with the rotation written out in the test; the
fit must give that motion back exactly without noise, its errors with noise must follow the
least-squares covariance it reports, and returns off the profile must be rejected.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.deck_scan import (
    DeckProfile,
    DeckScanFitConfig,
    ScanQuality,
    fit_scan,
    learn_profile,
)
from ship_model.errors import ConfigError

WATER_M = -2.5  # the pivot's height above the gantry base at zero heave
TOPS_M = (0.0, 2.6, 5.2, 2.6, 0.0, 2.6, 5.2, 7.8)  # stack heights of 8 rows, 2.5 m pitch
BASE_M = 7.0  # the hatch covers above the waterline
CFG = DeckScanFitConfig()


def _top(q_y: np.ndarray) -> np.ndarray:
    row = np.floor((q_y + 10.0) / 2.5).astype(int)
    return BASE_M + np.take(TOPS_M, row)


def _ship_points(n: int, shift_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on the tops, clear of the rows' edges (ship axes about the pivot)."""
    qy = np.linspace(-9.4, 9.4, n) + shift_m
    keep = np.abs(((qy + 10.0) % 2.5) - 1.25) < 1.0
    return qy[keep], _top(qy[keep])


def _seen(qy: np.ndarray, qz: np.ndarray, heel: float, heave: float) -> tuple:
    """Where the crane sees ship points: rotation by the heel about the pivot, heave down."""
    c, s = math.cos(heel), math.sin(heel)
    return c * qy - s * qz, WATER_M - heave + s * qy + c * qz


def _exact_profile() -> DeckProfile:
    """The tops' profile without noise: two bins per row, the steps between rows edges."""
    y, z = [], []
    for i, h in enumerate(TOPS_M):
        y += [-10.0 + 2.5 * i + 0.05, -10.0 + 2.5 * (i + 1) - 0.05]
        z += [BASE_M + h, BASE_M + h]
    y, z = np.array(y), np.array(z)
    ok = np.abs(np.diff(z)) < 1e-9
    return DeckProfile(
        y_m=y, z_m=z, var_m2=np.zeros_like(y), segment_ok=ok, pivot_y_m=0.0, pivot_z_m=WATER_M
    )


def test_a_known_rigid_motion_is_recovered_exactly_without_noise() -> None:
    qy, qz = _ship_points(30)
    ref = learn_profile(
        [_seen(qy, qz, 0.01, 0.0)], config=CFG, pivot_y_m=0.0, pivot_z_m=WATER_M, heel_rad=0.01
    )
    # the new scan sees other points of the same tops (the rays hit elsewhere)
    qy2, qz2 = _ship_points(25, shift_m=0.3)
    for heel, heave in ((0.035, 0.12), (-0.04, -0.3), (0.01, 0.0)):
        y, z = _seen(qy2, qz2, heel, heave)
        fit = fit_scan(ref, y, z, config=CFG, initial=(0.01, 0.0))
        assert fit.quality is ScanQuality.OK
        assert abs(fit.heel_rad - heel) < 1e-10 and abs(fit.heave_m - heave) < 1e-10
        assert fit.n_points == qy2.size
        # inliers: the points with reference points of their own top on both sides
        row = np.floor((qy + 10.0) / 2.5)
        for q, r_, inl in zip(qy2, np.floor((qy2 + 10.0) / 2.5), fit.inliers, strict=True):
            mine = qy[row == r_]
            assert inl == (mine.size > 1 and mine.min() <= q <= mine.max())


def test_noise_errors_follow_the_least_squares_covariance() -> None:
    """Seeded: the normalised squared errors average 2 (chi-square, 2 degrees of freedom), and
    each component's spread is the one the covariance predicts."""
    rng = np.random.default_rng(17)
    prof = _exact_profile()
    qy, qz = _ship_points(32)
    heel, heave = 0.02, 0.05
    y0, z0 = _seen(qy, qz, heel, heave)
    errors, chi2, sd = [], [], []
    for _ in range(400):
        z = z0 + rng.normal(0.0, CFG.range_noise_std_m, z0.size)
        fit = fit_scan(prof, y0, z, config=CFG, initial=(0.0, 0.0))
        e = np.array([fit.heel_rad - heel, fit.heave_m - heave])
        errors.append(e)
        chi2.append(float(e @ np.linalg.solve(fit.covariance, e)))
        sd.append(np.sqrt(np.diag(fit.covariance)))
    errors = np.array(errors)
    assert abs(np.mean(chi2) - 2.0) < 0.3  # the mean of 400 chi2(2) draws: sd 0.1
    ratio = errors.std(axis=0) / np.mean(sd, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio  # a sample sd of 400: sd 3.5 %
    assert np.all(np.abs(errors.mean(axis=0)) < 3.0 * np.mean(sd, axis=0) / 20.0)


@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.4])
def test_outliers_up_to_forty_percent_are_rejected(fraction: float) -> None:
    rng = np.random.default_rng(3)
    prof = _exact_profile()
    qy, qz = _ship_points(40)
    heel, heave = -0.015, 0.2
    y, z = _seen(qy, qz, heel, heave)
    z = z + rng.normal(0.0, CFG.range_noise_std_m, z.size)
    bad = rng.choice(z.size, int(fraction * z.size), replace=False)
    # spurious returns above the tops (dust, a rope), a few below (a gap between stacks)
    z[bad] += rng.choice([-1.0, 1.0], bad.size, p=[0.2, 0.8]) * rng.uniform(0.1, 3.0, bad.size)
    fit = fit_scan(prof, y, z, config=CFG, initial=(0.0, 0.0))
    assert fit.quality is ScanQuality.OK
    assert not fit.inliers[bad].any()
    assert fit.n_inliers >= z.size - bad.size - 1
    sd = np.sqrt(np.diag(fit.covariance))
    assert abs(fit.heel_rad - heel) < 4.0 * sd[0] and abs(fit.heave_m - heave) < 4.0 * sd[1]


def test_a_container_occluding_the_landing_rows_is_left_out() -> None:
    """A container (level, 2.6 m high) over the points between y = 2 and 5 m hides them: the
    rays there return its top."""
    prof = _exact_profile()
    qy, qz = _ship_points(40)
    heel, heave = 0.03, -0.1
    y, z = _seen(qy, qz, heel, heave)
    hidden = (y > 2.0) & (y < 5.0)
    z = np.where(hidden, z.max() + 0.05, z)  # the container's top, 5 cm above the highest stack
    fit = fit_scan(prof, y, z, config=CFG, initial=(0.0, 0.0))
    assert hidden.sum() >= 4 and not fit.inliers[hidden].any()
    assert abs(fit.heel_rad - heel) < 1e-9 and abs(fit.heave_m - heave) < 1e-9


def test_a_stack_that_changed_lowers_the_inlier_count_not_the_pose() -> None:
    prof = _exact_profile()
    qy, qz = _ship_points(40)
    lifted = (qy > 5.0) & (qy < 7.5)  # the row at 5..7.5 m: one box more
    y, z = _seen(qy, qz + 2.6 * lifted, 0.02, 0.0)
    fit = fit_scan(prof, y, z, config=CFG, initial=(0.0, 0.0))
    assert fit.n_inliers == qy.size - lifted.sum()
    assert abs(fit.heel_rad - 0.02) < 1e-9


def test_too_few_points_frozen_scans_and_garbage_never_raise() -> None:
    prof = _exact_profile()
    qy, qz = _ship_points(30)
    y, z = _seen(qy, qz, 0.0, 0.0)
    empty = fit_scan(prof, np.full(30, np.nan), np.full(30, np.nan), config=CFG)
    assert empty.quality is ScanQuality.FEW_POINTS and math.isnan(empty.heel_rad)
    assert np.all(np.isinf(empty.covariance))
    frozen = fit_scan(prof, y, z, config=CFG, previous=(y.copy(), z.copy()))
    assert frozen.quality is ScanQuality.FROZEN and abs(frozen.heel_rad) < 1e-9
    moved = fit_scan(prof, y, z + 1e-6, config=CFG, previous=(y, z))
    assert moved.quality is ScanQuality.OK
    junk = np.array([np.inf, -np.inf, 1e300, np.nan, 0.0, 5.0])
    assert fit_scan(prof, junk, junk, config=CFG).quality is ScanQuality.FEW_POINTS
    nowhere = fit_scan(prof, y + 100.0, z, config=CFG)  # no point on the profile
    assert nowhere.quality is ScanQuality.FEW_POINTS


def test_all_points_off_the_profile_is_a_poor_fit() -> None:
    """Half the points a metre off: more outliers than the fit accepts."""
    prof = _exact_profile()
    qy, qz = _ship_points(40)
    y, z = _seen(qy, qz, 0.0, 0.0)
    z = z + np.where(np.arange(z.size) % 2 == 0, 0.0, 1.0)
    fit = fit_scan(prof, y, z, config=CFG)
    assert fit.quality is ScanQuality.POOR_FIT


def test_points_without_a_reference_do_not_make_a_poor_fit() -> None:
    """A scan of which most returns fall on the stacks' sides or beyond the learnt profile
    (a scan line wider than the profile, sparse rays across the steps) is judged on the
    returns the profile covers: exact there, the pose comes back with `ScanQuality.OK`;
    half of those a metre off is still a poor fit."""
    prof = _exact_profile()
    heel, heave = 0.01, -0.05
    qy, qz = _ship_points(20)
    far_y = np.linspace(12.0, 30.0, 2 * qy.size)  # beyond the profile's last bin (7.45 m)
    far_z = np.full(far_y.size, BASE_M)
    y, z = _seen(np.concatenate((qy, far_y)), np.concatenate((qz, far_z)), heel, heave)
    fit = fit_scan(prof, y, z, config=CFG)
    assert fit.n_points == 3 * qy.size and fit.n_inliers == qy.size
    assert fit.quality is ScanQuality.OK
    assert fit.heel_rad == pytest.approx(heel, abs=1e-9)
    assert fit.heave_m == pytest.approx(heave, abs=1e-9)
    off = np.concatenate((np.where(np.arange(qy.size) % 2 == 0, 0.0, 1.0), np.zeros(far_y.size)))
    assert fit_scan(prof, y, z + off, config=CFG).quality is ScanQuality.POOR_FIT


def test_a_profile_learnt_from_more_scans_has_less_variance() -> None:
    rng = np.random.default_rng(5)
    qy, qz = _ship_points(30)
    scans = []
    for k in range(10):
        y, z = _seen(qy + 0.05 * k, _top(qy + 0.05 * k), 0.01 * math.sin(k), 0.0)
        scans.append((y, z + rng.normal(0.0, CFG.range_noise_std_m, z.size)))
    one = learn_profile(scans[:1], config=CFG, pivot_y_m=0.0, pivot_z_m=WATER_M)
    ten = learn_profile(scans, config=CFG, pivot_y_m=0.0, pivot_z_m=WATER_M)
    # every point of the ten scans pooled (the bins' counts), each bin's variance sigma^2/count
    pooled = CFG.range_noise_std_m**2 / ten.var_m2
    assert one.var_m2.size == qy.size and pooled.sum() >= 5 * qy.size
    # the learnt heights are the tops' (mean of ~10 noisy points per bin: within 5 sd / sqrt 3)
    assert np.all(np.abs(ten.z_m - _top(ten.y_m)) < 5 * CFG.range_noise_std_m / math.sqrt(3.0))
    with pytest.raises(ValueError, match="scans"):
        learn_profile([], config=CFG, pivot_y_m=0.0, pivot_z_m=WATER_M)


def test_bad_settings_raise_naming_the_field() -> None:
    with pytest.raises(ConfigError, match=r"deck_scan\.gate_sigma: 1 .*\[2, 10\]"):
        DeckScanFitConfig(gate_sigma=1.0)
    with pytest.raises(ConfigError, match=r"deck_scan\.min_points"):
        DeckScanFitConfig(min_points=2)
