"""Scenario files: the bundled ones load; unknown keys and bad values raise naming them."""

from __future__ import annotations

import math

import pytest

from ship_model import ConfigError
from sim.scenario import list_scenarios, load_scenario, scenario_from_dict


def test_bundled_scenarios_all_load_with_their_features():
    names = list_scenarios()
    assert {"paper", "swell", "busy_ship", "light_container"} <= set(names)
    loaded = {n: load_scenario(n) for n in names}
    for sc in loaded.values():
        assert sc.description and sc.ship.name == "B-354"
    paper = loaded["paper"]
    assert paper.container.mass_kg == pytest.approx(36e3)
    assert paper.container.y_m == pytest.approx(0.4 * paper.ship.breadth_m)
    assert paper.sim.steps_per_control == 50
    assert loaded["swell"].swell.enabled
    assert len(loaded["busy_ship"].gantries) == 2
    assert loaded["light_container"].container.mass_kg < 10e3


def test_defaults_fill_every_key(paper):
    sc = scenario_from_dict({})
    assert sc.ship.name == "B-354"
    assert sc.container.x_m == pytest.approx(0.5 * sc.ship.length_m)
    assert sc.container.surface_height_m == pytest.approx(sc.ship.depth_m)
    assert sc.initial_heel_rad == pytest.approx(sc.ship.static_heel_rad(0.0))
    assert not sc.swell.enabled and sc.gantries == ()


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"container": {"mass_t": -3.0}}, "container.mass_t: -3 t is outside"),
        ({"container": {"mass_t": 90.0}}, "container.mass_t"),
        ({"container": {"y_m": 12.0}}, "container.y_m"),
        ({"container": {"colour": "red"}}, "container.colour: unknown key"),
        ({"container": {"mass_t": "heavy"}}, "container.mass_t: expected a number"),
        ({"container": {"start_height_m": 39.0}}, "container.start_height_m"),
        ({"roll": {"linear_damping_ratio": 1.5}}, "roll.linear_damping_ratio"),
        ({"roll": {"initial_heel_deg": 45.0}}, "roll.initial_heel_deg"),
        ({"swell": {"enabled": 1}}, "swell.enabled: expected true or false"),
        ({"swell": {"peak_period_s": 1.0}}, "swell.peak_period_s"),
        ({"swell": {"steady_start": "yes"}}, "swell.steady_start: expected true or false"),
        ({"swell": {"roll_amplitude_deg": 1.0, "moment_amplitude_n_m": 1e6}}, "give at most one"),
        ({"plant": {"gm_factor": 0.0}}, "plant.gm_factor"),
        ({"plant": {"rope_stiffness": 1.0}}, "plant.rope_stiffness: unknown key"),
        ({"sensors": {"gap_dropout_probability": 1.0}}, "sensors.gap_dropout_probability"),
        ({"sensors": {"inclinometer_noise_std_deg": -1.0}}, "sensors.inclinometer_noise_std_deg"),
        ({"hoist": {"max_speed_m_s": 0.0}}, "hoist.max_speed_m_s"),
        ({"sim": {"control_period_s": 0.0505}}, "sim.control_period_s"),
        ({"sim": {"seed": 1.5}}, "sim.seed: expected an integer"),
        ({"static_baseline": {"creep_speed_m_s": 0.0}}, "static_baseline.creep_speed_m_s"),
        ({"reactive_baseline": {"gain": 1.0}}, "reactive_baseline.gain: unknown key"),
        ({"gantry": [{"time_s": 1.0, "mass_t": 10.0, "x_m": 50.0, "y_m": 0.0}]}, "gantry[0].z_m"),
        (
            {"gantry": [{"time_s": 1.0, "mass_t": 0.0, "x_m": 50, "y_m": 0, "z_m": 10}]},
            "gantry[0].mass_t",
        ),
        (
            {"gantry": [{"time_s": 1.0, "mass_t": 10.0, "x_m": 50, "y_m": 30.0, "z_m": 10}]},
            "gantry[0].y_m",
        ),
        ({"weather": {"wind": 3}}, "weather: unknown table"),
        ({"ship": {"name": "no_such_ship"}}, "ship.name"),
    ],
)
def test_bad_scenarios_raise_naming_the_key(make_scenario, changes, needle):
    with pytest.raises(ConfigError) as err:
        make_scenario(changes)
    assert needle in str(err.value)


def test_load_scenario_from_file_names_the_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text("[container]\nmass_t = -3\n")
    with pytest.raises(ConfigError, match=r"mine\.toml: container\.mass_t: -3 t"):
        load_scenario(p)
    p.write_text("[container\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(p)
    with pytest.raises(ConfigError, match="neither a bundled scenario"):
        load_scenario("no_such_scenario")
    p.write_text('[scenario]\nname = "mine"\n[container]\nmass_t = 20.0\ny_m = -5.0\n')
    sc = load_scenario(p)
    assert sc.name == "mine" and sc.container.mass_kg == 20e3 and sc.source == str(p)


def test_units_are_converted_once(make_scenario):
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 2.0, "initial_rate_deg_s": -0.5},
            "sensors": {"inclinometer_bias_deg": 0.2},
            "gantry": [{"time_s": 1.0, "mass_t": -12.5, "x_m": 50, "y_m": 3, "z_m": 14}],
        }
    )
    assert sc.roll.initial_heel_rad == pytest.approx(math.radians(2.0))
    assert sc.roll.initial_rate_rad_s == pytest.approx(math.radians(-0.5))
    assert sc.sensors.inclinometer_bias_rad == pytest.approx(math.radians(0.2))
    assert sc.gantries[0].mass_kg == pytest.approx(-12.5e3)


def test_task_is_the_booked_belief(make_scenario):
    sc = make_scenario({"plant": {"gm_factor": 0.8}, "controller": {"horizon_steps": 40}})
    task = sc.task()
    assert task.ship is sc.ship  # the plant's mismatch is not in the task
    assert task.controller_config["horizon_steps"] == 40
    assert task.container_moment_n_m == pytest.approx(-36e3 * 9.81 * 8.8)
    # the static landing height: deck at the static heel with the container's sinkage
    h = task.static_landing_height_m()
    heel = sc.ship.static_heel_rad(task.container_moment_n_m)
    assert heel < 0
    assert h == pytest.approx(task.deck_height_m(heel, sc.ship.sinkage_m(36e3)), abs=1e-12)
    assert h < task.deck_height_m(0.0)
