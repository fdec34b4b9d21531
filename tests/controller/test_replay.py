"""Recorded closed loops replayed into a fresh controller (`sim.replay`).

The traces in ``tests/data/replay/`` (made by ``tools/make_replay_traces.py``) hold what
reached the MPC and what it commanded. A refactor keeps behaviour when the replay gives the
same commands.

Tolerances (`TOLERANCES`): every field is compared bit for bit: phases, statuses, flags,
fallbacks and iterations exactly, speed references, slack, the predicted touchdown and the plan
arrays to the last bit. A stage whose arithmetic is rewritten (not only moved) may be given an
absolute tolerance of at most 1e-12 (in the field's unit) here, naming the stage; none is.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from controller.interface import Phase, Status, StepFlag
from sim.replay import compare, load_trace, replay, version_mismatch

REPO = Path(__file__).resolve().parents[2]
TRACES = sorted((REPO / "tests" / "data" / "replay").glob("*.npz"))

#: Absolute tolerance per command field (unit of the field); absent: bit for bit.
TOLERANCES: dict[str, float] = {}


def _load(path: Path):
    trace = load_trace(path)
    why = version_mismatch(trace)
    if why is not None:
        pytest.skip(f"{path.name}: {why}; re-record with tools/make_replay_traces.py")
    return trace


@pytest.mark.parametrize("path", TRACES, ids=[p.stem for p in TRACES])
def test_replay_gives_the_recorded_commands(path: Path) -> None:
    trace = _load(path)
    assert trace.n_steps >= 900
    assert compare(trace.commands, replay(trace), TOLERANCES) == []


def test_a_perturbed_weight_fails_the_replay() -> None:
    """A 1e-9 change of one cost weight (10 -> 10 + 1e-9 /m^2) is seen."""
    trace = _load(REPO / "tests" / "data" / "replay" / "paper_daqp.npz")
    w = trace.document.get("controller", {}).get("weights", {}).get("gap_weight_1_m2", 10.0)
    patch = {"weights": {"gap_weight_1_m2": w + 1e-9}}
    diff = compare(trace.commands, replay(trace, controller_patch=patch), TOLERANCES)
    assert any(d.startswith("hoist_speed_ref_m_s:") for d in diff), diff


def test_the_traces_are_the_recording_scripts_cases() -> None:
    spec = importlib.util.spec_from_file_location("mrt", REPO / "tools" / "make_replay_traces.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert sorted(mod.cases()) == [p.stem for p in TRACES]
    for name, doc in mod.cases().items():  # recorded from the documents the script makes now
        recorded = load_trace(REPO / "tests" / "data" / "replay" / f"{name}.npz").document
        assert json.dumps(recorded, sort_keys=True) == json.dumps(doc, sort_keys=True), name


def test_the_traces_exercise_every_phase_and_the_fault_paths() -> None:
    """What the replay covers: every phase, both backends, the solver faults, the monitors."""
    phases: set[int] = set()
    statuses: set[int] = set()
    flags = 0
    backends: set[str] = set()
    for path in TRACES:
        t = load_trace(path)
        phases |= set(int(p) for p in t.commands["phase"])
        statuses |= set(int(s) for s in t.commands["status"])
        for f in t.commands["flags"]:
            flags |= int(f)
        backends.add(t.document.get("controller", {}).get("backend", "daqp"))
    assert phases == {int(p) for p in Phase}
    assert backends == {"daqp", "osqp"}
    for s in (Status.OK, Status.SOLVER_FAILED, Status.BAD_MEASUREMENT, Status.DRIVE_FAULT):
        assert int(s) in statuses, s.name
    for f in (
        StepFlag.SOLVER_TIMEOUT,
        StepFlag.PLAN_HELD,
        StepFlag.GAP_FROZEN,
        StepFlag.GAP_DRIFT,
        StepFlag.BLIND_TOUCHDOWN,
        StepFlag.DRIVE_FAULT,
        StepFlag.STALE_TIME,
        StepFlag.GAP_OUTLIER,
        StepFlag.LIFTOFF,
    ):
        assert flags & int(f), f.name
