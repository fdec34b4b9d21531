"""Fixtures for the simulator tests: the bundled paper scenario and editable copies of it."""

from __future__ import annotations

import copy
import importlib.resources
import tomllib
from collections.abc import Callable
from typing import Any

import pytest

from sim.scenario import Scenario, load_scenario, scenario_from_dict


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
