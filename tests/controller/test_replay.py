"""Recorded closed loops replayed into a fresh controller (`sim.replay`).

The traces in ``tests/data/replay/`` (made by ``tools/make_replay_traces.py``) hold what
reached the MPC and what it commanded. A refactor keeps behaviour when the replay gives the
same commands.

Tolerances (`TOLERANCES`): phases, statuses, flags, fallbacks and iterations are compared
exactly; the float fields bit for bit unless `TOLERANCES` names them. A stage whose arithmetic
is rewritten (not only moved) may be given an absolute tolerance (in the field's unit) here,
naming the stage and the measured difference; about 1e-12, never near the solver's accuracy.

The compiled kernels (`controller.plan_kernels`: the condensed QP's vectors and the plan's
outputs, for the active-set backend in one call with its solver; `controller.active_set`'s
vectorised sums) sum in their loops' order, not the BLAS kernels' nor the order the traces
were recorded with: the QP's vectors differ by about an ulp (1.8e-15 on entries of order
1-10), which the solve carries into the plan. Largest differences over all the traces: speed
reference 1.1e-13 m/s, slack 1.8e-13, plan gap 2.4e-13 m, plan speed reference 7.8e-13 m/s,
touchdown speed 1.2e-13 m/s, touchdown time 1.5e-11 s; every discrete field equal.
Tolerances: 1e-12 in the field's unit (1e-5 below DAQP's primal tolerance, and below the
active-set solver's 1e-9), and 5e-11 s for the touchdown time: it is the gap's zero crossing
interpolated within a sample, ``dt * dg / (g_{k-1} - g_k)``, which turns the plan gap's
tolerance of 1e-12 m into 5e-11 s over a step's fall of 1 mm (the envelope's 0.02 m/s touchdown
speed over the 0.05 s sample; the 1.5e-11 s is on fault_drive_accel_half's slow final
approach).

The Kalman filter's kernels (`kalman_filter_step` and its parts, and
`controller.observer_kernels.filter_sample` that runs them) give the five-state filter's
estimate and covariance bit for bit (its structured ``Ae`` has exact zeros, so the loops add
the same terms in the same order); the wave filter's (seven states, numpy before) differ by
up to 2.5e-13 of each state's range, and its two traces' commands by at most 2.9e-14 m/s
(speed reference), 2.5e-13 m (plan gap) and 4.3e-13 s (touchdown time): inside the tolerances.

The replays run in a child process with the BLAS kernels pinned (`sim.replay.BLAS_ENV`), the
kernels the traces were recorded with; a machine that cannot run them, or other package
versions, skips with the reason.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from controller.config import BACKENDS, DEFAULT_BACKEND
from controller.interface import Phase, Status, StepFlag
from sim.replay import check_in_subprocess, load_trace

REPO = Path(__file__).resolve().parents[2]
TRACES = sorted((REPO / "tests" / "data" / "replay").glob("*.npz"))

#: Absolute tolerance per command field (unit of the field); absent: bit for bit. Passed to the
#: child process's `sim.replay.compare` through `check_in_subprocess`. The compiled kernels'
#: (see the module docstring, with the measured differences).
TOLERANCES: dict[str, float] = {
    "hoist_speed_ref_m_s": 1e-12,
    "slack_m": 1e-12,
    "touchdown_time_s": 5e-11,
    "touchdown_rel_velocity_m_s": 1e-12,
    "plan_gap_m": 1e-12,
    "plan_speed_ref_m_s": 1e-12,
}


def _differences(result: dict, name: str) -> list[str]:
    got = result[name]
    if isinstance(got, dict):
        pytest.skip(f"{name}: {got['skip']}; re-record with tools/make_replay_traces.py")
    return list(got)


@pytest.fixture(scope="module")
def replayed() -> dict:
    return check_in_subprocess(TRACES, tolerances=TOLERANCES)


@pytest.mark.parametrize("path", TRACES, ids=[p.stem for p in TRACES])
def test_replay_gives_the_recorded_commands(path: Path, replayed: dict) -> None:
    assert load_trace(path).n_steps >= 900
    assert _differences(replayed, path.stem) == []


def test_a_perturbed_weight_fails_the_replay() -> None:
    """A 1e-9 change of one cost weight (10 -> 10 + 1e-9 /m^2) is seen, beyond the
    tolerances."""
    path = REPO / "tests" / "data" / "replay" / "paper_daqp.npz"
    trace = load_trace(path)
    w = trace.document.get("controller", {}).get("weights", {}).get("gap_weight_1_m2", 10.0)
    patch = {"weights": {"gap_weight_1_m2": w + 1e-9}}
    result = check_in_subprocess([path], controller_patch=patch, tolerances=TOLERANCES)
    diff = _differences(result, "paper_daqp")
    assert any(d.startswith("hoist_speed_ref_m_s:") for d in diff), diff


def test_an_unpinned_blas_is_reported() -> None:
    """The pin is what the replay's equality rests on: a process without it says so."""
    import os

    from sim.replay import BLAS_ENV, blas_pinned

    if all(os.environ.get(k) == v for k, v in BLAS_ENV.items()):
        pytest.skip("this process runs with the pinned BLAS itself")
    why = blas_pinned()
    assert why is not None and ("not pinned" in why or "kernels" in why), why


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
    """What the replay covers: every phase, every backend, the solver faults, the monitors."""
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
        backends.add(t.document.get("controller", {}).get("backend", DEFAULT_BACKEND))
    assert phases == {int(p) for p in Phase}
    assert backends == set(BACKENDS)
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
