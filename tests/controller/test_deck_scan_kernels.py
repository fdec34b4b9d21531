"""The compiled scan fit (`controller.deck_scan_kernels.scan_fit`, through `fit_scan`) against
its numpy reference, `fit_scan_reference` below (the fit as numpy array operations), on the
simulator's scans.

The scans come from `sim.deck_scanner` on the paper scenario's bay, the ship heeling and
heaving, the container coming down onto its row through the scan plane (occluding it): the
scanner's range noise, dropouts and spurious returns, and its faults (lost, frozen, biased, a
stack changed), and scanners that return too few points. Each scan is fitted by both from the
same start (the reference's previous pose, as the observer chains them): the same quality,
points, inliers and iterations; the pose, its covariance, the scale and the RMS residual to
1e-12 relative (the kernel's sums run in the points' order, numpy's in the BLAS kernels').
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller import deck_scan_kernels
from controller.deck_scan import (
    FINAL_ITERATIONS,
    FINAL_TOLERANCE,
    MAD_TO_STD,
    ROBUST_TOLERANCE,
    TUKEY_C,
    DeckProfile,
    DeckScanFitConfig,
    ScanFit,
    ScanQuality,
    fit_pose,
    fit_scan,
    learn_profile,
    to_ship_axes,
)
from controller.deck_scan_kernels import _select, mask_scan, masked_scan, same_points
from sim.deck_scanner import deck_scanner
from sim.faults import FaultConfig
from sim.scenario import load_scenario

RTOL = 1e-12


# ---------------------------------------------------------------------------- the reference
def _residuals(
    profile: DeckProfile,
    y_m: np.ndarray,
    z_m: np.ndarray,
    theta: tuple[float, float],
    noise_var_m2: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    heel, heave = theta
    qy, qz = to_ship_axes(y_m, z_m, heel, heave, profile.pivot_y_m, profile.pivot_z_m)
    f, df, var, ok = profile.lookup(qy)
    r = qz - f
    j_heel = -qy - df * qz
    j_heave = math.cos(heel) - df * math.sin(heel)
    return r, j_heel, j_heave, var + noise_var_m2, ok


def _solve(
    r: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray
) -> tuple[float, float, np.ndarray] | None:
    jw = np.stack((a * w, b * w))
    saa, sab, sbb = (jw @ np.stack((a, b)).T).ravel()[[0, 1, 3]].tolist()
    ga, gb = (jw @ r).tolist()
    det = saa * sbb - sab * sab
    if not det > 1e-12 * max(saa * sbb, 1e-300):
        return None
    i00, i01, i11 = sbb / det, -sab / det, saa / det
    inv = np.array([[i00, i01], [i01, i11]])
    return -(i00 * ga + i01 * gb), -(i01 * ga + i11 * gb), inv


def _no_pose(n: int, n_points: int, scale: float, iterations: int) -> ScanFit:
    return ScanFit(
        math.nan,
        math.nan,
        math.nan,
        np.full((2, 2), math.inf),
        ScanQuality.FEW_POINTS,
        n_points,
        0,
        np.zeros(n, dtype=bool),
        math.nan,
        scale,
        iterations,
    )


def fit_scan_reference(
    profile: DeckProfile,
    y_m: np.ndarray,
    z_m: np.ndarray,
    *,
    config: DeckScanFitConfig,
    initial: tuple[float, float] = (0.0, 0.0),
    previous: tuple[np.ndarray, np.ndarray] | None = None,
) -> ScanFit:
    """`fit_scan` in numpy array operations (``time_s`` nan)."""
    y = np.asarray(y_m, dtype=float)
    z = np.asarray(z_m, dtype=float)
    n = y.size
    finite = np.isfinite(y) & np.isfinite(z)
    n_points = int(np.count_nonzero(finite))
    c = config
    if n_points < c.min_points or z.size != n:
        return _no_pose(n, n_points, math.nan, 0)
    yf, zf = y[finite], z[finite]
    noise_var = c.range_noise_std_m**2
    theta = (float(initial[0]), float(initial[1]))
    if not (math.isfinite(theta[0]) and math.isfinite(theta[1])):
        theta = (0.0, 0.0)
    scale = math.inf
    converged = False
    it = 0
    for it in range(1, c.max_iterations + 1):  # noqa: B007
        r, ja, jb, var, ok = _residuals(profile, yf, zf, theta, noise_var)
        n_ok = int(np.count_nonzero(ok))
        if n_ok < c.min_points:
            return _no_pose(n, n_points, scale, it)
        rn = np.abs(r) / np.sqrt(var)
        k = n_ok // 2
        scale = max(1.0, MAD_TO_STD * float(np.partition(rn[ok], k)[k]))
        u2 = (rn / (TUKEY_C * scale)) ** 2
        w = np.where(ok & (u2 < 1.0), (1.0 - u2) ** 2 / var, 0.0)
        step = _solve(r, ja, jb, w)
        if step is None:
            return _no_pose(n, n_points, scale, it)
        theta = (theta[0] + step[0], theta[1] + step[1])
        inv = step[2]
        if step[0] ** 2 < ROBUST_TOLERANCE**2 * inv[0, 0] and (
            step[1] ** 2 < ROBUST_TOLERANCE**2 * inv[1, 1]
        ):
            converged = True
            break
    gate2 = (c.gate_sigma * scale) ** 2
    inl = np.zeros(0, dtype=bool)
    inv = np.full((2, 2), math.inf)
    r = np.zeros(0)
    for _ in range(FINAL_ITERATIONS):
        r, ja, jb, var, ok = _residuals(profile, yf, zf, theta, noise_var)
        inl = ok & (r * r <= gate2 * var)
        if np.count_nonzero(inl) < c.min_points:
            return _no_pose(n, n_points, scale, it)
        step = _solve(r, ja, jb, np.where(inl, 1.0 / var, 0.0))
        if step is None:
            return _no_pose(n, n_points, scale, it)
        theta = (theta[0] + step[0], theta[1] + step[1])
        inv = step[2]
        if step[0] ** 2 < FINAL_TOLERANCE**2 * inv[0, 0] and (
            step[1] ** 2 < FINAL_TOLERANCE**2 * inv[1, 1]
        ):
            break
    n_inl = int(np.count_nonzero(inl))
    quality = ScanQuality.OK if converged else ScanQuality.NOT_CONVERGED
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
    rms = math.sqrt(float(np.mean(r[inl] ** 2)))
    return ScanFit(
        math.nan, theta[0], theta[1], inv, quality, n_points, n_inl, inliers, rms, scale, it
    )


# ---------------------------------------------------------------------------- the sim's scans
DURATION_S = 12.0


def _scans(
    faults: FaultConfig, **scanner: float
) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray, float]:
    """The scans of a landing on the paper scenario's bay: the points, each scan's true
    ``(heel, heave)`` and the water level (the pivot's height)."""
    sc = load_scenario("paper")
    sc = sc.replace(
        deck_scanner=dataclasses.replace(sc.deck_scanner, enabled=True, **scanner),
        sim=dataclasses.replace(sc.sim, duration_s=DURATION_S),
        faults=faults,
    )
    dev = deck_scanner(sc)
    dt = sc.sim.dt_s
    t = np.arange(int(round(DURATION_S / dt)) + 1) * dt
    deck_m = sc.sim.water_level_m - sc.ship.draft_m + sc.container.surface_height_m
    history = {
        "heel_rad": 0.012 + 0.02 * np.sin(2.0 * math.pi * t / 11.0),
        "heave_m": 0.05 * np.sin(2.0 * math.pi * t / 7.0),
        # from 6 m above its row down through the scan plane onto it, 0.6 m/s
        "container_z_m": deck_m + np.maximum(6.0 - 0.6 * t, 0.0),
    }
    every = int(round(1.0 / (sc.deck_scanner.rate_hz * dt)))
    scans, poses = [], []
    for step in range(0, t.size, every):
        s = dev.scan(step, history)
        j = int(round(s.time_s / dt))
        scans.append((s.y_m, s.z_m))
        poses.append((history["heel_rad"][j], history["heave_m"][j]))
    return scans, np.array(poses), sc.sim.water_level_m


CASES = {
    # noise, dropouts, spurious returns, the container occluding
    "fault_free": (FaultConfig(), {}),
    "noisy": (FaultConfig(), {"range_noise_std_m": 0.02}),
    "spurious": (FaultConfig(), {"spurious_probability": 0.25, "dropout_probability": 0.1}),
    "lost": (FaultConfig(scanner_lost_start_s=4.0, scanner_lost_duration_s=2.0), {}),
    "frozen": (FaultConfig(scanner_freeze_start_s=4.0, scanner_freeze_duration_s=2.0), {}),
    "biased": (
        FaultConfig(
            scanner_bias_start_s=4.0,
            scanner_range_bias_m=0.05,
            scanner_tilt_bias_rad=math.radians(0.2),
        ),
        {},
    ),
    "stack_lifted": (
        FaultConfig(scanner_stack_change_s=4.0, scanner_stack_row=-2, scanner_stack_tiers=-1),
        {},
    ),
    "stack_added": (
        FaultConfig(scanner_stack_change_s=4.0, scanner_stack_row=1, scanner_stack_tiers=2),
        {},
    ),
    "few_points": (FaultConfig(), {"dropout_probability": 0.8}),
    "sparse": (FaultConfig(), {"n_rays": 20}),
}


def _assert_same(fit: ScanFit, ref: ScanFit, where: str) -> None:
    assert fit.quality is ref.quality, where
    assert (fit.n_points, fit.n_inliers, fit.iterations) == (
        ref.n_points,
        ref.n_inliers,
        ref.iterations,
    ), where
    assert np.array_equal(fit.inliers, ref.inliers), where
    np.testing.assert_allclose(fit.scale, ref.scale, rtol=RTOL, err_msg=where)
    np.testing.assert_allclose(fit.residual_rms_m, ref.residual_rms_m, rtol=RTOL, err_msg=where)
    cov = ref.covariance
    pose = np.array([fit.heel_rad, fit.heave_m])
    pose_ref = np.array([ref.heel_rad, ref.heave_m])
    if ref.quality is ScanQuality.FEW_POINTS:
        assert np.isnan(pose).all() and np.array_equal(fit.covariance, cov), where
        return
    # relative to the value, or to its standard deviation where the value is near 0
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(pose - pose_ref) <= RTOL * np.maximum(np.abs(pose_ref), sd)), where
    assert np.all(np.abs(fit.covariance - cov) <= RTOL * np.sqrt(np.outer(sd, sd))), where


def _assert_pose_is_the_fit(
    profile: DeckProfile,
    y: np.ndarray,
    z: np.ndarray,
    previous: tuple[np.ndarray, np.ndarray],
    config: DeckScanFitConfig,
    theta: tuple[float, float],
    fit: ScanFit,
) -> None:
    """`fit_pose` (the observer's path, on buffers) gives `fit_scan`'s fit to the bit."""
    cov = np.full((2, 2), np.nan)
    inliers = np.ones(y.size, dtype=bool)
    pose = fit_pose(
        profile,
        *(np.ascontiguousarray(a, dtype=float) for a in (y, z, *previous)),
        config=config,
        initial=theta,
        covariance=cov,
        inliers=inliers,
    )
    assert pose[0] == int(fit.quality)
    assert pose[1:4] == (fit.iterations, fit.n_points, fit.n_inliers)
    got = [*pose[4:8], pose[8], pose[9], pose[9], pose[10]]
    want = [fit.heel_rad, fit.heave_m, fit.scale, fit.residual_rms_m, *fit.covariance.ravel()]
    np.testing.assert_array_equal(got, want)
    if fit.quality is not ScanQuality.FEW_POINTS:
        np.testing.assert_array_equal(inliers, fit.inliers)


def test_the_kernels_grades_are_scan_quality_s_values() -> None:
    for q in ScanQuality:
        assert getattr(deck_scan_kernels, f"QUALITY_{q.name}") == int(q)


def _fit_along(name: str, config: DeckScanFitConfig) -> dict[ScanQuality, int]:
    """Fit every scan of a case by both (after the 5 the profile is learnt from); the count
    of each quality."""
    faults, scanner = CASES[name]
    scans, poses, water_m = _scans(faults, **scanner)
    first = next(k for k, (y, _) in enumerate(scans) if np.isfinite(y).sum() >= 6)
    profile = learn_profile(
        scans[first : first + 5],
        config=config,
        pivot_y_m=0.0,
        pivot_z_m=water_m,
        heel_rad=float(poses[first, 0]),
        heave_m=float(poses[first, 1]),
    )
    theta = (float(poses[first, 0]), float(poses[first, 1]))
    previous = scans[first + 4]
    seen: dict[ScanQuality, int] = {}
    for k in range(first + 5, len(scans)):
        y, z = scans[k]
        fit = fit_scan(profile, y, z, config=config, initial=theta, previous=previous)
        ref = fit_scan_reference(profile, y, z, config=config, initial=theta, previous=previous)
        _assert_same(fit, ref, f"{name}, scan {k}")
        _assert_pose_is_the_fit(profile, y, z, previous, config, theta, fit)
        seen[ref.quality] = seen.get(ref.quality, 0) + 1
        previous = (y, z)
        if ref.quality is ScanQuality.OK:
            theta = (ref.heel_rad, ref.heave_m)
    return seen


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_kernel_fits_the_sims_scans_as_the_numpy_reference(name: str) -> None:
    noise = CASES[name][1].get("range_noise_std_m", 0.007)
    seen = _fit_along(name, DeckScanFitConfig(range_noise_std_m=noise))
    expected = {
        "lost": ScanQuality.FEW_POINTS,
        "frozen": ScanQuality.FROZEN,
        "biased": ScanQuality.POOR_FIT,
        "few_points": ScanQuality.FEW_POINTS,
    }
    assert seen.get(ScanQuality.OK, 0) > 0 or name == "few_points", seen
    if name in expected:
        assert seen.get(expected[name], 0) > 0, seen


def test_robust_iterations_cut_short_are_not_converged_in_both() -> None:
    seen = _fit_along("fault_free", DeckScanFitConfig(max_iterations=3))
    assert seen.get(ScanQuality.NOT_CONVERGED, 0) > 0, seen


def test_hand_made_edge_cases_match_the_reference() -> None:
    """Too few points, all off the profile, non-finite and huge values, a start off the
    profile, a mis-shaped previous scan."""
    scans, poses, water_m = _scans(FaultConfig())
    cfg = DeckScanFitConfig()
    profile = learn_profile(
        scans[:5], config=cfg, pivot_y_m=0.0, pivot_z_m=water_m,
        heel_rad=float(poses[0, 0]), heave_m=float(poses[0, 1]),
    )  # fmt: skip
    y, z = (np.array(a) for a in scans[20])
    junk = np.array([np.inf, -np.inf, 1e300, np.nan, 0.0, 5.0, 1e308, -1e308])
    cases = [
        (y[:5], z[:5], (0.0, 0.0), None),
        (y + 100.0, z, (0.0, 0.0), None),
        (y, z + np.where(np.arange(y.size) % 2 == 0, 0.0, 1.0), (0.0, 0.0), None),
        (junk, junk, (0.0, 0.0), None),
        (np.concatenate((y, [1e308, 1e308])), np.concatenate((z, [1e308, -1e308])), (0, 0), None),
        (y, z, (math.nan, 0.0), None),
        (y, z, (0.5, 3.0), None),
        (y, z, (0.0, 0.0), (y[:-1], z[:-1])),
        (y, z, (0.0, 0.0), (y.copy(), z.copy())),
    ]
    for i, (yy, zz, start, prev) in enumerate(cases):
        fit = fit_scan(profile, yy, zz, config=cfg, initial=start, previous=prev)
        with np.errstate(over="ignore", invalid="ignore"):  # (numpy's on the huge values)
            ref = fit_scan_reference(profile, yy, zz, config=cfg, initial=start, previous=prev)
        _assert_same(fit, ref, f"case {i}")


def test_same_points_is_array_equal_with_nans_equal() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=12)
    a[[2, 7]] = np.nan
    b = rng.normal(size=12)
    for y, z, py, pz in (
        (a, b, a.copy(), b.copy()),
        (a, b, a.copy(), b + 1e-15),
        (a, b, np.where(np.isnan(a), 0.0, a), b.copy()),
        (a, b, a[:-1].copy(), b[:-1].copy()),
        (np.zeros(3), b[:3], -np.zeros(3), b[:3].copy()),
    ):
        expected = np.array_equal(y, py, equal_nan=True) and np.array_equal(z, pz, equal_nan=True)
        assert same_points(y, z, py, pz) == expected


def test_select_picks_the_element_np_partition_picks() -> None:
    """The MAD's order statistic: Hoare's selection against ``np.partition``, ties included."""
    rng = np.random.default_rng(11)
    for trial in range(3000):
        n = int(rng.integers(1, 60))
        a = rng.integers(0, 4, n).astype(float) if trial % 2 else np.abs(rng.normal(size=n))
        k = int(rng.integers(0, n))
        buf = np.concatenate((a, rng.normal(size=3)))  # (entries past n are not looked at)
        assert _select(buf, n, k) == np.partition(a, k)[k]
        assert np.array_equal(np.sort(buf[:n]), np.sort(a))  # reordered, not changed


def test_mask_scan_is_the_numpy_mask() -> None:
    rng = np.random.default_rng(2)
    y = rng.normal(0.0, 1.0e4, 200)
    z = rng.normal(0.0, 1.0e4, 200)
    y[::17] = np.nan
    z[::13] = np.inf
    y[5] = -np.inf
    z[7] = 1.0e4  # at the limit: kept
    bad = ~(np.abs(y) <= 1.0e4) | ~(np.abs(z) <= 1.0e4)
    ry, rz = y.copy(), z.copy()
    ry[bad] = np.nan
    rz[bad] = np.nan
    mask_scan(y, z, 1.0e4)
    assert 0 < bad.sum() < bad.size and not bad[7]
    assert np.array_equal(y, ry, equal_nan=True) and np.array_equal(z, rz, equal_nan=True)


def test_masked_scan_is_mask_scan_on_copies() -> None:
    rng = np.random.default_rng(3)
    y = rng.normal(0.0, 1.0e4, 50)
    z = rng.normal(0.0, 1.0e4, 50)
    y[::7] = np.nan
    z[::5] = -np.inf
    y.setflags(write=False)
    y0, z0 = y.copy(), z.copy()
    my, mz = masked_scan(y, z, 1.0e4)
    ry, rz = y.copy(), z.copy()
    mask_scan(ry, rz, 1.0e4)
    assert np.isnan(my).sum() > 7
    assert np.array_equal(my, ry, equal_nan=True) and np.array_equal(mz, rz, equal_nan=True)
    assert np.array_equal(y, y0, equal_nan=True) and np.array_equal(z, z0, equal_nan=True)
    with pytest.raises(TypeError):  # (the measurement check converts these first)
        masked_scan(np.arange(3), np.arange(3.0), 1.0e4)


@pytest.mark.parametrize("name", ["fault_free", "frozen", "lost", "biased"])
def test_the_fusions_fit_is_fit_scans_to_the_bit(name: str) -> None:
    """`DeckScanFusion.readings` fits on its own buffers through the kernel: its `last_fit`
    against `fit_scan` of the same scan, profile, start and previous scan, field by field;
    readings exactly for the fits of quality OK."""
    from types import SimpleNamespace

    from controller.observer import SCAN_LEARN_DELAY_S, DeckScanFusion

    faults, scanner = CASES[name]
    scans, poses, water_m = _scans(faults, **scanner)
    op = SimpleNamespace(heel_rad=float(poses[0, 0]), deck_slope_m_rad=0.0, deck_height_m=water_m)
    filt = SimpleNamespace(model=SimpleNamespace(op=op), x=np.zeros(5))
    fusion = DeckScanFusion()
    dt_s = SCAN_LEARN_DELAY_S / 4
    qualities = set()
    for k, (y, z) in enumerate(scans):
        y, z = (np.ascontiguousarray(a, dtype=float) for a in (y, z))
        start, previous, learnt = fusion._theta, fusion._previous, fusion.profile is not None
        readings, _ = fusion.readings(
            time_s=k * dt_s,
            y_m=y,
            z_m=z,
            scan_time_s=k * dt_s,
            filt=filt,
            weight_on_deck_n=0.0,
            deck_sinkage_m_n=0.0,
        )
        if not learnt:
            continue
        fit, ref = (
            fusion.last_fit,
            fit_scan(
                fusion.profile,
                y,
                z,
                config=fusion.fit_config,
                time_s=k * dt_s,
                initial=start,
                previous=previous,
            ),
        )
        assert fit is not None
        for a, b in zip(fit, ref, strict=True):
            assert np.array_equal(a, b, equal_nan=True) or a is b, (k, fit, ref)
        assert bool(readings) == (ref.quality is ScanQuality.OK)
        qualities.add(ref.quality)
    assert ScanQuality.OK in qualities and len(qualities) >= (1 if name == "fault_free" else 2)
