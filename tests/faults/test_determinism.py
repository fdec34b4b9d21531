"""Determinism: the same scenario and seed give bit-identical JSON results (without wall-clock
figures), faults, swell and sensor noise included; another seed gives other results."""

from __future__ import annotations

import copy
import importlib.resources
import json
import tomllib

import pytest

from sim.closed_loop import make_controller, run
from sim.scenario import scenario_from_dict

pytest.importorskip("controller.mpc")

FAULTS = {
    "gap_dropout_rate_hz": 2.0,
    "gap_spike_rate_hz": 0.5,
    "latency_jitter_s": 0.03,
    "stale_probability": 0.05,
    "corrupt_field": "rope_force_n",
    "corrupt_value": float("nan"),
    "corrupt_rate_hz": 0.5,
    "solver_fault": "timeout",
    "solver_fault_start_s": 4.0,
    "solver_fault_duration_s": 0.5,
}


def _scenario(seed: int, duration_s: float = 8.0):
    doc = tomllib.loads(
        importlib.resources.files("sim.scenarios").joinpath("swell.toml").read_text()
    )
    doc = copy.deepcopy(doc)
    doc["faults"] = dict(FAULTS)
    doc["sim"].update(seed=seed, duration_s=duration_s)
    return scenario_from_dict(doc, name="swell")


def _json(seed: int) -> str:
    sc = _scenario(seed)
    ctl = make_controller("mpc", sc)  # its QP bounded by iterations (sim.task.budget_backend)
    res = run(sc, ctl, controller_name="mpc")
    return res.to_json(series=True, series_every_s=0.01, timing=False)


def test_same_scenario_and_seed_give_bit_identical_json():
    a, b = _json(7), _json(7)
    assert a == b
    d = json.loads(a)
    # the JSON holds the run (series, ticks, metrics, what was injected), not just a summary
    assert len(d["series"]["heel_rad"]) == 801 and len(d["ticks"]["status"]) == 160
    injected = d["info"]["faults_injected"]
    assert injected["gap_dropout"] > 0 and injected["solver_fault"] == 10
    assert "step_time_us" not in d and "step_time_s" not in d["ticks"]


def test_another_seed_gives_other_results():
    a, b = json.loads(_json(7)), json.loads(_json(8))
    assert a["series"]["heel_rad"] != b["series"]["heel_rad"]  # another swell
    assert a["ticks"]["gap_meas_m"] != b["ticks"]["gap_meas_m"]  # other noise and faults
