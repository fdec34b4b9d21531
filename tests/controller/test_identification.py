"""The ship's condition learnt from a landing (`controller.identification`), against oracles.

Oracles: the closed-form damped oscillator; `ship_model.RollModel` (the nonlinear roll equation
on the full GZ curve) of a "true" ship whose KG, inertia and damping differ from the booked
ones; the simulator's plant (`sim.plant`, with ``[plant]`` gm/inertia/damping factors) in a
closed-loop landing. Mismatches as in the issue: GM -30 % / +20 %, inertia +-15 %, damping
+-50 %. Targets: GM within 5 % after one landing's heel change, period within 2 % and damping
within 25 % after one decay.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller import LandingMPC, LandingPoint
from controller.config import IdentificationParams, MPCConfig
from controller.identification import (
    ConsistencyAlarm,
    GMRejection,
    IdentifiedShip,
    apply_prior,
    consistency_alarm,
    decrement_analysis,
    fit_roll_decay,
    identify_gm,
    identify_landing,
    inclining_gm_m,
    inertia_from_period,
)
from ship_model import RollModel, RollParams, load_ship
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError

DEG = math.pi / 180.0
NOISE_RAD = 0.02 * DEG  # the simulator's inclinometer noise
#: (GM factor, inertia factor, damping factor) of the true ship over the booked one.
MISMATCHES = [(0.7, 1.15, 1.5), (1.2, 0.85, 0.5), (0.7, 0.85, 0.5), (1.2, 1.15, 1.5)]


@pytest.fixture(scope="module")
def b354():
    return load_ship("b354")


def _point(roll_params: RollParams | None = None) -> LandingPoint:
    return LandingPoint(
        x_m=70.0,
        y_m=8.8,
        z_m=13.5,
        mass_kg=36000.0,
        roll_params=RollParams(linear_damping_ratio=0.05, quadratic_damping_n_m_s2=7.0e8)
        if roll_params is None
        else roll_params,
    )


def _true_ship(ship, gm_factor: float):
    """The ship with the KG error that makes her GM ``gm_factor`` times the booked one."""
    cond = ship.condition
    return ship.with_condition(
        dataclasses.replace(cond, kg_m=cond.kg_m + (1.0 - gm_factor) * ship.gm_m)
    )


def _true_params(ship, booked: RollParams, inertia_factor: float, damping_factor: float):
    k = ship.imo_gyration_radius_m if booked.gyration_radius_m is None else booked.gyration_radius_m
    return RollParams(
        gyration_radius_m=k * math.sqrt(inertia_factor),
        linear_damping_ratio=booked.linear_damping_ratio * damping_factor,
        quadratic_damping_n_m_s2=booked.quadratic_damping_n_m_s2 * damping_factor,
    )


def _loaded(ship, point: LandingPoint):
    return ship.add_mass(
        point.mass_kg, point.x_m, point.y_m, point.z_m + 0.5 * point.container_height_m
    )


# ---------------------------------------------------------------------------- the decay fit
@pytest.mark.parametrize("period_factor", [0.93, 1.07])
@pytest.mark.parametrize("damping_factor", [0.5, 1.5])
def test_the_decay_fit_recovers_the_closed_form_oscillator(period_factor, damping_factor):
    """phi = c + A*exp(-zeta*wn*t)*cos(wd*t + p) with noise; the fit starts from the booked
    period (inertia off by +-15 %: period by sqrt) and damping (off by +-50 %)."""
    rng = np.random.default_rng(3)
    period, zeta, offset = 16.9, 0.05 * damping_factor, -0.7 * DEG
    wn = 2 * math.pi / period
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(0.0, 45.0, 0.05)
    heel = offset + 1.2 * DEG * np.exp(-zeta * wn * t) * np.cos(wd * t + 0.4)
    heel = heel + rng.normal(0.0, NOISE_RAD, t.size)
    fit = fit_roll_decay(t, heel, period_guess_s=period * period_factor, damping_guess=0.05)
    assert fit.natural_period_s == pytest.approx(period, rel=0.02)
    assert fit.damping_ratio == pytest.approx(zeta, rel=0.25)
    assert fit.offset_rad == pytest.approx(offset, abs=4 * fit.offset_std_rad + 1e-9)
    assert fit.residual_std_rad == pytest.approx(NOISE_RAD, rel=0.1)
    # the fit's own figures are tighter than the targets, and consistent with the errors
    assert abs(fit.natural_period_s - period) < 4 * fit.natural_period_std_s
    assert abs(fit.damping_ratio - zeta) < 4 * fit.damping_ratio_std


def test_the_offset_std_matches_the_scatter_over_noise_draws():
    """The propagated standard deviation of the static heel is the scatter of the estimates
    over independent noise records (within 35 %, 40 draws)."""
    period, zeta = 16.9, 0.05
    wn = 2 * math.pi / period
    t = np.arange(0.0, 20.0, 0.05)
    clean = 1.5 * DEG * np.exp(-zeta * wn * t) * np.cos(wn * t)
    offsets, stds = [], []
    for seed in range(40):
        noisy = clean + np.random.default_rng(seed).normal(0.0, 5 * NOISE_RAD, t.size)
        fit = fit_roll_decay(t, noisy, period_guess_s=period, free_period=False)
        offsets.append(fit.offset_rad)
        stds.append(fit.offset_std_rad)
    assert float(np.std(offsets)) == pytest.approx(float(np.mean(stds)), rel=0.35)


def test_the_decrement_of_a_linear_decay_is_pi_zeta():
    period, zeta = 12.0, 0.06
    wn = 2 * math.pi / period
    t = np.arange(0.0, 60.0, 0.05)
    heel = 2 * DEG * np.exp(-zeta * wn * t) * np.cos(wn * math.sqrt(1 - zeta**2) * t)
    heel = heel + np.random.default_rng(0).normal(0.0, NOISE_RAD, t.size)
    fit = fit_roll_decay(t, heel, period_guess_s=period)
    dec = decrement_analysis(t, heel, fit)
    assert len(dec.amplitudes_rad) >= 8
    assert dec.linear_damping_ratio == pytest.approx(zeta, rel=0.1)
    eq, eq_std = dec.equivalent_damping_ratio()
    assert eq == pytest.approx(zeta, rel=0.05)
    assert eq_std < 0.1 * zeta


def test_the_equivalent_damping_of_the_nonlinear_roll_model(b354):
    """RollModel with linear + quadratic damping (b2 doubling the damping at 3 deg): the
    decrement analysis's equivalent linear ratio is the energy-balance oracle's,
    ``zeta + 4*phi_a*b2/(3*pi*I)``, at the mean amplitude, within 25 % (and the linear and
    quadratic parts within their own 3-sigma)."""
    params = RollParams(linear_damping_ratio=0.03, quadratic_damping_n_m_s2=4.0e9)
    rm = RollModel(b354, params)
    lin = rm.linearize()
    t = np.arange(0.0, 90.0, 0.05)
    heel, _ = rm.simulate([lin.heel_rad + 4 * DEG, 0.0], t)
    heel = heel + np.random.default_rng(1).normal(0.0, NOISE_RAD, t.size)
    fit = fit_roll_decay(t, heel, period_guess_s=lin.natural_period_s * 1.07)
    dec = decrement_analysis(t, heel, fit)
    oracle = (
        params.linear_damping_ratio
        + 4
        * dec.mean_amplitude_rad
        * params.quadratic_damping_n_m_s2
        / (3 * math.pi * rm.inertia_kg_m2)
    )
    eq, _ = dec.equivalent_damping_ratio()
    assert eq == pytest.approx(oracle, rel=0.25)
    b2, b2_std = dec.quadratic_damping_n_m_s2(rm.inertia_kg_m2)
    assert abs(b2 - params.quadratic_damping_n_m_s2) < 3 * b2_std
    assert abs(dec.linear_damping_ratio - 0.03) < 3 * dec.linear_damping_ratio_std
    assert fit.natural_period_s == pytest.approx(lin.natural_period_s, rel=0.02)


def test_a_short_record_raises_a_clear_error():
    with pytest.raises(ConfigError, match="heel_rad: 3 finite samples"):
        fit_roll_decay([0.0, 1.0, 2.0], [0.0, 0.1, 0.0], period_guess_s=10.0)
    with pytest.raises(ConfigError, match="period_guess_s"):
        fit_roll_decay(np.arange(20.0), np.zeros(20), period_guess_s=-1.0)


# ---------------------------------------------------------------------------- GM
@pytest.mark.parametrize("gm_factor", [0.7, 1.2])
@pytest.mark.parametrize("list_deg", [0.0, 1.0])
def test_gm_by_the_inclining_principle(b354, gm_factor, list_deg):
    """The heels of the true ship (KG shifted; with or without a list of her own) before and
    after the container: GM to 0.5 % (the exact form), the textbook formula to 3 %."""
    true = _true_ship(b354, gm_factor)
    if list_deg:
        tcg = -math.tan(list_deg * DEG) * true.gm_m  # a list to starboard, about list_deg
        true = true.with_condition(dataclasses.replace(true.condition, tcg_m=tcg))
    point = _point()
    true_loaded = _loaded(true, point)
    phi0 = true.static_heel_rad(0.0)
    phi1 = true_loaded.static_heel_rad(0.0)
    assert phi1 < phi0  # the weight to port heels her towards port: the deck at +y goes down
    est = identify_gm(b354, point, heel_before_rad=phi0, heel_after_rad=phi1)
    assert est.gm_m == pytest.approx(true.gm_m, rel=0.005)
    assert est.gm_after_m == pytest.approx(true_loaded.gm_m, rel=0.005)
    assert est.heel_change_rad == pytest.approx(phi1 - phi0)
    first = inclining_gm_m(
        mass_kg=point.mass_kg,
        lever_m=point.y_m,
        displacement_after_kg=true_loaded.displacement_kg,
        heel_change_rad=phi1 - phi0,
    )
    assert first == pytest.approx(true_loaded.gm_m, rel=0.03)


def test_the_gm_std_matches_the_scatter_of_noisy_heels(b354):
    true = _true_ship(b354, 0.7)
    point = _point()
    phi0, phi1 = true.static_heel_rad(0.0), _loaded(true, point).static_heel_rad(0.0)
    sigma = 0.05 * DEG
    rng = np.random.default_rng(5)
    gms = [
        identify_gm(
            b354,
            point,
            heel_before_rad=phi0 + rng.normal(0, sigma),
            heel_after_rad=phi1 + rng.normal(0, sigma),
        ).gm_m
        for _ in range(200)
    ]
    est = identify_gm(
        b354,
        point,
        heel_before_rad=phi0,
        heel_after_rad=phi1,
        heel_before_std_rad=sigma,
        heel_after_std_rad=sigma,
    )
    assert float(np.std(gms)) == pytest.approx(est.gm_std_m, rel=0.15)


def test_inertia_from_period_inverts_the_roll_model(b354):
    rm = RollModel(b354, RollParams(gyration_radius_m=9.0))
    inertia, std = inertia_from_period(
        displacement_kg=b354.displacement_kg,
        gm_m=b354.gm_m,
        natural_period_s=rm.natural_period_s(0.0),
        gm_std_m=0.01 * b354.gm_m,
        natural_period_std_s=0.0,
    )
    # RollModel's period at upright uses the GZ spline's slope, within 0.5 % of the booklet GM
    assert inertia == pytest.approx(rm.inertia_kg_m2, rel=0.01)
    assert std == pytest.approx(0.01 * inertia, rel=1e-9)


# ---------------------------------------------------------------------------- one landing
def _landing_record(b354, gm_factor, inertia_factor, damping_factor, seed=0):
    """A heel record from RollModel: 15 s of free roll hanging (from 1.5 deg), then 60 s
    after the container's weight is on her, released 0.4 deg off her new static heel."""
    point = _point()
    true = _true_ship(b354, gm_factor)
    params = _true_params(b354, point.roll_params, inertia_factor, damping_factor)
    rm0 = RollModel(true, params)
    true_loaded = _loaded(true, point)
    rm1 = RollModel(true_loaded, params)
    t0 = np.arange(0.0, 15.0, 0.05)
    h0, _ = rm0.simulate([1.5 * DEG, 0.0], t0)
    phi1 = true_loaded.static_heel_rad(0.0)
    t1 = np.arange(30.0, 90.0, 0.05)
    h1, _ = rm1.simulate([phi1 + 0.4 * DEG, 0.0], t1)
    t = np.concatenate([t0, t1])
    heel = np.concatenate([h0, h1]) + np.random.default_rng(seed).normal(0.0, NOISE_RAD, t.size)
    lin1 = rm1.linearize()
    truth = {
        "gm_m": true.gm_m,
        "period_s": lin1.natural_period_s,
        "zeta": lin1.damping_ratio,
        "inertia": rm1.inertia_kg_m2,
        "b2": params.quadratic_damping_n_m_s2,
    }
    return point, t, heel, truth


@pytest.mark.parametrize(("gm_factor", "inertia_factor", "damping_factor"), MISMATCHES)
def test_one_landing_identifies_gm_period_and_damping(
    b354, gm_factor, inertia_factor, damping_factor
):
    point, t, heel, truth = _landing_record(b354, gm_factor, inertia_factor, damping_factor)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=15.0, settled_time_s=30.0
    )
    assert ident.gm_m == pytest.approx(truth["gm_m"], rel=0.05)
    assert ident.natural_period_s == pytest.approx(truth["period_s"], rel=0.02)
    amp = ident.roll_amplitude_rad
    zeta_eq = truth["zeta"] + 4 * amp * truth["b2"] / (3 * math.pi * truth["inertia"])
    assert ident.damping_ratio == pytest.approx(zeta_eq, rel=0.25)
    assert ident.inertia_kg_m2 == pytest.approx(truth["inertia"], rel=0.05)
    # the errors are within the stated uncertainties (4 sigma), and these are small
    assert abs(ident.gm_m - truth["gm_m"]) < 4 * ident.gm_std_m + 0.005 * truth["gm_m"]
    assert ident.gm_std_m < 0.02 * ident.gm_m
    # GM off by -30 % / +20 %: the heel change and the period disagree with the ship's data
    assert ident.alarm & ConsistencyAlarm.HEEL_CHANGE
    if abs(math.sqrt(inertia_factor / gm_factor) - 1.0) > 0.1:
        assert ident.alarm & ConsistencyAlarm.PERIOD


def test_a_ship_as_booked_raises_no_alarm(b354):
    point, t, heel, truth = _landing_record(b354, 1.0, 1.0, 1.0)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=15.0, settled_time_s=30.0
    )
    assert ident.alarm == ConsistencyAlarm.NONE
    assert ident.gm_m == pytest.approx(b354.gm_m, rel=0.02)
    # nothing differs with confidence: the prior leaves the booked model as it is
    ship, params = apply_prior(b354, point.roll_params, ident)
    assert ship.gm_m == pytest.approx(b354.gm_m, rel=0.02)


def test_the_consistency_alarm_thresholds():
    p = IdentificationParams(
        heel_tolerance_rad=0.01, heel_change_tolerance_fraction=0.1, period_tolerance_fraction=0.05
    )
    kw = dict(params=p, heel_before_rad=0.0, booked_heel_before_rad=0.0)
    assert consistency_alarm(**kw) == ConsistencyAlarm.NONE
    assert (
        consistency_alarm(params=p, heel_before_rad=0.011, booked_heel_before_rad=0.0)
        == ConsistencyAlarm.STATIC_HEEL
    )
    assert (
        consistency_alarm(**kw, heel_change_rad=-0.0215, booked_heel_change_rad=-0.02)
        == ConsistencyAlarm.NONE
    )
    assert (
        consistency_alarm(**kw, heel_change_rad=-0.0225, booked_heel_change_rad=-0.02)
        == ConsistencyAlarm.HEEL_CHANGE
    )
    assert (
        consistency_alarm(**kw, natural_period_s=17.9, booked_natural_period_s=17.0)
        == ConsistencyAlarm.PERIOD
    )
    assert (
        consistency_alarm(**kw, natural_period_s=17.8, booked_natural_period_s=17.0)
        == ConsistencyAlarm.NONE
    )


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("heel_tolerance_rad", 0.0, r"identification\.heel_tolerance_rad: 0 rad is outside"),
        ("period_tolerance_fraction", 1.5, r"identification\.period_tolerance_fraction"),
        ("min_decay_cycles", 0.1, r"identification\.min_decay_cycles"),
    ],
)
def test_bad_identification_params_raise_naming_the_field(key, value, message):
    with pytest.raises(ConfigError, match=message):
        MPCConfig.from_dict({"identification": {key: value}})


# ---------------------------------------------------------------------------- the prior
def test_the_prior_relinearises_values_not_structure(b354):
    point, t, heel, truth = _landing_record(b354, 0.7, 1.15, 1.5)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=15.0, settled_time_s=30.0
    )
    cfg = MPCConfig(dt_s=0.1, horizon_steps=30)
    booked = LandingMPC(b354, point, cfg)
    learnt = LandingMPC(b354, point, cfg, prior=ident)
    # the model's hanging roll now has the true ship's period, the booked one did not
    true_rm = RollModel(_true_ship(b354, 0.7), _true_params(b354, point.roll_params, 1.15, 1.5))
    true_period = true_rm.linearize().natural_period_s
    assert learnt.model.before.natural_period_s == pytest.approx(true_period, rel=0.02)
    assert abs(booked.model.before.natural_period_s / true_period - 1) > 0.1
    assert learnt.model.after.heel_rad == pytest.approx(ident.heel_after_rad, rel=0.03)
    # the roll matrices' values change, their shapes do not; the QP keeps its sparsity
    ra, rb = np.asarray(booked.model.before.roll.A), np.asarray(learnt.model.before.roll.A)
    assert ra.shape == rb.shape == (2, 2)
    assert not np.allclose(ra, rb, rtol=0.05)
    qa, qb = booked.qp, learnt.qp
    for ma, mb in ((qa.P, qb.P), (qa.A, qb.A)):
        assert ma.shape == mb.shape
        assert np.array_equal(ma.indices, mb.indices) and np.array_equal(ma.indptr, mb.indptr)
    assert learnt.model_roll_params.linear_damping_ratio == pytest.approx(ident.damping_ratio)


def test_an_unconfident_estimate_is_not_taken(b354):
    point = _point()
    vague = IdentifiedShip(gm_m=0.5, gm_std_m=0.4, inertia_kg_m2=2e9, inertia_std_kg_m2=1.5e9)
    ship, params = apply_prior(b354, point.roll_params, vague)
    assert ship is b354 and params is point.roll_params
    with pytest.raises(ConfigError, match="prior: expected an IdentifiedShip"):
        apply_prior(b354, point.roll_params, {"gm_m": 1.0})


# ---------------------------------------------------------------------------- the simulator
def _plant_truth(result, params):
    """The plant's loaded period and damping ratio about its loaded static heel, with the
    contact's own stiffness (the weight on the deck acts at the landing point's lever)."""
    phi1 = params.loaded_static_heel_rad()
    w = params.container_mass_kg * G_M_S2
    k = params.restoring_slope_n_m_rad(phi1) - w * (
        params.y_m * math.sin(phi1) + params.surface_rel_m * math.cos(phi1)
    )
    inertia = params.inertia_kg_m2
    return {
        "period_s": 2 * math.pi * math.sqrt(inertia / k),
        "zeta": params.linear_damping_n_m_s / (2 * math.sqrt(inertia * k)),
        "inertia": inertia,
        "b2": params.quadratic_damping_n_m_s2,
    }


@pytest.mark.parametrize(
    ("gm_factor", "inertia_factor", "damping_factor"), [(0.7, 1.15, 1.5), (1.2, 0.85, 0.5)]
)
def test_a_simulated_landing_teaches_the_mpc_the_plant(gm_factor, inertia_factor, damping_factor):
    """The paper's landing in the simulator, the plant mismatched by the factors, with the
    inclinometer: `LandingMPC.identified` after the landing against the plant's values."""
    from sim.closed_loop import make_controller, run
    from sim.plant import build_plant
    from sim.scenario import load_scenario

    sc = load_scenario("paper")
    sc = sc.replace(
        plant=dataclasses.replace(
            sc.plant,
            gm_factor=gm_factor,
            inertia_factor=inertia_factor,
            damping_factor=damping_factor,
        ),
        sensors=dataclasses.replace(sc.sensors, inclinometer_enabled=True),
    )
    mpc = make_controller("mpc", sc)
    result = run(sc, mpc)
    assert result.metrics.released
    ident = mpc.identified
    assert ident is not None
    truth = _plant_truth(result, build_plant(sc))
    assert ident.gm_m == pytest.approx(gm_factor * sc.ship.gm_m, rel=0.05)
    assert ident.natural_period_s == pytest.approx(truth["period_s"], rel=0.02)
    zeta_eq = truth["zeta"] + 4 * ident.roll_amplitude_rad * truth["b2"] / (
        3 * math.pi * truth["inertia"]
    )
    assert ident.damping_ratio == pytest.approx(zeta_eq, rel=0.25)
    assert ident.inertia_kg_m2 == pytest.approx(truth["inertia"], rel=0.05)
    assert ident.alarm & ConsistencyAlarm.HEEL_CHANGE and ident.alarm & ConsistencyAlarm.PERIOD
    # reset starts a new record
    mpc.reset()
    assert mpc.identified is None


def test_merging_two_landings_weights_by_inverse_variance():
    from controller.identification import merge_identified

    a = IdentifiedShip(
        gm_m=1.0, gm_std_m=0.02, kg_shift_m=0.1, natural_period_s=20.0, natural_period_std_s=0.1
    )
    # 1.8 combined stds apart: within the merge gate
    b = IdentifiedShip(gm_m=1.04, gm_std_m=0.01, kg_shift_m=0.0, natural_period_s=21.0)  # no std
    m = merge_identified(a, b)
    assert m.gm_m == pytest.approx((1.0 / 0.02**2 + 1.04 / 0.01**2) / (1 / 0.02**2 + 1 / 0.01**2))
    assert m.gm_std_m == pytest.approx(1.0 / math.sqrt(1 / 0.02**2 + 1 / 0.01**2))
    assert m.kg_shift_m == pytest.approx(1.04 - m.gm_m)  # the shift follows the merged GM
    assert m.gm_rejection == GMRejection.NONE
    assert m.natural_period_s == 20.0  # only the first had a std: it alone counts
    assert merge_identified(None, b) is b


# ---------------------------------------------------------------------------- the merge gate
def test_one_fit_that_disagrees_does_not_take_over_the_held_gm():
    from controller.identification import merge_identified

    held = IdentifiedShip(gm_m=1.095, gm_std_m=0.011, kg_shift_m=0.0, booked_gm_m=1.095)
    bad = IdentifiedShip(gm_m=0.361, gm_std_m=0.004, kg_shift_m=0.734, booked_gm_m=1.095)
    m = merge_identified(held, bad)
    assert m.gm_m == held.gm_m and m.gm_std_m == held.gm_std_m
    assert m.gm_rejection & GMRejection.DISAGREES
    assert m.kg_shift_m == pytest.approx(0.0)  # the shift follows the held GM
    assert m.gm_candidate_m == bad.gm_m
    # a fit that agrees with the held GM again (1 sigma off) is merged, the candidate dropped
    good = IdentifiedShip(gm_m=1.08, gm_std_m=0.011, kg_shift_m=0.015, booked_gm_m=1.095)
    m2 = merge_identified(m, good)
    assert m2.gm_rejection == GMRejection.NONE
    assert m2.gm_m == pytest.approx(0.5 * (1.095 + 1.08))
    assert math.isnan(m2.gm_candidate_m)


def test_fits_that_agree_with_each_other_are_a_genuine_change():
    from controller.identification import merge_identified

    n = IdentificationParams().gm_change_fits
    held = IdentifiedShip(gm_m=1.0, gm_std_m=0.01, booked_gm_m=1.0, kg_shift_m=0.0)
    fits = [IdentifiedShip(gm_m=0.85 + 0.005 * i, gm_std_m=0.01, booked_gm_m=1.0) for i in range(n)]
    m = held
    for i, fit in enumerate(fits[:-1]):
        m = merge_identified(m, fit)
        assert m.gm_m == 1.0 and m.gm_rejection & GMRejection.DISAGREES  # not yet a change
        assert m.gm_candidate_fits == i + 1
    m = merge_identified(m, fits[-1])
    assert m.gm_rejection == GMRejection.NONE and m.gm_candidate_fits == 0
    # the new fits' mean, the old estimate dropped
    assert m.gm_m == pytest.approx(np.mean([f.gm_m for f in fits]))
    assert m.gm_std_m == pytest.approx(0.01 / math.sqrt(n))
    # a kept-out fit that agrees with neither the held GM nor the candidate replaces the
    # candidate, the held value stays
    other = IdentifiedShip(gm_m=1.2, gm_std_m=0.01, booked_gm_m=1.0, kg_shift_m=-0.2)
    m3 = merge_identified(merge_identified(held, fits[0]), other)
    assert m3.gm_m == 1.0 and m3.gm_candidate_m == 1.2 and m3.gm_candidate_fits == 1


def test_two_fits_biased_alike_are_not_a_change():
    """B-354's 200-move plan, uncoordinated: QC2 held 0.658 +- 0.003 m (0.661 m true); two
    landings with one unannounced transfer each fitted 1.206 +- 0.114 and 1.546 +- 0.113 m
    (2.1 combined stds apart, so they agree). Two such fits are not a change."""
    from controller.identification import merge_identified

    held = IdentifiedShip(gm_m=0.658, gm_std_m=0.003, booked_gm_m=0.7)
    m = merge_identified(held, IdentifiedShip(gm_m=1.206, gm_std_m=0.114, booked_gm_m=0.7))
    m = merge_identified(m, IdentifiedShip(gm_m=1.546, gm_std_m=0.113, booked_gm_m=0.7))
    assert m.gm_m == 0.658 and m.gm_rejection & GMRejection.DISAGREES
    assert m.gm_candidate_fits == 2


def test_a_fit_read_past_a_heel_step_neither_starts_nor_confirms_a_change():
    from controller.identification import merge_identified

    params = IdentificationParams(gm_change_fits=2)
    held = IdentifiedShip(gm_m=1.0, gm_std_m=0.01, booked_gm_m=1.0)
    clean = IdentifiedShip(gm_m=0.85, gm_std_m=0.01, booked_gm_m=1.0)
    stepped = dataclasses.replace(clean, gm_m=0.86, heel_step_f_ratio=40.0)
    m = merge_identified(held, stepped, params)  # kept out, no candidate
    assert m.gm_m == 1.0 and m.gm_rejection & GMRejection.DISAGREES
    assert math.isnan(m.gm_candidate_m) and m.gm_candidate_fits == 0
    m = merge_identified(merge_identified(held, clean, params), stepped, params)
    assert m.gm_m == 1.0 and m.gm_candidate_m == 0.85 and m.gm_candidate_fits == 1
    # without the step the same fit confirms
    m = merge_identified(
        merge_identified(held, clean, params),
        dataclasses.replace(stepped, heel_step_f_ratio=0.0),
        params,
    )
    assert m.gm_m == pytest.approx(0.855) and m.gm_rejection == GMRejection.NONE


def test_the_gate_is_k_combined_sigmas():
    from controller.identification import merge_identified

    held = IdentifiedShip(gm_m=1.0, gm_std_m=0.03)
    k = IdentificationParams().merge_gate_sigmas
    combined = math.hypot(0.03, 0.04)
    inside = IdentifiedShip(gm_m=1.0 + 0.99 * k * combined, gm_std_m=0.04)
    outside = IdentifiedShip(gm_m=1.0 + 1.01 * k * combined, gm_std_m=0.04)
    assert merge_identified(held, inside).gm_rejection == GMRejection.NONE
    assert merge_identified(held, outside).gm_rejection == GMRejection.DISAGREES
    loose = IdentificationParams(merge_gate_sigmas=2 * k)
    assert merge_identified(held, outside, loose).gm_rejection == GMRejection.NONE


# ---------------------------------------------------------------------------- honest stds
def _closed_form_record(
    b354,
    *,
    step_t_s=None,
    step_fraction=0.0,
    swell_fraction=0.0,
    phase=0.3,
    gm_factor=0.85,
    seed=0,
):
    """Closed form: the true ship's static heels (GM ``gm_factor`` x booked), 0.3 / 0.4 deg
    linear free rolls at her periods hanging (0-30 s) and loaded (40-80 s), plus an
    unannounced heel step (a fraction of the container's heel change) and a 12.6 s swell
    (amplitude a fraction of it), 0.02 deg white noise."""
    point = _point()
    true = _true_ship(b354, gm_factor)
    loaded = _loaded(true, point)
    phi0, phi1 = true.static_heel_rad(0.0), loaded.static_heel_rad(0.0)
    dh = phi1 - phi0

    def free(t, ship, amp):
        lin = RollModel(ship, point.roll_params).linearize()
        wn, z = 2 * math.pi / lin.natural_period_s, 0.05
        return amp * np.exp(-z * wn * t) * np.cos(wn * math.sqrt(1 - z * z) * t)

    t0, t1 = np.arange(0.0, 30.0, 0.05), np.arange(40.0, 80.0, 0.05)
    t = np.concatenate([t0, t1])
    heel = np.concatenate(
        [phi0 + free(t0, true, 0.3 * DEG), phi1 + free(t1 - 40, loaded, 0.4 * DEG)]
    )
    if step_t_s is not None:
        heel = heel + np.where(t >= step_t_s, step_fraction * dh, 0.0)
    heel = heel + swell_fraction * abs(dh) * np.sin(2 * math.pi * t / 12.6 + phase)
    heel = heel + np.random.default_rng(seed).normal(0.0, NOISE_RAD, t.size)
    return point, t, heel, true.gm_m


@pytest.mark.parametrize(
    ("step_t_s", "step_fraction"), [(20.0, 0.5), (10.0, -0.8), (60.0, 0.5), (70.0, 1.0)]
)
def test_an_unannounced_moment_step_is_read_or_its_std_covers_it(b354, step_t_s, step_fraction):
    """Another crane's moment steps the heel inside the hanging (0-30 s) or loaded (40-80 s)
    record: the GM is within 3 of its stds of the truth (or rejected), where the plain decay
    fits' offsets give a GM several stds off."""
    point, t, heel, true_gm = _closed_form_record(
        b354, step_t_s=step_t_s, step_fraction=step_fraction
    )
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=30.0, settled_time_s=40.0
    )
    if ident.gm_rejection == GMRejection.NONE:
        assert abs(ident.gm_m - true_gm) <= 3.0 * ident.gm_std_m
    # the oracle that the step matters: the decay fits alone are fooled
    before, after = t < 30.0, t >= 40.0
    f0 = fit_roll_decay(t[before], heel[before], period_guess_s=18.1)
    f1 = fit_roll_decay(t[after], heel[after], period_guess_s=18.3)
    naive = identify_gm(
        b354,
        point,
        heel_before_rad=f0.offset_rad,
        heel_after_rad=f1.offset_rad,
        heel_before_std_rad=f0.offset_std_rad,
        heel_after_std_rad=f1.offset_std_rad,
    )
    assert abs(naive.gm_m - true_gm) > 3.0 * max(naive.gm_std_m, 0.01 * true_gm)


@pytest.mark.parametrize("phase", [0.3, 1.5, 2.5])
@pytest.mark.parametrize("told", [False, True])
def test_a_swell_as_large_as_the_heel_change_is_in_the_std(b354, phase, told):
    """A 12.6 s swell of the container's heel change in amplitude: the GM within 3 stds (or
    rejected), whether the swell detector's amplitude is given or only the residuals say it;
    told, the std is at least the swell's share in each static heel."""
    point, t, heel, true_gm = _closed_form_record(b354, swell_fraction=1.0, phase=phase)
    amp = abs(
        _loaded(_true_ship(b354, 0.85), point).static_heel_rad(0.0)
        - _true_ship(b354, 0.85).static_heel_rad(0.0)
    )
    kw = {"swell_amplitude_rad": amp, "swell_period_s": 12.6} if told else {}
    ident = identify_landing(
        ship=b354,
        point=point,
        t_s=t,
        heel_rad=heel,
        contact_time_s=30.0,
        settled_time_s=40.0,
        **kw,
    )
    if ident.gm_rejection == GMRejection.NONE:
        assert abs(ident.gm_m - true_gm) <= 3.0 * ident.gm_std_m
    if told:
        assert ident.heel_before_std_rad >= amp / math.sqrt(2 * 30.0 / 12.6)


def test_a_clean_record_is_read_as_before(b354):
    """No step, no swell: no step is found and the stds are the fit's own (white residuals),
    with the relative floor on the GM."""
    from controller.identification import find_heel_step

    point, t, heel, true_gm = _closed_form_record(b354)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=30.0, settled_time_s=40.0
    )
    assert ident.gm_m == pytest.approx(true_gm, rel=0.005)
    assert ident.gm_rejection == GMRejection.NONE
    after = t >= 40.0
    f1 = fit_roll_decay(t[after], heel[after], period_guess_s=18.3)
    assert find_heel_step(t[after], heel[after], period_guess_s=18.3, no_step_fit=f1) is None
    assert ident.heel_after_std_rad == pytest.approx(f1.offset_std_rad, rel=1e-6)
    assert ident.gm_std_m >= IdentificationParams().gm_relative_std_floor * ident.gm_m


@pytest.mark.parametrize("gm_factor", [0.2, 4.0])
def test_a_non_physical_fit_is_rejected_not_merged(b354, gm_factor):
    """A heel record as from a ship with 0.2x or 4x the booked GM: outside the plausible
    0.3x-3x, rejected; the merge keeps the held estimate."""
    from controller.identification import merge_identified

    point = _point()
    true = _true_ship(b354, gm_factor)
    phi0, phi1 = true.static_heel_rad(0.0), _loaded(true, point).static_heel_rad(0.0)
    t = np.arange(0.0, 80.0, 0.05)
    heel = np.where(t < 35.0, phi0, phi1) + np.random.default_rng(1).normal(0, NOISE_RAD, t.size)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=30.0, settled_time_s=40.0
    )
    assert ident.gm_rejection == GMRejection.IMPLAUSIBLE
    assert math.isnan(ident.gm_m) and math.isnan(ident.inertia_kg_m2)
    assert ident.gm_fit_m == pytest.approx(true.gm_m, rel=0.1)
    held = IdentifiedShip(gm_m=b354.gm_m, gm_std_m=0.01, booked_gm_m=b354.gm_m, kg_shift_m=0.0)
    m = merge_identified(held, ident)
    assert m.gm_m == held.gm_m and m.gm_rejection == GMRejection.IMPLAUSIBLE


@pytest.mark.parametrize("gm_factor", [0.9, 1.1])
def test_a_genuine_gm_mismatch_is_learnt_within_a_few_landings(b354, gm_factor):
    """A plant whose GM is 0.9x or 1.1x the booked one, clean landings (closed-form records,
    a noise draw each): from no estimate, the first landing's GM is within 5 % of the truth;
    from a wrong held estimate (the booked GM, std 0.5 %), the held GM stays until
    `gm_change_fits` landings agree, then is within 5 % (and their std of it)."""
    from controller.identification import merge_identified

    n = IdentificationParams().gm_change_fits
    idents = []
    for seed in range(n):
        point, t, heel, true_gm = _closed_form_record(b354, gm_factor=gm_factor, seed=seed)
        idents.append(
            identify_landing(
                ship=b354,
                point=point,
                t_s=t,
                heel_rad=heel,
                contact_time_s=30.0,
                settled_time_s=40.0,
            )
        )
    assert all(i.heel_step_f_ratio == 0.0 for i in idents)
    first = merge_identified(None, idents[0])
    assert abs(first.gm_m - true_gm) <= 0.05 * true_gm
    wrong = IdentifiedShip(gm_m=b354.gm_m, gm_std_m=0.005 * b354.gm_m, booked_gm_m=b354.gm_m)
    held = wrong
    for ident in idents[:-1]:
        held = merge_identified(held, ident)
        assert held.gm_m == wrong.gm_m
    held = merge_identified(held, idents[-1])
    assert held.gm_rejection == GMRejection.NONE
    assert abs(held.gm_m - true_gm) <= min(0.05 * true_gm, 3.0 * held.gm_std_m)


# ---------------------------------------------------------------------------- a slow motion
def _short_record(b354, *, swell_fraction, phase, gm_factor=0.95, period_s=13.6, seed=3):
    """Closed form, the windows of an operation's landing: the true ship (GM ``gm_factor`` x
    booked) at rest at her static heels hanging (0-14 s) and loaded (23-39 s, after a 0.1 deg
    free roll the transfer set off), plus a sinusoid of ``period_s`` (a swell, its amplitude a
    fraction of the heel change) through both, 0.02 deg white noise."""
    point = _point()
    true = _true_ship(b354, gm_factor)
    loaded = _loaded(true, point)
    phi0, phi1 = true.static_heel_rad(0.0), loaded.static_heel_rad(0.0)
    lin = RollModel(loaded, point.roll_params).linearize()
    wn, z = 2 * math.pi / lin.natural_period_s, 0.05
    t0, t1 = np.arange(0.0, 14.0, 0.05), np.arange(23.0, 39.0, 0.05)
    roll = 0.1 * DEG * np.exp(-z * wn * (t1 - 23.0)) * np.cos(wn * (t1 - 23.0))
    t = np.concatenate([t0, t1])
    heel = np.concatenate([np.full(t0.size, phi0), phi1 + roll])
    heel = heel + swell_fraction * abs(phi1 - phi0) * np.sin(2 * math.pi * t / period_s + phase)
    heel = heel + np.random.default_rng(seed).normal(0.0, NOISE_RAD, t.size)
    return point, t, heel, true.gm_m


@pytest.mark.parametrize("phase", [0.3, 1.5, 2.5, 4.0])
def test_a_swell_through_both_short_windows_is_found_and_in_the_std(b354, phase):
    """A 13.6 s swell as large as the heel change, no detector's swell given: each window's
    decay fit absorbs it, the joint fit finds it (`find_unmodelled_sinusoid`); the GM is
    within 3 of its stds of the truth, and merged on the booklet (5 % off) the held GM moves
    less than halfway to the fit."""
    from controller.identification import find_unmodelled_sinusoid, merge_identified

    point, t, heel, true_gm = _short_record(b354, swell_fraction=1.0, phase=phase)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=14.0, settled_time_s=23.0
    )
    assert ident.unmodelled_f_ratio > 0.0
    before, after = t < 14.0, t >= 23.0
    f0 = fit_roll_decay(t[before], heel[before], period_guess_s=18.1, free_period=False)
    f1 = fit_roll_decay(t[after], heel[after], period_guess_s=18.3, free_period=False)
    motion = find_unmodelled_sinusoid(t[before], heel[before], f0, t[after], heel[after], f1)
    assert motion is not None and motion.f_ratio > 25.0  # the fits at the booked periods too
    if ident.gm_rejection == GMRejection.NONE:
        assert abs(ident.gm_m - true_gm) <= 3.0 * ident.gm_std_m
    held = merge_identified(None, dataclasses.replace(ident, booked_gm_m=b354.gm_m))
    fit = ident.gm_fit_m
    assert abs(held.gm_m - b354.gm_m) <= 0.5 * abs(fit - b354.gm_m) + 1e-12
    # such a record neither starts nor joins a candidate of a change
    assert held.gm_candidate_fits == 0


def test_a_calm_short_record_is_not_flagged(b354):
    """The same windows without the swell: nothing found, the GM within 1 % of the truth."""
    point, t, heel, true_gm = _short_record(b354, swell_fraction=0.0, phase=0.0)
    ident = identify_landing(
        ship=b354, point=point, t_s=t, heel_rad=heel, contact_time_s=14.0, settled_time_s=23.0
    )
    assert ident.unmodelled_f_ratio == 0.0 and ident.heel_step_f_ratio == 0.0
    assert ident.gm_m == pytest.approx(true_gm, rel=0.01)


def test_the_first_fit_is_weighted_against_the_booklet():
    """No earlier landing: the held GM is the inverse-variance mean of the booked GM (std
    `booked_gm_relative_std` of it) and the fit; a fit beyond the gate is kept out."""
    from controller.identification import merge_identified

    p = IdentificationParams()
    booked, sb = 1.0, p.booked_gm_relative_std * 1.0
    fit = IdentifiedShip(gm_m=0.9, gm_std_m=0.02, kg_shift_m=0.1, booked_gm_m=booked)
    m = merge_identified(None, fit)
    w0, w1 = 1 / sb**2, 1 / 0.02**2
    assert m.gm_m == pytest.approx((w0 * booked + w1 * 0.9) / (w0 + w1))
    assert m.gm_std_m == pytest.approx(1 / math.sqrt(w0 + w1))
    assert m.gm_rejection == GMRejection.NONE
    far = dataclasses.replace(fit, gm_m=booked - 3.5 * math.hypot(sb, 0.02))
    m2 = merge_identified(None, far)
    assert m2.gm_m == booked and m2.gm_rejection & GMRejection.DISAGREES
    assert m2.gm_candidate_m == far.gm_m and m2.gm_candidate_fits == 1
