"""Validation of every file kind: a bad value gives a `ConfigError` naming the key, the value and
the allowed range (ship files, scenario files including ``[faults]``, MPCConfig)."""

from __future__ import annotations

import copy
import importlib.resources
import tomllib
from collections.abc import Callable
from typing import Any

import pytest

from controller.config import MPCConfig
from ship_model import ConfigError, ship_from_dict
from sim.scenario import scenario_from_dict

Doc = dict[str, Any]


def _toml(package: str, name: str) -> Doc:
    return tomllib.loads(importlib.resources.files(package).joinpath(name).read_text())


SHIP = _toml("ship_model.data", "b354.toml")
PAPER = _toml("sim.scenarios", "paper.toml")


def _ship_set(table: str, key: str, value: Any, index: int | None = None) -> Callable[[Doc], None]:
    def f(doc: Doc) -> None:
        if index is None:
            doc[table][key] = value
        else:
            doc[table][key][index] = value

    return f


def _heel_end(value: float) -> Callable[[Doc], None]:
    """Cross curves that end at ``value`` deg (truncated, or the last angle moved out)."""

    def f(doc: Doc) -> None:
        cc = doc["cross_curves"]
        if value > cc["heel_deg"][-1]:
            cc["heel_deg"][-1] = value
            return
        keep = [i for i, h in enumerate(cc["heel_deg"]) if h <= value]
        cc["heel_deg"] = [cc["heel_deg"][i] for i in keep]
        cc["kn_m"] = [[row[i] for i in keep] for row in cc["kn_m"]]

    return f


# (file kind, change, key, value as printed, allowed range as printed)
SHIP_CASES = [
    (_ship_set("ship", "length_m", -140.0), "ship.length_m", "-140", "> 0"),
    (_ship_set("ship", "breadth_m", 0.0), "ship.breadth_m", "0", "> 0"),
    (_ship_set("ship", "depth_m", -1.0), "ship.depth_m", "-1", "> 0"),
    (
        _ship_set("ship", "water_density_kg_m3", 1.025),
        "ship.water_density_kg_m3",
        "1.025",
        "[990, 1050]",
    ),
    (
        _ship_set("ship", "water_density_kg_m3", 1100.0),
        "ship.water_density_kg_m3",
        "1100",
        "[990, 1050]",
    ),
    (_ship_set("condition", "kg_m", -8.88), "condition.kg_m", "-8.88", "> 0"),
    (
        _ship_set("condition", "free_surface_moment_t_m", -2439.0),
        "condition.free_surface_moment_t_m",
        "-2439",
        ">= 0",
    ),
    (
        _ship_set("condition", "displacement_t", 1.0e6),
        "condition.displacement_t",
        "1e+06",
        "t is outside the range",
    ),
    (_ship_set("hydrostatics", "km_m", -3.0, 4), "hydrostatics.km_m", "-3", "> 0"),
    (
        _ship_set("hydrostatics", "waterplane_area_m2", 0.0, 2),
        "hydrostatics.waterplane_area_m2",
        "0",
        "> 0",
    ),
    (_ship_set("hydrostatics", "draft_m", -0.5, 0), "hydrostatics.draft_m", "-0.5", "> 0"),
    (_heel_end(45.0), "cross_curves.heel_deg", "45", "at least 60 deg"),
    (_heel_end(120.0), "cross_curves.heel_deg", "120", "beyond 90 deg"),
]

SCENARIO_CASES = [
    ({"container": {"mass_t": -3.0}}, "container.mass_t", "-3", "(0, 80] t"),
    ({"container": {"mass_t": 120.0}}, "container.mass_t", "120", "(0, 80] t"),
    ({"container": {"height_m": 9.0}}, "container.height_m", "9", "[0.5, 4] m"),
    ({"container": {"y_m": 12.0}}, "container.y_m", "12", "[-11, 11] m"),
    ({"container": {"x_m": -5.0}}, "container.x_m", "-5", "[0, 140] m"),
    ({"container": {"start_height_m": 50.0}}, "container.start_height_m", "50", "(0, 40] m"),
    ({"roll": {"initial_heel_deg": 45.0}}, "roll.initial_heel_deg", "45", "[-30, 30] deg"),
    ({"roll": {"initial_rate_deg_s": 20.0}}, "roll.initial_rate_deg_s", "20", "[-10, 10] deg/s"),
    ({"swell": {"peak_period_s": 1.0}}, "swell.peak_period_s", "1", "[2, 40] s"),
    ({"swell": {"n_components": 4}}, "swell.n_components", "4", "[8, 4096]"),
    ({"hoist": {"max_speed_m_s": 9.0}}, "hoist.max_speed_m_s", "9", "(0, 5]"),
    ({"plant": {"gm_factor": 0.0}}, "plant.gm_factor", "0", "(0, 5]"),
    ({"plant": {"hoist_lag_s": 3.0}}, "plant.hoist_lag_s", "3", "[0.005, 2] s"),
    (
        {"plant": {"contact_stiffness_n_m": 10.0}},
        "plant.contact_stiffness_n_m",
        "10",
        "[100000, 1e+10] N/m",
    ),
    ({"sensors": {"gap_latency_s": 2.0}}, "sensors.gap_latency_s", "2", "[0, 1] s"),
    ({"sensors": {"gap_rate_hz": 0.0}}, "sensors.gap_rate_hz", "0", "(0, 1000] Hz"),
    ({"sim": {"dt_s": 0.1}}, "sim.dt_s", "0.1", "[1e-05, 0.01] s"),
    ({"sim": {"water_level_m": -50.0}}, "sim.water_level_m", "-50", "[-30, 10] m"),
    (
        {"gantry": [{"time_s": -1.0, "mass_t": 10.0, "x_m": 50, "y_m": 0, "z_m": 14}]},
        "gantry[0].time_s",
        "-1",
        "[0, inf) s",
    ),
    (
        {
            "gantry": [
                {"time_s": 1.0, "mass_t": 10.0, "x_m": 50, "y_m": 0, "z_m": 14, "ramp_s": 90.0}
            ]
        },
        "gantry[0].ramp_s",
        "90",
        "[0, 60] s",
    ),
    (
        {"static_baseline": {"creep_speed_m_s": 2.0}},
        "static_baseline.creep_speed_m_s",
        "2",
        "(0, 1]",
    ),
    ({"faults": {"gap_burst_duration_s": 3.0}}, "faults.gap_burst_duration_s", "3", "(0, 2] s"),
    ({"faults": {"gap_spike_rate_hz": 50.0}}, "faults.gap_spike_rate_hz", "50", "[0, 20] 1/s"),
    ({"faults": {"latency_jitter_s": 1.5}}, "faults.latency_jitter_s", "1.5", "[0, 1] s"),
    ({"faults": {"stale_probability": 1.5}}, "faults.stale_probability", "1.5", "[0, 1]"),
    ({"faults": {"drive_speed_factor": 0.0}}, "faults.drive_speed_factor", "0", "(0, 1]"),
    (
        {"faults": {"solver_timeout_iterations": 0}},
        "faults.solver_timeout_iterations",
        "0",
        "[1, 1000]",
    ),
]

MPC_CASES = [
    ({"dt_s": 3.0}, "dt_s", "3", "[0.005, 2] s"),
    ({"horizon_steps": 5}, "horizon_steps", "5", "[10, 400] steps"),
    ({"hoist": {"max_jerk_m_s3": -1.0}}, "hoist.max_jerk_m_s3", "-1", "(0, 100] m/s^3"),
    ({"hoist": {"drive_lag_s": 10.0}}, "hoist.drive_lag_s", "10", "[0.001, 5] s"),
    (
        {"weights": {"acceleration_weight_s4_m2": 0.0}},
        "weights.acceleration_weight_s4_m2",
        "0",
        "(0, 1e+06]",
    ),
    ({"landing": {"gap_target_m": 0.5}}, "landing.gap_target_m", "0.5", "[-1, 0) m"),
    ({"landing": {"touchdown_speed_m_s": 1.0}}, "landing.touchdown_speed_m_s", "1", "(0, 0.5] m/s"),
    (
        {"landing": {"transfer_period_factor": 11.0}},
        "landing.transfer_period_factor",
        "11",
        "[0, 10]",
    ),
    (
        {"estimator": {"innovation_gate_sigma": 1.0}},
        "estimator.innovation_gate_sigma",
        "1",
        "[2, 1000]",
    ),
    ({"estimator": {"max_rejected_steps": 0}}, "estimator.max_rejected_steps", "0", "[1, 1000]"),
    (
        {"estimator": {"drive_lag_replan_factor": 0.5}},
        "estimator.drive_lag_replan_factor",
        "0.5",
        "[1, 100]",
    ),
    ({"measurement": {"timing_tolerance": 1.0}}, "measurement.timing_tolerance", "1", "[0, 1)"),
    (
        {"measurement": {"max_plan_hold_steps": 500}},
        "measurement.max_plan_hold_steps",
        "500",
        "[0, 400]",
    ),
    ({"solver": {"osqp_max_iter": 5}}, "solver.osqp_max_iter", "5", "[10, 100000]"),
]


def _check_message(msg: str, key: str, value: str, allowed: str) -> None:
    assert key in msg, msg
    # the key first (after any file or table prefix), then the value and the allowed range
    after_key = msg[msg.index(key) + len(key) :]
    assert value in after_key, (value, msg)
    assert allowed in after_key, (allowed, msg)


@pytest.mark.parametrize(
    ("change", "key", "value", "allowed"), SHIP_CASES, ids=[c[1] for c in SHIP_CASES]
)
def test_bad_ship_file_value_names_key_value_and_range(change, key, value, allowed):
    doc = copy.deepcopy(SHIP)
    change(doc)
    with pytest.raises(ConfigError) as err:
        ship_from_dict(doc)
    _check_message(str(err.value), key, value, allowed)


@pytest.mark.parametrize(
    ("changes", "key", "value", "allowed"), SCENARIO_CASES, ids=[c[1] for c in SCENARIO_CASES]
)
def test_bad_scenario_value_names_key_value_and_range(changes, key, value, allowed):
    doc = copy.deepcopy(PAPER)
    for table, values in changes.items():
        if isinstance(values, dict):
            doc.setdefault(table, {}).update(values)
        else:
            doc[table] = values
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(doc)
    _check_message(str(err.value), key, value, allowed)


@pytest.mark.parametrize(
    ("doc", "key", "value", "allowed"), MPC_CASES, ids=[c[1] for c in MPC_CASES]
)
def test_bad_mpc_config_value_names_key_value_and_range(doc, key, value, allowed):
    with pytest.raises(ConfigError) as err:
        MPCConfig.from_dict(doc)
    _check_message(str(err.value), key, value, allowed)


def test_a_scenarios_controller_table_is_validated_as_an_mpc_config():
    from sim.closed_loop import make_controller

    pytest.importorskip("controller.mpc")
    doc = copy.deepcopy(PAPER)
    doc["controller"] = {"landing": {"touchdown_speed_m_s": 1.0}}
    sc = scenario_from_dict(doc)
    with pytest.raises(ConfigError) as err:
        make_controller("mpc", sc)
    _check_message(str(err.value), "landing.touchdown_speed_m_s", "1", "(0, 0.5] m/s")


def test_enough_cases():
    # at least 30 bad values across the three file kinds, each naming key, value and range
    assert len(SHIP_CASES) + len(SCENARIO_CASES) + len(MPC_CASES) >= 30
    assert min(len(SHIP_CASES), len(SCENARIO_CASES), len(MPC_CASES)) >= 10
