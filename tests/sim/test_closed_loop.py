"""Closed loop with the baselines; swell wiring; determinism; the result's JSON."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.interface import Measurement, Phase
from ship_model.constants import G_M_S2
from sim.baselines import ReactiveBaseline, StaticBaseline
from sim.closed_loop import make_controller, run
from sim.plant import build_plant, initial_state, transition


@pytest.fixture(scope="module")
def paper_runs():
    from sim.scenario import load_scenario

    sc = load_scenario("paper")
    sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=45.0))
    return sc, {
        c: run(sc, make_controller(c, sc), controller_name=c) for c in ("static", "reactive")
    }


@pytest.mark.parametrize("name", ["static", "reactive"])
def test_baselines_land_the_paper_case_without_early_contact(paper_runs, name):
    sc, runs = paper_runs
    m = runs[name].metrics
    assert m.landed and m.transferred
    assert not m.early_contact and not m.dropped_load
    assert m.command_violations == 0
    assert m.min_gap_m > 0.0
    assert m.landing_time_s > m.time_optimal_s
    # creep-speed landings: between 2 cm/s and 0.25 m/s closing on the rolling deck
    assert -0.25 < m.touchdown_rel_velocity_m_s < -0.02
    # the weight is on the deck at the end: the plant's static heel is ship_model's for the
    # container added at the landing surface, and the contact holds the weight
    c = sc.container
    loaded = sc.ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m)
    assert m.static_heel_final_deg == pytest.approx(
        math.degrees(loaded.static_heel_rad()), rel=1e-3
    )
    f_end = runs[name].series["contact_force_n"][-1]
    assert f_end == pytest.approx(sc.container.mass_kg * G_M_S2, rel=0.05)


def test_static_baseline_lands_hard_on_the_rolling_ship(paper_runs):
    _, runs = paper_runs
    s, r = runs["static"].metrics, runs["reactive"].metrics
    # creep speed 0.1 m/s plus the deck's motion: about 0.1 m/s (recorded in the report)
    assert abs(s.touchdown_rel_velocity_m_s) > 0.08
    # the conventional method spends long in its slow-down zone: more than 1.8x the optimum
    assert s.landing_time_ratio > 1.8
    assert r.landing_time_s < s.landing_time_s


def test_phases_advance_in_order(paper_runs):
    _, runs = paper_runs
    for res in runs.values():
        ph = res.ticks["phase"]
        assert ph[0] == Phase.APPROACH and ph[-1] == Phase.RELEASED
        assert np.all(np.diff(ph) >= 0)
        assert res.ticks["t_s"].size == 900  # 45 s / 0.05 s


def test_run_is_deterministic_and_json_is_complete(make_scenario, check_promised_keys):
    sc = make_scenario({"sim": {"duration_s": 6.0}})
    a = run(sc, make_controller("reactive", sc))
    b = run(sc, make_controller("reactive", sc))
    for k in a.series:
        np.testing.assert_array_equal(a.series[k], b.series[k])
    np.testing.assert_array_equal(a.ticks["gap_meas_m"], b.ticks["gap_meas_m"])
    d = json.loads(a.to_json(series=True, series_every_s=0.5))
    check_promised_keys(d)
    assert len(d["series"]["t_s"]) == 13  # 0, 0.5, ..., 6.0 s
    assert d["landing_time_s"] is None  # 6 s is not enough to land


def test_swell_drives_the_plant_as_the_linear_response(make_scenario):
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 0.0, "quadratic_damping_n_m_s2": 0.0},
            "swell": {"enabled": True, "roll_amplitude_deg": 1.0, "peak_period_s": 12.0},
            "sim": {"dt_s": 0.005, "control_period_s": 0.05, "duration_s": 60.0},
        }
    )
    P = build_plant(sc)
    comps = P.swell
    assert comps is not None
    assert math.degrees(comps.significant_roll_rad) == pytest.approx(1.0, rel=1e-12)
    # the linear steady-state response to the same harmonics
    c = P.restoring_slope_n_m_rad(0.0)
    w, a, th = comps.omega_rad_s, comps.amplitude_n_m, comps.phase_rad
    h = 1.0 / (c - P.inertia_kg_m2 * w**2 + 1j * P.linear_damping_n_m_s * w)
    assert 2.0 * math.sqrt(float(np.sum(np.abs(a * h) ** 2)) / 2.0) == pytest.approx(
        math.radians(1.0), rel=1e-9
    )
    t = np.arange(0, P.n_steps + 1) * P.dt_s
    lin = np.real(np.exp(1j * (np.outer(t, w) + th)) @ (a * h))
    lin_rate = np.real(np.exp(1j * th) @ (1j * w * a * h))
    # steady_start (the default) starts the plant in that steady state
    s = initial_state(sc, P)
    assert s.heel_rad == pytest.approx(float(lin[0]), rel=1e-9, abs=1e-15)
    assert s.roll_rate_rad_s == pytest.approx(float(lin_rate), rel=1e-9, abs=1e-15)
    heel = [s.heel_rad]
    for _ in range(P.n_steps):
        s = transition(s, 0.0, P)
        heel.append(s.heel_rad)
    err = np.array(heel) - lin
    assert np.sqrt(np.mean(err**2)) < 0.02 * np.sqrt(np.mean(lin**2))
    # the half-step moment series is the components' sum
    k = 1234
    assert P.swell_half_step_n_m[2 * k] == pytest.approx(
        float(comps.moment_n_m(np.array([k * P.dt_s]))[0]), rel=1e-9
    )


def test_swell_by_moment_amplitude(make_scenario):
    sc = make_scenario({"swell": {"enabled": True, "moment_amplitude_n_m": 2.0e6}})
    P = build_plant(sc)
    assert P.swell.significant_moment_n_m == pytest.approx(2.0e6, rel=1e-12)
    series = np.asarray(P.swell_half_step_n_m)
    # significant amplitude 2*std over the 90 s record: near the target (irregular sea)
    assert 2.0 * np.std(series) == pytest.approx(2.0e6, rel=0.35)


def test_busy_ship_other_gantries_list_the_ship(make_scenario):
    from sim.scenario import load_scenario

    sc = load_scenario("busy_ship")
    sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=25.0))
    res = run(sc, make_controller("reactive", sc))
    heel = res.series["heel_rad"]
    t = res.series["t_s"]
    # the 40 t at -7 m (starboard) from t = 2 s lifts port: the heel swings positive first
    after = (t > 3.0) & (t < 12.0)
    loaded = sc.ship.add_mass(40e3, 35.0, -7.0, 14.8).static_heel_rad()
    assert loaded > 0 and heel[after].max() > 1.5 * loaded
    assert np.all(heel[t < 2.0] == 0.0)


finite_or_not = st.one_of(
    st.floats(min_value=-100, max_value=100),
    st.just(math.nan),
    st.just(math.inf),
    st.floats(min_value=-1e6, max_value=1e6),
)


@settings(max_examples=60, deadline=None)
@given(
    seq=st.lists(
        st.tuples(finite_or_not, finite_or_not, finite_or_not, finite_or_not, finite_or_not),
        min_size=1,
        max_size=40,
    )
)
def test_baseline_commands_stay_within_limits_for_any_measurements(paper, seq):
    task = paper.task()
    vmax, dv = task.hoist.max_speed_m_s, task.hoist.max_accel_m_s2 * task.control_period_s
    for ctrl in (StaticBaseline(task), ReactiveBaseline(task)):
        u_prev = 0.0
        for i, (gap, pos, spd, force, heel) in enumerate(seq):
            cmd = ctrl.step(Measurement(0.05 * i, gap, pos, spd, force, heel))
            u = cmd.hoist_speed_ref_m_s
            assert math.isfinite(u) and abs(u) <= vmax
            assert abs(u - u_prev) <= dv * (1 + 1e-9)
            u_prev = u


@pytest.fixture(scope="module")
def landings():
    """Each bundled scenario landed by each controller, stopped 0.5 s after first contact."""
    from sim.scenario import list_scenarios, load_scenario

    cache: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in cache:
            sc = load_scenario(name)
            cache[name] = {
                c: run(sc, make_controller(c, sc), controller_name=c, stop_after_contact_s=0.5)
                for c in ("mpc", "static", "reactive")
            }
        return cache[name]

    get.names = list_scenarios()  # type: ignore[attr-defined]
    return get


@pytest.mark.parametrize("scenario", ["paper", "swell", "busy_ship", "light_container"])
def test_mpc_lands_softer_than_both_baselines(landings, scenario):
    pytest.importorskip("controller.mpc")
    runs = landings(scenario)
    m = runs["mpc"].metrics
    assert m.landed and not m.early_contact and not m.dropped_load
    assert m.command_violations == 0 and m.jerk_violations == 0
    assert runs["mpc"].info["stopped_early"]
    for name in ("static", "reactive"):
        b = runs[name].metrics
        assert b.landed
        assert abs(m.touchdown_rel_velocity_m_s) < 0.5 * abs(b.touchdown_rel_velocity_m_s), name
    assert m.landing_time_s < runs["static"].metrics.landing_time_s
    # the run really stopped 0.5 s after the first contact
    assert runs["mpc"].series["t_s"][-1] == pytest.approx(m.landing_time_s + 0.5, abs=0.06)


def test_landing_and_release_settle_at_the_new_loading_conditions_static_heel(make_scenario):
    # a whole landing and release (reactive baseline) on a heavily damped ship: the plant comes
    # to rest at ship_model's static heel for the ship with the container on board
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 0.0, "linear_damping_ratio": 1.0},
            "plant": {"heave_damping_ratio": 1.0},
            "sim": {"dt_s": 0.002, "duration_s": 75.0},
        }
    )
    res = run(sc, make_controller("reactive", sc))
    m = res.metrics
    assert m.landed and m.transferred and m.released
    assert res.series["rope_force_n"][-1] == 0.0  # released: the ship carries it all
    # the baseline releases on a slack rope, then pays out its slack and holds the hook: the
    # slack plus at most the braking distance from the slack's speed at a_max, and the drive's lag
    cfg = sc.reactive_baseline
    brake_m = cfg.slack_speed_m_s**2 / (2.0 * sc.hoist.max_accel_m_s2)
    assert cfg.slack_m <= m.payout_after_release_m < cfg.slack_m + brake_m + 0.1
    c = sc.container
    loaded = sc.ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m)
    heel = res.series["heel_rad"]
    assert np.ptp(heel[-2500:]) < 1e-7  # at rest over the last 5 s
    assert heel[-1] == pytest.approx(loaded.static_heel_rad(), rel=1e-3)
    assert heel[-1] == pytest.approx(math.radians(m.static_heel_final_deg), abs=1e-7)
    assert res.series["heave_m"][-1] == pytest.approx(loaded.draft_m - sc.ship.draft_m, rel=2e-3)
    # with the container's centre of gravity half its height higher the heel is 0.3 % larger:
    # the plant's container stays level, its weight acts at the landing surface
    at_cg = sc.ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m + 0.5 * c.height_m)
    assert heel[-1] == pytest.approx(at_cg.static_heel_rad(), rel=5e-3)


def test_mpc_period_must_match_the_control_period(make_scenario):
    from ship_model import ConfigError

    sc = make_scenario({"controller": {"dt_s": 0.1}})
    with pytest.raises(ConfigError, match="controller.dt_s"):
        make_controller("mpc", sc)
    with pytest.raises(ConfigError, match="not one of"):
        make_controller("pid", sc)


def test_baselines_take_a_missing_gap_as_a_dropout(paper):
    from controller.interface import Status

    task = paper.task()
    for ctrl in (StaticBaseline(task), ReactiveBaseline(task)):
        ok = ctrl.step(Measurement(0.0, 10.0, 20.0, 0.0, 3.5e5))
        assert ok.status == Status.OK
        # None (controller.interface: no reading) is a dropout, dead-reckoned from the encoder
        cmd = ctrl.step(Measurement(0.05, None, 19.9, -0.1, 3.5e5))
        assert cmd.status == Status.GAP_DROPOUT and math.isfinite(cmd.hoist_speed_ref_m_s)
        assert ctrl._gap(Measurement(0.1, None, 19.5, -0.1, 3.5e5)) == (pytest.approx(9.5), True)


def test_make_controller_builds_one_backend_bounded_by_iterations(monkeypatch):
    """The MPC's QP backend is built once (one representative solve), with the budget's time
    limit (`sim.task.NO_TIME_LIMIT_S`), not built and then replaced; so is its primer's
    (``solver.prime_on_reset``, a controller of its own)."""
    from controller.qp_daqp import DAQPBackend
    from sim.scenario import load_scenario
    from sim.task import NO_TIME_LIMIT_S

    built: list[DAQPBackend] = []
    init = DAQPBackend.__init__

    def counting_init(self, *args, **kwargs):
        built.append(self)
        init(self, *args, **kwargs)

    monkeypatch.setattr(DAQPBackend, "__init__", counting_init)
    sc = load_scenario("paper")
    sc = sc.replace(controller={**sc.controller, "backend": "daqp"})
    ctl = make_controller("mpc", sc)
    assert built == [ctl.backend, ctl._primer.backend]
    assert ctl.backend.time_limit_s == NO_TIME_LIMIT_S
    assert ctl._primer.backend.time_limit_s == NO_TIME_LIMIT_S
