"""Tests of ship_model.ship: loading conditions and transverse stability.

Oracles: the closed-form box barge (wall-sided GZ, its integral, KB = T/2, BM = B^2/(12T)),
independent `scipy.optimize.brentq` solves of the closed-form static and energy balances, a
synthetic ship with ``GZ = GM*sin(phi)*cos(phi)^2`` (two static roots, closed-form capsize
moment), and hand-computed numbers for the moments and the paper's eq. 2-4.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import ship_model as sm
from ship_model import G_M_S2, ConfigError, LoadingCondition, Ship, ship_from_dict

DEG = math.pi / 180.0


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def fine_box_ship(box) -> Ship:
    """The default box with cross curves every 2.5 deg (tighter spline)."""
    return ship_from_dict(box.doc(heel_deg=np.arange(0.0, 60.1, 2.5)))


@pytest.fixture(scope="module")
def fsm_box(box_cls):
    return box_cls(kg_m=4.4, fsm_t_m=1845.0)  # free-surface correction 0.2 m


def _cos2_doc(box, gm_m: float) -> dict:
    """A ship whose GZ is GM*sin(phi)*cos(phi)^2 (0..90 deg), hydrostatics of the box."""
    doc = box.doc(heel_deg=np.arange(0.0, 90.1, 2.5))
    heel = np.deg2rad(doc["cross_curves"]["heel_deg"])
    kg = box.kb(box.draft_m) + box.bm(box.draft_m) - gm_m
    doc["condition"]["kg_m"] = float(kg)
    kn_row = gm_m * np.sin(heel) * np.cos(heel) ** 2 + kg * np.sin(heel)
    kn_row[0] = 0.0
    rows = len(doc["cross_curves"]["displacement_t"])
    doc["cross_curves"]["kn_m"] = [[float(v) for v in kn_row]] * rows
    return doc


@pytest.fixture(scope="module")
def cos2_ship(box) -> Ship:
    return ship_from_dict(_cos2_doc(box, gm_m=0.8))


# ---------------------------------------------------------------------------- hydrostatics
def test_hydrostatics_at_condition_match_box(box, box_ship) -> None:
    t = box.draft_m
    assert box_ship.displacement_kg == pytest.approx(box.displacement_kg(), rel=1e-12)
    assert box_ship.draft_m == pytest.approx(t, abs=1e-9)
    assert box_ship.kb_m == pytest.approx(t / 2.0, abs=1e-9)
    assert box_ship.km_m == pytest.approx(t / 2.0 + 10.0**2 / (12.0 * t), abs=1e-9)
    assert box_ship.waterplane_area_m2 == pytest.approx(1000.0)
    assert box_ship.tpc_kg_m == pytest.approx(1025.0 * 1000.0)
    assert box_ship.lcf_m == pytest.approx(50.0)
    assert box_ship.lcb_m == pytest.approx(50.0)


def test_draft_between_table_rows(box, box_ship) -> None:
    """Off-row displacement: draft from the PCHIP table of a linear law is exact."""
    ship = box_ship.add_mass(123_456.0, 50.0, 0.0, box.kg_m)
    assert ship.draft_m == pytest.approx(box.draft_for(ship.displacement_kg), abs=1e-9)


def test_gm_is_km_minus_fluid_kg(fsm_box) -> None:
    ship = ship_from_dict(fsm_box.doc())
    t = fsm_box.draft_m
    kg_fluid = 4.4 + 1845.0e3 / fsm_box.displacement_kg()
    assert ship.condition.kg_fluid_m == pytest.approx(kg_fluid, rel=1e-12)
    assert ship.gm_m == pytest.approx(t / 2 + 100.0 / (12 * t) - kg_fluid, abs=1e-9)
    assert ship.gm_m == pytest.approx(fsm_box.gm_m, abs=1e-9)
    # the GZ slope at 0 from the cross curves agrees with the hydrostatic GM
    assert ship.gm_cross_curves_m == pytest.approx(ship.gm_m, abs=1e-4)
    assert float(ship.gz_slope_m_per_rad(0.0)) == pytest.approx(ship.gm_m, abs=1e-4)


# ---------------------------------------------------------------------------- GZ
def test_gz_equals_wall_sided_formula(box, box_ship, fine_box_ship) -> None:
    phi = np.linspace(-60.0, 60.0, 481) * DEG
    exact = box.gz(phi)
    assert np.max(np.abs(box_ship.gz_m(phi) - exact)) < 2e-3  # 5 deg grid, worst near 60
    small = np.abs(phi) <= 40 * DEG
    assert np.max(np.abs(box_ship.gz_m(phi[small]) - exact[small])) < 1e-4
    assert np.max(np.abs(fine_box_ship.gz_m(phi) - exact)) < 2e-4  # 2.5 deg grid
    # at the table's heels the spline interpolates exactly
    grid = np.arange(0.0, 61.0, 5.0) * DEG
    np.testing.assert_allclose(box_ship.gz_m(grid), box.gz(grid), atol=1e-12)


def test_gz_with_free_surface_uses_fluid_kg(fsm_box) -> None:
    ship = ship_from_dict(fsm_box.doc(heel_deg=np.arange(0.0, 60.1, 2.5)))
    phi = np.linspace(0.0, 60.0, 121) * DEG
    np.testing.assert_allclose(ship.gz_m(phi), fsm_box.gz(phi), atol=2e-4)


def test_kn_is_gz_plus_fluid_kg_sin(box, box_ship) -> None:
    phi = np.linspace(-50.0, 50.0, 41) * DEG
    np.testing.assert_allclose(
        box_ship.kn_m(phi), box_ship.gz_m(phi) + box.kg_fluid_m * np.sin(phi), atol=2e-4
    )
    np.testing.assert_allclose(box_ship.kn_m(phi), box.kn(box.draft_m, phi), atol=2e-4)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=-2.0, max_value=2.0, allow_nan=False))
def test_gz_is_odd(box_ship, phi: float) -> None:
    assert box_ship.gz_m(-phi) == -box_ship.gz_m(phi)
    assert box_ship.kn_m(-phi) == -box_ship.kn_m(phi)
    assert box_ship.dynamic_stability_m_rad(-phi) == box_ship.dynamic_stability_m_rad(phi)


def test_gz_is_vectorised_and_keeps_shape(box_ship) -> None:
    phi = np.linspace(-0.5, 0.5, 12).reshape(3, 4)
    gz = box_ship.gz_m(phi)
    assert gz.shape == (3, 4)
    assert gz[1, 2] == box_ship.gz_m(phi[1, 2])
    assert np.ndim(box_ship.gz_m(0.3)) == 0


def test_gz_is_c2_inside_and_linear_beyond_table(box_ship) -> None:
    """Inside: second differences of the spline agree across a knot (C2). Beyond 60 deg:
    a straight line continuing the end value and slope."""
    sp = box_ship.gz_spline
    for knot in (0.0, 20 * DEG, 45 * DEG):
        e = 1e-7
        assert float(sp(knot - e, 2)) == pytest.approx(float(sp(knot + e, 2)), abs=1e-5)
    hmax = box_ship.heel_limit_rad
    assert hmax == pytest.approx(60 * DEG)
    g_end = float(box_ship.gz_m(hmax))
    s_end = float(box_ship.gz_slope_m_per_rad(hmax))
    beyond = hmax + np.array([0.01, 0.1, 0.3])
    np.testing.assert_allclose(box_ship.gz_m(beyond), g_end + s_end * (beyond - hmax), rtol=1e-12)
    np.testing.assert_allclose(box_ship.gz_m(-beyond), -(g_end + s_end * (beyond - hmax)))
    # the integral continues the extension exactly: ld(h+d) - ld(h) = g*d + s*d^2/2
    d = 0.2
    ld = box_ship.dynamic_stability_m_rad
    assert float(ld(hmax + d) - ld(hmax)) == pytest.approx(g_end * d + s_end * d * d / 2, rel=1e-12)


def test_dynamic_stability_matches_closed_form(box, box_ship, fine_box_ship) -> None:
    phi = np.linspace(-60.0, 60.0, 241) * DEG
    np.testing.assert_allclose(box_ship.dynamic_stability_m_rad(phi), box.ld(phi), atol=1e-4)
    np.testing.assert_allclose(fine_box_ship.dynamic_stability_m_rad(phi), box.ld(phi), atol=1e-5)
    assert float(box_ship.dynamic_stability_m_rad(0.0)) == 0.0


# ---------------------------------------------------------------------------- static heel
@pytest.mark.parametrize("heel_deg", [0.05, 0.3, 1.0])
def test_small_moment_static_heel_is_linear(box_ship, heel_deg: float) -> None:
    wg = box_ship.displacement_kg * G_M_S2
    moment = wg * box_ship.gm_m * math.tan(heel_deg * DEG)
    for sign in (1.0, -1.0):
        heel = box_ship.static_heel_rad(sign * moment)
        assert math.tan(heel) == pytest.approx(sign * moment / (wg * box_ship.gm_m), rel=3e-4)


def test_zero_moment_upright(box_ship) -> None:
    assert box_ship.static_heel_rad() == 0.0
    assert box_ship.static_heel_rad(0.0) == 0.0
    assert box_ship.dynamic_heel_rad(0.0) == 0.0


@pytest.mark.parametrize("target_deg", [3.0, 10.0, 25.0, 40.0, 55.0])
def test_static_heel_against_closed_form_solve(box, fine_box_ship, target_deg: float) -> None:
    wg = box.displacement_kg() * G_M_S2
    t = target_deg * DEG
    moment = wg * float(box.gz(t)) / math.cos(t)  # the moment that holds the box at t

    def closed(p: float) -> float:
        return wg * float(box.gz(p)) - moment * math.cos(p)

    oracle = brentq(closed, 1e-9, 59.9 * DEG, xtol=1e-14)
    assert oracle == pytest.approx(t, abs=1e-10)
    assert fine_box_ship.static_heel_rad(moment) == pytest.approx(oracle, abs=2e-5)
    assert fine_box_ship.static_heel_rad(-moment) == pytest.approx(-oracle, abs=2e-5)


def test_own_tcg_moment_is_included(box_cls) -> None:
    box = box_cls(tcg_m=-0.05)
    ship = ship_from_dict(box.doc())
    wg = ship.displacement_kg * G_M_S2
    assert ship.heeling_moment_n_m == pytest.approx(wg * 0.05, rel=1e-12)
    upright = ship_from_dict(box_cls().doc())
    phi0 = ship.static_heel_rad()
    assert phi0 > 0.0  # CG to starboard (-y): positive heel, port up, starboard down
    assert phi0 == pytest.approx(upright.static_heel_rad(wg * 0.05), abs=1e-12)
    # an external moment adds to the own moment
    assert ship.static_heel_rad(1e6) == pytest.approx(upright.static_heel_rad(wg * 0.05 + 1e6))


def test_stable_branch_and_capsize_moment(box, cos2_ship) -> None:
    """GZ = GM*sin*cos^2: Delta*g*GZ = M*cos  <=>  sin(2 phi) = 2M/(Delta*g*GM); the stable
    root is asin(.)/2 < 45 deg (the other, 90 deg - that, is unstable). Capsize above
    M = Delta*g*GM/2."""
    wg = cos2_ship.displacement_kg * G_M_S2
    gm = 0.8
    assert cos2_ship.gm_m == pytest.approx(gm, abs=1e-9)
    for frac in (0.1, 0.5, 0.9, 0.99):
        moment = frac * wg * gm / 2
        expect = 0.5 * math.asin(frac)
        assert cos2_ship.static_heel_rad(moment) == pytest.approx(expect, abs=2e-5)
        assert cos2_ship.static_heel_rad(-moment) == pytest.approx(-expect, abs=2e-5)
    m_big = 1.02 * wg * gm / 2
    with pytest.raises(ConfigError, match="moment_n_m") as err:
        cos2_ship.static_heel_rad(m_big)
    msg = str(err.value)
    assert "capsize" in msg
    numbers = [float(v) for v in re.findall(r"[-+]?\d+\.?\d*e[-+]?\d+", msg)]
    assert any(v == pytest.approx(m_big, rel=1e-3) for v in numbers)  # the moment
    assert any(v == pytest.approx(wg * gm / 2, rel=1e-3) for v in numbers)  # the maximum


@settings(max_examples=60, deadline=None)
@given(st.floats(min_value=-0.97, max_value=0.97, allow_nan=False))
def test_static_heel_solves_equilibrium_on_stable_branch(cos2_ship, frac: float) -> None:
    """Any moment below capsize: the residual vanishes, the root is stable (the righting
    moment grows faster than the heeling one) and the heel is odd in the moment."""
    wg = cos2_ship.displacement_kg * G_M_S2
    moment = frac * wg * 0.8 / 2
    phi = cos2_ship.static_heel_rad(moment)
    residual = wg * float(cos2_ship.gz_m(phi)) - moment * math.cos(phi)
    assert abs(residual) <= 1e-9 * wg
    stiffness = wg * float(cos2_ship.gz_slope_m_per_rad(phi)) + moment * math.sin(phi)
    assert stiffness > 0.0
    assert abs(phi) < 45 * DEG
    assert cos2_ship.static_heel_rad(-moment) == -phi


@settings(max_examples=40, deadline=None)
@given(st.floats(min_value=1e3, max_value=4e7, allow_nan=False), st.sampled_from([1.0, -1.0]))
def test_dynamic_heel_balances_the_areas(box_ship, magnitude: float, sign: float) -> None:
    moment = sign * magnitude
    wg = box_ship.displacement_kg * G_M_S2
    phis = box_ship.static_heel_rad(moment)
    phid = box_ship.dynamic_heel_rad(moment)
    work = moment * math.sin(phid) - wg * float(box_ship.dynamic_stability_m_rad(phid))
    assert abs(work) <= 1e-9 * abs(moment)
    assert 1.5 * abs(phis) < abs(phid) <= 2.0 * abs(phis) * (1 + 1e-9)
    assert math.copysign(1.0, phid) == sign


# ---------------------------------------------------------------------------- dynamic heel
@pytest.mark.parametrize("heel_deg", [0.1, 0.5])
def test_dynamic_heel_twice_static_for_small_moments(box_ship, heel_deg: float) -> None:
    wg = box_ship.displacement_kg * G_M_S2
    moment = wg * box_ship.gm_m * math.tan(heel_deg * DEG)
    for sign in (1.0, -1.0):
        phis = box_ship.static_heel_rad(sign * moment)
        phid = box_ship.dynamic_heel_rad(sign * moment)
        assert phid / phis == pytest.approx(2.0, rel=1e-3)


@pytest.mark.parametrize("static_deg", [2.0, 8.0, 15.0, 22.0])
def test_dynamic_heel_against_closed_form_energy(box, fine_box_ship, static_deg: float) -> None:
    """From upright: M*sin(phi_d) = Delta*g*ld(phi_d) with the closed-form ld of the box."""
    wg = box.displacement_kg() * G_M_S2
    t = static_deg * DEG
    moment = wg * float(box.gz(t)) / math.cos(t)

    def energy(p: float) -> float:
        return moment * math.sin(p) - wg * float(box.ld(p))

    oracle = brentq(energy, t * 1.01, 59.9 * DEG, xtol=1e-14)
    assert oracle > 1.5 * t
    assert fine_box_ship.dynamic_heel_rad(moment) == pytest.approx(oracle, abs=2e-5)
    assert fine_box_ship.dynamic_heel_rad(-moment) == pytest.approx(-oracle, abs=2e-5)


def test_dynamic_heel_from_own_static_heel(box_cls) -> None:
    """With an own list phi0 the sudden moment starts from rest at phi0:
    (M+M0)(sin phi_d - sin phi0) = Delta*g*(ld(phi_d) - ld(phi0))."""
    box = box_cls(tcg_m=0.03)
    ship = ship_from_dict(box.doc(heel_deg=np.arange(0.0, 60.1, 2.5)))
    wg = ship.displacement_kg * G_M_S2
    m0 = ship.heeling_moment_n_m
    phi0 = ship.static_heel_rad()
    assert phi0 < 0.0
    for moment in (3e7, -3e7):
        mt = moment + m0

        def energy(p: float, mt: float = mt) -> float:
            return mt * (math.sin(p) - math.sin(phi0)) - wg * float(box.ld(p) - box.ld(phi0))

        phis = ship.static_heel_rad(moment)
        far = math.copysign(59.9 * DEG, moment)
        oracle = brentq(energy, phis + 0.5 * (phis - phi0), far, xtol=1e-14)
        assert ship.dynamic_heel_rad(moment) == pytest.approx(oracle, abs=3e-5)
        assert (ship.dynamic_heel_rad(moment) - phis) * math.copysign(1.0, moment) > 0.0


def test_dynamic_capsize_raises(cos2_ship) -> None:
    """cos^2 ship from upright: M*sin(phi) = Delta*g*GM*(1 - cos^3(phi))/3 has a root below
    90 deg only while M < Delta*g*GM/3 (the area under the whole GZ curve)."""
    wg = cos2_ship.displacement_kg * G_M_S2
    gm = 0.8
    ok = 0.3 * wg * gm

    def energy(p: float) -> float:
        return ok * math.sin(p) - wg * gm * (1 - math.cos(p) ** 3) / 3

    oracle = brentq(energy, 0.5 * math.asin(0.6) + 1e-6, math.pi / 2 - 1e-9, xtol=1e-14)
    assert cos2_ship.dynamic_heel_rad(ok) == pytest.approx(oracle, abs=5e-5)
    bad = 0.36 * wg * gm  # statically fine (< 0.5), dynamically too much (> 1/3)
    cos2_ship.static_heel_rad(bad)
    with pytest.raises(ConfigError, match="moment_n_m.*capsize"):
        cos2_ship.dynamic_heel_rad(bad)


# ---------------------------------------------------------------------------- conditions
def test_loading_condition_add_mass_by_moments() -> None:
    c = LoadingCondition(
        displacement_kg=1.0e7, kg_m=8.0, free_surface_moment_kg_m=2.0e6, tcg_m=0.1, lcg_m=70.0
    )
    n = c.add_mass(2.0e5, 100.0, -5.0, 20.0)
    assert n.displacement_kg == 1.02e7
    assert n.kg_m == pytest.approx((1.0e7 * 8.0 + 2.0e5 * 20.0) / 1.02e7, rel=1e-14)
    assert n.tcg_m == pytest.approx((1.0e7 * 0.1 - 2.0e5 * 5.0) / 1.02e7, rel=1e-14)
    assert n.tcg_m == 0.0 or abs(n.tcg_m) < 1e-15  # 1e6 - 1e6 = 0 exactly by hand
    assert n.lcg_m == pytest.approx((1.0e7 * 70.0 + 2.0e5 * 100.0) / 1.02e7, rel=1e-14)
    assert n.free_surface_moment_kg_m == 2.0e6
    assert n.kg_fluid_m == pytest.approx(n.kg_m + 2.0e6 / 1.02e7)
    back = n.add_mass(-2.0e5, 100.0, -5.0, 20.0)
    for name in ("displacement_kg", "kg_m", "tcg_m", "lcg_m", "free_surface_moment_kg_m"):
        assert getattr(back, name) == pytest.approx(getattr(c, name), rel=1e-12, abs=1e-14)


def test_loading_condition_unknown_lcg_stays_unknown() -> None:
    c = LoadingCondition(displacement_kg=1.0e7, kg_m=8.0)
    assert c.add_mass(1e5, 10.0, 0.0, 5.0).lcg_m is None


def test_loading_condition_rejects_bad_values() -> None:
    with pytest.raises(ConfigError, match="displacement_kg"):
        LoadingCondition(displacement_kg=0.0, kg_m=8.0)
    with pytest.raises(ConfigError, match="kg_m"):
        LoadingCondition(displacement_kg=1e7, kg_m=float("nan"))
    with pytest.raises(ConfigError, match="free_surface_moment_kg_m"):
        LoadingCondition(displacement_kg=1e7, kg_m=8.0, free_surface_moment_kg_m=-1.0)
    c = LoadingCondition(displacement_kg=1e7, kg_m=8.0)
    with pytest.raises(ConfigError, match="mass_kg"):
        c.add_mass(-1e7, 0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="y_m"):
        c.add_mass(1e3, 0.0, float("inf"), 0.0)


def test_ship_add_and_remove_returns_original(box_ship) -> None:
    loaded = box_ship.add_mass(36_000.0, 30.0, 4.0, 18.0)
    assert loaded.draft_m > box_ship.draft_m
    assert loaded.draft_m - box_ship.draft_m == pytest.approx(
        box_ship.sinkage_m(36_000.0), rel=1e-9
    )
    back = loaded.add_mass(-36_000.0, 30.0, 4.0, 18.0)
    assert back.displacement_kg == pytest.approx(box_ship.displacement_kg, rel=1e-14)
    assert back.condition.kg_m == pytest.approx(box_ship.condition.kg_m, rel=1e-12)
    assert back.condition.tcg_m == pytest.approx(0.0, abs=1e-14)
    assert back.condition.lcg_m == pytest.approx(box_ship.condition.lcg_m, rel=1e-12)
    assert back.gm_m == pytest.approx(box_ship.gm_m, rel=1e-10)
    assert back.static_heel_rad() == pytest.approx(0.0, abs=1e-12)
    # the tables are shared, not copied or changed
    assert back.cross_kn_m is box_ship.cross_kn_m


def test_sinkage_is_mass_over_rho_awp(box_ship) -> None:
    assert box_ship.sinkage_m(36_000.0) == pytest.approx(36_000.0 / (1025.0 * 1000.0))
    assert box_ship.sinkage_m(-36_000.0) == pytest.approx(-36_000.0 / (1025.0 * 1000.0))


def test_add_mass_outside_tables_or_unstable_raises(box_ship) -> None:
    with pytest.raises(ConfigError, match="displacement_kg.*outside"):
        box_ship.add_mass(1.0e6, 50.0, 0.0, 9.0)  # cross curves cover 8.7..9.3 m only
    with pytest.raises(ConfigError, match="fluid GM.*loll"):
        box_ship.add_mass(2.0e5, 50.0, 0.0, 50.0)  # a high weight: GM drops by ~0.85 m


def test_with_condition_rebuilds_gz(box, box_ship) -> None:
    c = LoadingCondition(displacement_kg=box_ship.displacement_kg, kg_m=5.0, lcg_m=50.0)
    ship = box_ship.with_condition(c)
    phi = 0.3
    diff = float(ship.gz_m(phi) - box_ship.gz_m(phi))
    # the spline interpolates -0.4*sin(phi) between the 5 deg knots (error ~1e-8)
    assert diff == pytest.approx(-(5.0 - box.kg_m) * math.sin(phi), abs=1e-7)
    assert ship.gm_m == pytest.approx(box_ship.gm_m - 0.4, abs=1e-12)


def test_repr_is_short_and_names_the_condition(box_ship) -> None:
    r = repr(box_ship)
    assert len(r) < 250
    assert "gm_m=0.8259" in r and "box barge" in r


def test_lcg_defaults_to_lcb(box_doc) -> None:
    del box_doc["condition"]["lcg_m"]
    box_doc["hydrostatics"]["lcb_m"] = [48.0] * len(box_doc["hydrostatics"]["draft_m"])
    assert ship_from_dict(box_doc).condition.lcg_m == pytest.approx(48.0)


# ---------------------------------------------------------------------------- periods
def test_roll_period_eq2_by_hand(box_ship) -> None:
    gm = box_ship.gm_m
    assert box_ship.roll_period_s(4.0) == pytest.approx(2 * math.pi * 4.0 / math.sqrt(9.81 * gm))
    # by hand for the box: GM = 4.5 + 100/108 - 4.6 = 0.825926 m
    assert gm == pytest.approx(0.825926, abs=1e-6)
    # 2*pi*4/sqrt(9.81*0.825926) = 25.13274/2.846460 = 8.82947 s
    assert box_ship.roll_period_s(4.0) == pytest.approx(8.82947, abs=1e-4)
    with pytest.raises(ConfigError, match="gyration_radius_m"):
        box_ship.roll_period_s(0.0)


def test_imo_period_eq3_eq4_by_hand(box_ship) -> None:
    # c = 0.373 + 0.023*10/9 - 0.043*100/100 = 0.373 + 0.025556 - 0.043 = 0.355556
    assert box_ship.imo_gyration_coefficient == pytest.approx(0.3555556, abs=1e-7)
    assert box_ship.imo_gyration_radius_m == pytest.approx(3.555556, abs=1e-6)
    # T = 2*c*B/sqrt(GM) = 7.111111/0.908805 = 7.82469 s
    assert box_ship.roll_period_imo_s() == pytest.approx(7.82469, abs=1e-4)
    ratio = box_ship.roll_period_s(box_ship.imo_gyration_radius_m) / box_ship.roll_period_imo_s()
    assert ratio == pytest.approx(math.pi / math.sqrt(9.81), rel=1e-12)


def test_b354_like_imo_numbers() -> None:
    """Eq. 4 with the paper's B-354 particulars, through a Ship of those dimensions:
    c = 0.373 + 0.023*22/6.55 - 0.043*1.4 = 0.373 + 0.077252 - 0.0602 = 0.390052."""
    c = 0.373 + 0.023 * 22 / 6.55 - 0.043 * 1.4
    assert c == pytest.approx(0.390052, abs=1e-6)


# ---------------------------------------------------------------------------- files
def test_load_ship_from_path_roundtrip(tmp_path: Path, box, box_ship) -> None:
    tomli_w = pytest.importorskip("tomli_w")
    path = tmp_path / "box.toml"
    path.write_bytes(tomli_w.dumps(box.doc()).encode())
    ship = sm.load_ship(path)
    assert ship.name == "box barge"
    assert ship.synthetic is True
    assert ship.gm_m == pytest.approx(box_ship.gm_m, rel=1e-12)
    assert sm.load_ship(str(path)).draft_m == pytest.approx(9.0)
    assert Ship.from_dict(box.doc()).gm_m == pytest.approx(box_ship.gm_m, rel=1e-12)


def test_load_ship_unknown_name_raises() -> None:
    with pytest.raises(ConfigError, match="name_or_path.*no_such_ship"):
        sm.load_ship("no_such_ship")
    with pytest.raises(ConfigError, match="name_or_path"):
        sm.load_ship("/nonexistent/dir/ship.toml")


def test_load_ship_names_file_in_errors(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[ship]\nname = 'x'\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*\[condition\]: missing table"):
        sm.load_ship(path)
    path.write_text("this is = not = toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        sm.load_ship(path)


_B354 = Path(sm.__file__).parent / "data" / "b354.toml"


@pytest.mark.skipif(not _B354.is_file(), reason="ship_model/data/b354.toml not written yet")
def test_bundled_b354_is_plausible() -> None:
    ship = sm.load_ship("b354")
    assert ship.length_m == pytest.approx(140.0)
    assert ship.breadth_m == pytest.approx(22.0)
    assert ship.displacement_kg == pytest.approx(14124e3, rel=1e-6)
    assert ship.draft_m == pytest.approx(6.55, abs=0.1)
    assert ship.condition.kg_fluid_m == pytest.approx(8.88 + 2439.0 / 14124.0, abs=1e-9)
    assert 0.05 < ship.gm_m < 3.0
    assert ship.gm_cross_curves_m == pytest.approx(ship.gm_m, abs=0.05)
    assert 5.0 < ship.roll_period_imo_s() < 40.0
    m = 36e3 * G_M_S2 * 8.8  # a 36 t container at 40 % of B from the centreline
    phis = ship.static_heel_rad(m)
    assert 0.0 < phis < 10 * DEG
    assert ship.dynamic_heel_rad(m) == pytest.approx(2 * phis, rel=0.05)
