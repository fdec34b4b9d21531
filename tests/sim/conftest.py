"""Fixtures for the simulator tests: the bundled paper scenario and editable copies of it."""

from __future__ import annotations

import copy
import importlib.resources
import tomllib
from collections.abc import Callable
from typing import Any

import pytest

from sim.scenario import Scenario, load_scenario, scenario_from_dict

#: The metrics a run's JSON promises (the CLI's ``--json`` and `SimResult.to_json`).
PROMISED_KEYS = (
    "touchdown_rel_velocity_m_s",
    "landing_time_s",
    "time_optimal_s",
    "min_gap_m",
    "early_contact",
    "dropped_load",
    "peak_contact_force_n",
    "residual_roll_deg",
    "transfer_duration_s",
    "cycle_time_s",
    "caused_roll_deg",
    "free_roll_deg",
    "heel_change_deg",
    "caused_roll_fraction",
    "step_time_us",
)


def _check_promised_keys(d: dict[str, Any]) -> None:
    for key in PROMISED_KEYS:
        assert key in d, key
    assert set(d["step_time_us"]) >= {"median", "p99", "max"}


@pytest.fixture(scope="session")
def check_promised_keys() -> Callable[[dict[str, Any]], None]:
    """``check_promised_keys(d)``: a run's JSON ``d`` holds every promised metric."""
    return _check_promised_keys


@pytest.fixture(scope="session")
def paper() -> Scenario:
    """The bundled ``paper`` scenario."""
    return load_scenario("paper")


@pytest.fixture(scope="session")
def paper_doc_master() -> dict[str, Any]:
    text = importlib.resources.files("sim.scenarios").joinpath("paper.toml").read_text()
    return tomllib.loads(text)


@pytest.fixture
def paper_doc(paper_doc_master: dict[str, Any]) -> dict[str, Any]:
    """A fresh copy of the paper scenario's document (file units)."""
    return copy.deepcopy(paper_doc_master)


@pytest.fixture
def make_scenario(paper_doc: dict[str, Any]) -> Callable[..., Scenario]:
    """``make_scenario({"plant": {"gm_factor": 0.9}})``: the paper scenario with tables updated."""

    def make(changes: dict[str, Any] | None = None, **kw: Any) -> Scenario:
        doc = copy.deepcopy(paper_doc)
        for table, values in (changes or {}).items():
            if isinstance(values, dict):
                doc.setdefault(table, {}).update(values)
            else:
                doc[table] = values
        return scenario_from_dict(doc, **kw)

    return make
