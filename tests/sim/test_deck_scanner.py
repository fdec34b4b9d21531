"""The simulated deck scanner (`sim.deck_scanner`): geometry against hand-computed points,
seeded imperfections, delivery and faults, the scenario table."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.deck_scan import DeckScanFitConfig, ScanQuality, fit_scan, learn_profile
from ship_model.errors import ConfigError
from sim.deck_scanner import (
    CONTAINER_WIDTH_M,
    DeckGeometry,
    DeckScanner,
    DeckScannerConfig,
    deck_geometry,
    deck_scanner,
)
from sim.faults import FaultConfig, fault_config_from_dict
from sim.scenario import load_scenario, scenario_from_dict

H = 2.591  # tier height
# a 20 m ship, draft 6 m, water 2 m below the gantry base, hatch covers 12 m above the keel;
# rows at y = -5, 0, +5 m with 1, 0 and 2 tiers; the container over y = 0
GEO = DeckGeometry(
    breadth_m=20.0,
    draft_m=6.0,
    water_level_m=-2.0,
    hatch_z_m=12.0,
    row_y_m=(-5.0, 0.0, 5.0),
    row_tiers=(1, 0, 2),
    landing_row=1,
    tier_height_m=H,
    lashing_bridge_height_m=0.0,
    container_y_m=0.0,
)
QUIET = DeckScannerConfig(
    scanner_z_m=40.0, dropout_probability=0.0, spurious_probability=0.0, range_noise_std_m=0.0
)
HIGH = 1.0e3  # the container far above the scanner: out of the way


def _scanner(half_fan_deg: float, cfg: DeckScannerConfig = QUIET, **kw) -> DeckScanner:
    """Three rays: ``-half_fan_deg``, 0 and ``+half_fan_deg`` from the vertical."""
    cfg = dataclasses.replace(cfg, n_rays=3, fan_rad=math.radians(2.0 * half_fan_deg))
    return DeckScanner(cfg, GEO, dt_s=0.001, duration_s=10.0, seed=0, **kw)


def test_points_at_rest_are_the_tops_under_the_rays() -> None:
    sc = _scanner(5.0)
    r = sc.ranges_m(0, 0.0, 0.0, HIGH)[[1, 2, 0]]  # 0, +5, -5 deg
    hatch = -2.0 + (12.0 - 6.0)  # 4 m above the gantry base
    # straight down: the landing row's hatch cover
    assert r[0] == pytest.approx(40.0 - hatch, abs=1e-9)
    # 5 deg to port: 36 m down is y = 3.15 m, short of the 2-tier row (from 3.78 m): the hatch
    assert r[1] == pytest.approx((40.0 - hatch) / math.cos(math.radians(5.0)), abs=1e-9)
    # 9 deg to port hits the 2-tier row's top (y = (40 - 9.182) tan 9 = 4.88 m)
    r9 = _scanner(9.0).ranges_m(0, 0.0, 0.0, HIGH)[2:]
    top = hatch + 2 * H
    assert r9[0] == pytest.approx((40.0 - top) / math.cos(math.radians(9.0)), abs=1e-9)


def test_heel_and_heave_move_the_points_as_the_plant_moves_the_deck() -> None:
    """Straight down onto the hatch at heel phi and heave s: the hatch line through the crane
    frame's y = 0 lies at -2 - s + 6/cos(phi) (the deck rotated about the centreline at the
    waterline)."""
    phi, s = math.radians(3.0), 0.25
    scan = _scanner(1.0).scan_sample(0, phi, s, HIGH)
    assert scan.y_m[1] == pytest.approx(0.0, abs=1e-12)
    assert scan.z_m[1] == pytest.approx(-2.0 - s + 6.0 / math.cos(phi), abs=1e-9)
    # a ray onto the 1-tier row at y = -5: its top line is z = 12 + H in ship axes
    a = math.radians(-8.0)
    scan = _scanner(8.0).scan_sample(0, phi, s, HIGH)
    y, z = scan.y_m[0], scan.z_m[0]  # the ray at -8 deg
    # back to ship axes by hand: the point lies on the top (z_ship = 12 + H)
    c, sn = math.cos(phi), math.sin(phi)
    dz = z - (-2.0 - s)
    assert -sn * y + c * dz + 6.0 == pytest.approx(12.0 + H, abs=1e-9)
    assert y == pytest.approx(-(40.0 - z) * math.tan(-a), abs=1e-9)


def test_the_container_and_the_spreader_occlude_the_rays_under_them() -> None:
    zc = 10.0  # container bottom above the gantry base
    r = np.concatenate(
        [_scanner(2.2).ranges_m(0, 0.0, 0.0, zc)[1:], _scanner(5.0).ranges_m(0, 0.0, 0.0, zc)[2:]]
    )  # 0, 2.2 and 5 deg
    assert r[0] == pytest.approx(40.0 - (zc + H + 0.6), abs=1e-9)  # the spreader's top
    # 2.2 deg: y = 40*tan(2.2) - ... passes the spreader (1.25 m) at y = 1.03 m: the spreader
    y_at = (40.0 - zc - H - 0.6) * math.tan(math.radians(2.2))
    assert y_at < 1.25 and r[1] == pytest.approx(r[0] / math.cos(math.radians(2.2)), abs=1e-9)
    # 5 deg clears the spreader (3.3 m out at its top) and hits the container's side? no: it
    # is outside the container's half width (1.22 m) all the way down: the hatch
    assert r[2] == pytest.approx(36.0 / math.cos(math.radians(5.0)), abs=1e-9)
    assert CONTAINER_WIDTH_M / 2 < 27.0 * math.tan(math.radians(5.0))


def test_rays_past_the_ship_return_nothing() -> None:
    r = _scanner(60.0).ranges_m(0, 0.0, 0.0, HIGH)
    assert np.all(np.isnan(r[[0, 2]])) and np.isfinite(r[1])


def test_noise_dropouts_and_spurious_returns_as_configured_and_seeded() -> None:
    cfg = dataclasses.replace(
        QUIET, range_noise_std_m=0.008, dropout_probability=0.05, spurious_probability=0.03
    )
    a = DeckScanner(cfg, GEO, dt_s=0.001, duration_s=200.0, seed=4)
    b = DeckScanner(cfg, GEO, dt_s=0.001, duration_s=200.0, seed=4)
    clean = DeckScanner(QUIET, GEO, dt_s=0.001, duration_s=200.0, seed=4).ranges_m(
        0, 0.0, 0.0, HIGH
    )
    r = np.array([a.ranges_m(n, 0.0, 0.0, HIGH) for n in range(4000)])
    assert np.array_equal(r[:50], [b.ranges_m(n, 0.0, 0.0, HIGH) for n in range(50)], True)
    hit = np.isfinite(clean)
    dev = r[:, hit] - clean[hit]
    missing = np.isnan(dev)
    assert abs(missing.mean() - 0.05) < 0.006
    short = dev < -0.1  # spurious: 5-100 % of the range
    assert abs(short.mean() - 0.03 * 0.95) < 0.005
    good = dev[~missing & ~short]
    assert abs(good.std() - 0.008) < 0.0004 and abs(good.mean()) < 0.0003


def test_scans_are_delivered_after_their_latency_stamped_when_taken() -> None:
    cfg = dataclasses.replace(QUIET, rate_hz=20.0, latency_s=0.03)
    sc = DeckScanner(cfg, GEO, dt_s=0.001, duration_s=2.0, seed=0)
    hist = {k: np.zeros(2001) for k in ("heel_rad", "heave_m")}
    hist["container_z_m"] = np.full(2001, HIGH)
    hist["heave_m"][:] = np.arange(2001) * 0.001  # heave = t: tells which step was seen
    for step, stamp in ((0, 0.0), (79, 0.0), (80, 0.05), (1000, 0.95)):
        scan = sc.scan(step, hist)
        assert scan.time_s == pytest.approx(stamp)
        down = np.nanargmin(np.abs(scan.y_m))
        assert scan.z_m[down] == pytest.approx(4.0 - stamp, abs=1e-6)


def _hist(n: int = 3001) -> dict[str, np.ndarray]:
    return {
        "heel_rad": np.zeros(n),
        "heave_m": np.zeros(n),
        "container_z_m": np.full(n, HIGH),
    }


def test_scanner_faults_lost_frozen_biased_and_a_stack_changing() -> None:
    hist = _hist()
    f = FaultConfig(
        scanner_lost_start_s=1.0,
        scanner_lost_duration_s=0.5,
        scanner_freeze_start_s=2.0,
        scanner_freeze_duration_s=0.5,
    )
    sc = DeckScanner(QUIET, GEO, dt_s=0.001, duration_s=3.0, seed=0, faults=f)
    assert np.isfinite(sc.scan(900, hist).z_m).any()
    assert np.all(np.isnan(sc.scan(1200, hist).z_m))
    before = sc.scan(1990, hist)
    hist["heave_m"][:] = 0.5  # the ship moves; the frozen scanner does not see it
    frozen = sc.scan(2300, hist)
    assert frozen.time_s > before.time_s and np.array_equal(frozen.z_m, before.z_m, True)
    assert sc.counts["scanner_lost"] == 1 and sc.counts["scanner_frozen"] == 1
    assert not np.array_equal(sc.scan(2600, hist).z_m, before.z_m, True)

    clean = DeckScanner(QUIET, GEO, dt_s=0.001, duration_s=3.0, seed=0)
    bias = FaultConfig(scanner_bias_start_s=0.0, scanner_range_bias_m=0.3)
    biased = DeckScanner(QUIET, GEO, dt_s=0.001, duration_s=3.0, seed=0, faults=bias)
    d = biased.ranges_m(0, 0.0, 0.0, HIGH) - clean.ranges_m(0, 0.0, 0.0, HIGH)
    assert np.allclose(d[np.isfinite(d)], 0.3)
    tilt = fault_config_from_dict({"scanner_bias_start_s": 0.0, "scanner_tilt_bias_deg": 1.0})
    assert tilt.scanner_tilt_bias_rad == pytest.approx(math.radians(1.0))
    tilted = _scanner(2.0, faults=tilt)
    # the true ray 1 deg to port, reported straight down: the range to the hatch 36/cos(1 deg)
    assert tilted.ranges_m(0, 0.0, 0.0, HIGH)[1] == pytest.approx(
        36.0 / math.cos(math.radians(1.0)), abs=1e-9
    )

    stack = FaultConfig(scanner_stack_change_s=1.0, scanner_stack_row=1, scanner_stack_tiers=-1)
    sc = _scanner(9.0, faults=stack)  # the ray at +9 deg onto the 2-tier row at +5 m
    r0, r1 = sc.ranges_m(0, 0.0, 0.0, HIGH)[2], sc.ranges_m(25, 0.0, 0.0, HIGH)[2]
    c = math.cos(math.radians(9.0))
    assert r1 - r0 == pytest.approx(H / c, abs=1e-9)  # one box fewer


def test_the_fit_recovers_the_plant_pose_from_sim_scans() -> None:
    """Noise-free sim scans of the paper's bay, the container hanging over the landing row:
    the fit gives the pose the scans were taken at (within a few micro-radians: the rays hit
    the stacks' sides near their corners differently at each pose)."""
    sc = load_scenario("paper")
    cfg = dataclasses.replace(
        sc.deck_scanner, range_noise_std_m=0.0, dropout_probability=0.0, spurious_probability=0.0
    )
    scanner = DeckScanner(cfg, deck_geometry(sc, cfg), dt_s=0.001, duration_s=10.0, seed=0)
    fc = DeckScanFitConfig()
    ref = scanner.scan_sample(0, 0.026, 0.0, 20.0)
    prof = learn_profile(
        [(ref.y_m, ref.z_m)], config=fc, pivot_y_m=0.0, pivot_z_m=-2.5, heel_rad=0.026
    )
    for heel, heave, zc in ((0.03, 0.05, 10.0), (0.01, -0.04, 4.6), (0.045, 0.2, 6.0)):
        s = scanner.scan_sample(1, heel, heave, zc)
        fit = fit_scan(prof, s.y_m, s.z_m, config=fc, initial=(0.026, 0.0))
        assert fit.quality is ScanQuality.OK
        assert abs(fit.heel_rad - heel) < 2e-5 and abs(fit.heave_m - heave) < 2e-4


def test_scenario_table_defaults_and_errors() -> None:
    sc = load_scenario("paper")
    assert sc.deck_scanner == DeckScannerConfig()
    assert 10 <= sc.deck_scanner.n_rays <= 40 and 20.0 <= sc.deck_scanner.rate_hz <= 50.0
    geo = deck_geometry(sc)
    assert geo.row_tiers[geo.landing_row] == 0 and geo.row_y_m[geo.landing_row] == 8.8
    doc = {"container": {"y_m": 8.8, "surface_height_m": 13.5}}
    custom = scenario_from_dict({**doc, "deck_scanner": {"n_rays": 20, "fan_deg": 30.0}})
    assert custom.deck_scanner.n_rays == 20
    assert custom.deck_scanner.fan_rad == pytest.approx(math.radians(30.0))
    with pytest.raises(ConfigError, match=r"deck_scanner\.n_rays: 2 .*\[3, 200\]"):
        scenario_from_dict({**doc, "deck_scanner": {"n_rays": 2}})
    with pytest.raises(ConfigError, match=r"deck_scanner\.nope: unknown key"):
        scenario_from_dict({**doc, "deck_scanner": {"nope": 1}})
    with pytest.raises(ConfigError, match=r"deck_scanner\.scanner_z_m: 10 m"):
        scenario_from_dict({**doc, "deck_scanner": {"scanner_z_m": 10.0, "enabled": True}})
    with pytest.raises(ConfigError, match=r"faults\.scanner_range_bias_m"):
        fault_config_from_dict({"scanner_range_bias_m": 5.0})
    assert deck_scanner(sc).geometry == geo
