"""Heave and pitch hydrostatics, static trim and the deck with heel, trim and sinkage.

Oracles: the box barge's closed forms (KB = T/2, BM = B^2/(12T), BML = L^2/(12T),
TPC = rho*L*B, heave period ``2*pi*sqrt((1 + a)*T/g)``, pitch period
``2*pi*k*L*sqrt((1 + a)/(g*GML))``), the booklet's rules (parallel sinkage w/TPC, trim change
w*d/MCT), a box barge made from a mesh (`ship_model.hull`) against the same closed forms, and
the rotation-matrix deck height against the trimmed draft at the keel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ship_model import (
    G_M_S2,
    ConfigError,
    MotionParams,
    box_hull,
    load_ship,
    ship_from_dict,
    ship_motions,
)


def _kml_doc(box) -> dict:
    """The conftest box's document with its closed-form KML column, KB + L^2/(12T)."""
    doc = box.doc()
    t = np.array(doc["hydrostatics"]["draft_m"])
    doc["hydrostatics"]["kml_m"] = [float(v) for v in t / 2.0 + box.length_m**2 / (12.0 * t)]
    return doc


@pytest.fixture(scope="module")
def kml_box(box):
    return ship_from_dict(_kml_doc(box))


def _gml(box, t: float, kg: float) -> float:
    return t / 2.0 + box.length_m**2 / (12.0 * t) - kg


def test_box_hydrostatic_coefficients_closed_forms(box, kml_box) -> None:
    t, L, B = box.draft_m, box.length_m, box.breadth_m
    assert kml_box.kb_m == pytest.approx(t / 2.0, rel=1e-12)
    assert kml_box.km_m - kml_box.kb_m == pytest.approx(B**2 / (12.0 * t), rel=1e-12)
    assert kml_box.bml_m == pytest.approx(L**2 / (12.0 * t), rel=1e-12)
    assert kml_box.gml_m == pytest.approx(_gml(box, t, box.kg_m), rel=1e-12)
    assert kml_box.tpc_kg_m == pytest.approx(box.rho * L * B, rel=1e-12)
    assert kml_box.heave_stiffness_n_m == pytest.approx(box.rho * G_M_S2 * L * B, rel=1e-12)
    delta = box.displacement_kg()
    assert kml_box.mct_kg_m_per_cm == pytest.approx(
        delta * _gml(box, t, box.kg_m) / (100.0 * L), rel=1e-12
    )
    assert kml_box.static_trim_rad == 0.0  # LCG = LCB = L/2


@pytest.mark.parametrize("a_h", [0.0, 1.0])
def test_box_heave_and_pitch_periods(box, kml_box, a_h: float) -> None:
    p = MotionParams(heave_added_mass_fraction=a_h, pitch_added_inertia_fraction=a_h)
    m = ship_motions(kml_box, p)
    t, L = box.draft_m, box.length_m
    assert m.heave_period_s == pytest.approx(
        2.0 * math.pi * math.sqrt((1.0 + a_h) * t / G_M_S2), rel=1e-12
    )
    k = p.pitch_gyration_fraction * L
    assert m.pitch_period_s == pytest.approx(
        2.0 * math.pi * k * math.sqrt((1.0 + a_h) / (G_M_S2 * _gml(box, t, box.kg_m))), rel=1e-12
    )
    assert m.heave_damping_ratio == pytest.approx(p.heave_damping_ratio, rel=1e-12)
    assert m.pitch_damping_ratio == pytest.approx(p.pitch_damping_ratio, rel=1e-12)


@pytest.mark.parametrize("mass_t", [-50.0, 36.0, 250.0])
def test_parallel_sinkage_is_w_over_tpc_at_the_lcf(box, kml_box, mass_t: float) -> None:
    w = mass_t * 1000.0
    loaded = kml_box.add_mass(w, kml_box.lcf_m, 0.0, 10.0)
    # a box's waterplane does not change with draft: the first-order rule is exact
    assert loaded.draft_m - kml_box.draft_m == pytest.approx(w / kml_box.tpc_kg_m, rel=1e-9)
    assert kml_box.sinkage_m(w) == pytest.approx(w / (box.rho * box.length_m * box.breadth_m))
    assert loaded.static_trim_rad == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize(("mass_t", "x_m"), [(36.0, 90.0), (36.0, 5.0), (-80.0, 70.0)])
def test_trim_change_is_w_d_over_mct(kml_box, mass_t: float, x_m: float) -> None:
    w = mass_t * 1000.0
    loaded = kml_box.add_mass(w, x_m, 2.0, 12.0)
    trim_cm = w * (x_m - kml_box.lcf_m) / loaded.mct_kg_m_per_cm
    assert math.tan(loaded.static_trim_rad) * kml_box.length_m * 100.0 == pytest.approx(
        trim_cm, rel=1e-9
    )
    assert np.sign(loaded.static_trim_rad) == np.sign(w * (x_m - kml_box.lcf_m))  # bow down
    # the static response of the pitch oscillator is the same trim, to first order
    sink, trim = ship_motions(kml_box).static_response(w * G_M_S2, x_m)
    assert trim == pytest.approx(loaded.static_trim_rad, rel=abs(w) / kml_box.displacement_kg * 3)
    assert sink == pytest.approx(w / kml_box.tpc_kg_m, rel=1e-12)


def test_draft_and_deck_with_heel_trim_and_sinkage(kml_box) -> None:
    loaded = kml_box.add_mass(200e3, 95.0, 0.0, 12.0)
    theta = loaded.static_trim_rad
    assert theta > 0.0
    xs = np.array([0.0, loaded.lcf_m, 100.0])
    drafts = loaded.draft_at_m(xs)
    assert drafts[1] == pytest.approx(loaded.draft_m, abs=1e-12)
    assert drafts[2] - drafts[0] == pytest.approx(100.0 * math.tan(theta), rel=1e-12)
    # the keel's height under the rotation about the LCF is minus the trimmed draft, to
    # second order in the trim: T*(1 - cos(theta)) + |x - LCF|*(tan(theta) - sin(theta))
    keel = np.stack([xs, np.zeros(3), np.zeros(3)], axis=1)
    z = loaded.deck_elevation_m(keel, 0.0, water_level_m=-2.0, trim_rad=theta)
    bound = loaded.draft_m * (1.0 - math.cos(theta)) + np.abs(xs - loaded.lcf_m) * (
        math.tan(theta) - math.sin(theta)
    )
    assert np.all(np.abs(z - (-2.0 - drafts)) <= bound + 1e-12)
    assert np.max(bound) < 1e-3
    # heel and heave on top: a port deck edge goes up with heel, everything down with sinkage
    edge = [95.0, 5.0, 18.0]
    z0 = loaded.deck_elevation_m(edge, 0.0, trim_rad=theta)
    z1 = loaded.deck_elevation_m(edge, 0.01, trim_rad=theta, sinkage_m=0.02)
    dz = math.cos(theta) * ((18.0 - loaded.draft_m) * (math.cos(0.01) - 1.0) + 5.0 * math.sin(0.01))
    assert z1 - z0 == pytest.approx(dz - 0.02, rel=1e-12)


def test_mesh_box_barge_agrees_with_closed_forms(tmp_path) -> None:
    L, B, D, T, KG = 100.0, 10.0, 18.0, 9.0, 4.6
    rho = 1025.0
    hull = box_hull(L, B, D)
    path = tmp_path / "box.toml"
    disp_t = rho * L * B * T / 1000.0
    hull.to_ship_toml(
        path,
        name="mesh box",
        condition={"displacement_t": disp_t, "kg_m": KG, "lcg_m": L / 2.0},
        drafts_m=np.linspace(7.0, 11.0, 9),
        displacements_kg=rho * L * B * np.array([8.7, 9.0, 9.3]),
        heels_deg=np.arange(0.0, 61.0, 10.0),
    )
    ship = load_ship(path)
    gml = T / 2.0 + L**2 / (12.0 * T) - KG
    # the ship file holds KB and KML to 1e-4 and 1e-3 m
    assert ship.bml_m == pytest.approx(L**2 / (12.0 * T), abs=1e-3)
    assert ship.gml_m == pytest.approx(gml, abs=1e-3)
    assert ship.lcf_m == pytest.approx(L / 2.0, abs=1e-4)
    assert ship.mct_kg_m_per_cm == pytest.approx(rho * L * B * T * gml / (100.0 * L), rel=2e-5)
    m = ship_motions(ship, MotionParams(heave_added_mass_fraction=1.0))
    assert m.heave_period_s == pytest.approx(2.0 * math.pi * math.sqrt(2.0 * T / G_M_S2), rel=1e-6)
    loaded = ship.add_mass(36e3, 90.0, 0.0, 20.0)
    trim_cm = 36e3 * (90.0 - L / 2.0) / loaded.mct_kg_m_per_cm
    assert math.tan(loaded.static_trim_rad) * L * 100.0 == pytest.approx(trim_cm, rel=1e-5)
    phi = np.radians([5.0, 15.0, 25.0])
    gm = T / 2.0 + B**2 / (12.0 * T) - KG
    wall = np.sin(phi) * (gm + 0.5 * B**2 / (12.0 * T) * np.tan(phi) ** 2)
    np.testing.assert_allclose(ship.gz_m(phi), wall, atol=2e-3)  # spline over 10 deg steps


def test_b354_figures_of_the_issue() -> None:
    """A 36 t box 50 m from the LCF trims the 140 m ship by centimetres at her ends, and
    each box sinks her by about a centimetre (the issue's claims, from the bundled data)."""
    ship = load_ship("b354")
    loaded = ship.add_mass(36e3, ship.lcf_m + 50.0, 0.0, 13.5)
    ends_m = float(np.ptp(loaded.draft_at_m([0.0, ship.length_m])))
    assert 0.02 < ends_m < 0.2
    assert 0.005 < loaded.draft_m - ship.draft_m < 0.02


def test_missing_kml_and_bad_motion_params_raise(box) -> None:
    ship = ship_from_dict(box.doc())
    assert ship.gml_m is None
    with pytest.raises(ConfigError, match="kml_m"):
        ship_motions(ship)
    with pytest.raises(ConfigError, match="kml_m"):
        _ = ship.add_mass(10e3, 80.0, 0.0, 10.0).static_trim_rad
    with pytest.raises(ConfigError, match=r"motion\.pitch_gyration_fraction"):
        MotionParams(pitch_gyration_fraction=0.0)
    with pytest.raises(ConfigError, match=r"motion\.heave_damping_ratio"):
        MotionParams(heave_damping_ratio=-0.1)
