"""MPCConfig: defaults, TOML round trip, unknown keys, errors that name the field."""

from __future__ import annotations

import dataclasses
import re

import pytest
import tomli_w

from controller.config import (
    CostWeights,
    EstimatorParams,
    HoistLimits,
    LandingParams,
    MeasurementLimits,
    MPCConfig,
    SolverSettings,
)
from ship_model.errors import ConfigError

SECTIONS = [
    HoistLimits,
    CostWeights,
    LandingParams,
    EstimatorParams,
    MeasurementLimits,
    SolverSettings,
]


def test_defaults_are_valid_and_round_trip_through_toml(tmp_path) -> None:
    cfg = MPCConfig()
    assert cfg.horizon_s == pytest.approx(5.0)
    path = tmp_path / "cfg.toml"
    path.write_text(tomli_w.dumps(cfg.to_dict()))
    assert MPCConfig.from_toml(path) == cfg
    # a file lists only what it changes
    path.write_text('backend = "daqp"\n[hoist]\nmax_jerk_m_s3 = 3.0\n')
    loaded = MPCConfig.from_toml(path)
    assert loaded.backend == "daqp" and loaded.hoist.max_jerk_m_s3 == 3.0
    assert loaded.weights == CostWeights()


@pytest.mark.parametrize(
    ("doc", "pattern"),
    [
        ({"horizon_steps": 5}, r"horizon_steps: 5 steps is outside the allowed range \[10, 400\]"),
        ({"horizon_steps": 50.5}, r"horizon_steps: expected an integer"),
        ({"dt_s": "0.1"}, r"dt_s: expected a real number"),
        ({"backend": "gurobi"}, r"backend: 'gurobi' is not one of the allowed values"),
        ({"hoist": {"max_jerk_m_s3": -1.0}}, r"hoist\.max_jerk_m_s3: -1 m/s\^3 .*\(0, 100\]"),
        ({"hoist": {"drive_lag_s": float("nan")}}, r"hoist\.drive_lag_s: must be finite"),
        ({"hoist": {"max_lowering_speed_m_s": True}}, r"hoist\.max_lowering_speed_m_s"),
        ({"weights": {"acceleration_weight_s4_m2": 0.0}}, r"weights\.acceleration_weight_s4_m2"),
        ({"weights": {"terminal_cost": "lqr"}}, r"weights\.terminal_cost: 'lqr'"),
        ({"landing": {"gap_target_m": 0.0}}, r"landing\.gap_target_m: 0 m .*\[-1, 0\)"),
        ({"landing": {"liftoff_gap_m": 0.005}}, r"landing\.liftoff_gap_m: 0\.005 m must exceed"),
        ({"estimator": {"max_rejected_steps": 0}}, r"estimator\.max_rejected_steps"),
        ({"measurement": {"hoist_position_max_m": -200.0}}, r"measurement\.hoist_position_max_m"),
        ({"solver": {"osqp_polishing": 1}}, r"solver\.osqp_polishing: expected true or false"),
        ({"solver": {"prime_on_reset": "yes"}}, r"solver\.prime_on_reset: expected true or false"),
        ({"hoist": {"foo": 1.0}}, r"hoist: unknown key\(s\) \['foo'\]"),
        ({"foo": 1.0}, r"config: unknown key\(s\) \['foo'\]"),
        ({"hoist": 1.0}, r"hoist: expected a table"),
        ({"dt_s": {"x": 1}}, r"dt_s: expected a value, got a table"),
    ],
)
def test_bad_values_raise_config_error_naming_the_field(doc, pattern) -> None:
    with pytest.raises(ConfigError, match=pattern):
        MPCConfig.from_dict(doc)


def test_replace_validates_and_files_errors_name_the_file(tmp_path) -> None:
    cfg = MPCConfig()
    with pytest.raises(ConfigError, match="hoist.max_acceleration_m_s2"):
        dataclasses.replace(cfg.hoist, max_acceleration_m_s2=0.0)
    with pytest.raises(ConfigError, match="hoist: expected a HoistLimits"):
        dataclasses.replace(cfg, hoist={"max_jerk_m_s3": 1.0})
    bad = tmp_path / "bad.toml"
    bad.write_text("dt_s = = 0.1\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        MPCConfig.from_toml(bad)
    with pytest.raises(ConfigError, match="cannot be read"):
        MPCConfig.from_toml(tmp_path / "missing.toml")


@pytest.mark.parametrize("cls", [MPCConfig, *SECTIONS])
def test_every_field_is_documented_and_range_checked(cls) -> None:
    doc = cls.__doc__ or ""
    ranges = getattr(cls, "_RANGES", {})
    for f in dataclasses.fields(cls):
        assert re.search(rf"\b{f.name}\b", doc), f"{cls.__name__}.{f.name} is undocumented"
        if f.type in ("float", "int") and cls is not MPCConfig:
            assert f.name in ranges, f"{cls.__name__}.{f.name} has no range check"


def test_deadline_defaults_to_the_sample_and_may_not_exceed_it() -> None:
    cfg = MPCConfig()
    assert cfg.deadline_s is None and cfg.solve_deadline_s == cfg.dt_s
    assert "deadline_s" not in cfg.to_dict()  # TOML has no null: omitted means the default
    assert MPCConfig.from_dict(cfg.to_dict()) == cfg
    short = MPCConfig(dt_s=0.05, deadline_s=0.01)
    assert short.solve_deadline_s == 0.01
    assert MPCConfig.from_dict(short.to_dict()) == short
    with pytest.raises(ConfigError, match=r"deadline_s: 0.2 s exceeds dt_s = 0.1 s"):
        MPCConfig(dt_s=0.1, deadline_s=0.2)
    with pytest.raises(ConfigError, match=r"deadline_s: 0.06 s exceeds dt_s = 0.05 s"):
        MPCConfig(deadline_s=0.06)  # the default sample
    with pytest.raises(ConfigError, match="deadline_s"):
        MPCConfig(deadline_s=-1.0)
    with pytest.raises(ConfigError, match="deadline_s"):
        MPCConfig(deadline_s="fast")
