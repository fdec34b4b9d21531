"""The per-stage profile (`benchmarks.step_profile`): its timers leave the commands as they are,
each stage's time is its own (non-negative, the solver's inside the backend's), and the script
writes the promised JSON. No timing is asserted."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks import step_profile  # noqa: E402
from sim.closed_loop import make_controller, run  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.task import budget_backend  # noqa: E402


def _landing(profiled: bool):
    sc = load_scenario("paper")
    sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=16.0))
    ctl = make_controller("mpc", sc)
    ctl.set_backend(budget_backend(ctl))  # (the two runs compared bit for bit)
    if not profiled:
        return run(sc, ctl), None
    prof = step_profile._Profiled(ctl)
    return run(sc, prof), prof


def test_the_timers_leave_the_commands_unchanged_and_time_each_stage_once() -> None:
    plain, _ = _landing(False)
    timed, prof = _landing(True)
    np.testing.assert_array_equal(
        plain.ticks["hoist_speed_ref_m_s"], timed.ticks["hoist_speed_ref_m_s"]
    )
    assert np.array_equal(plain.ticks["flags"], timed.ticks["flags"])
    rows, solved = prof.rows, np.array(prof.solved)
    assert solved.sum() > 100  # the approach solves on most of its steps
    assert not solved[timed.ticks["phase"] != 0].any()  # only while approaching
    for row, s in zip(rows, solved, strict=True):
        # every stage's own time, none counted twice: what is left for the wiring is positive
        assert all(row[k] >= 0.0 for k in step_profile.STAGES), row
        assert (row["solve"] > 0.0) == s and (row["planner"] > 0.0) == s


def test_the_script_writes_the_stage_table(tmp_path: Path) -> None:
    out = tmp_path / "sp.json"
    rc = step_profile.main(
        ["--horizons", "20", "--backends", "daqp,active_set", "--scenarios", "paper",
         "--duration-s", "14", "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["stages"] == list(step_profile.STAGES) and d["git_commit"]
    assert [r["backend"] for r in d["results"]] == ["daqp", "active_set"]
    for r in d["results"]:
        assert r["horizon_steps"] == 20 and r["qp_steps"] > 50
        for k in step_profile.STAGES:
            assert r["stages"][k]["n"] == r["qp_steps"] - 1
    table = out.with_suffix(".md").read_text()
    assert table.count("| daqp | 20 |") == 1 and table.count("| active_set | 20 |") == 1


def test_the_scanner_option_profiles_both_rows_and_their_ratio(tmp_path: Path) -> None:
    out = tmp_path / "sp.json"
    rc = step_profile.main(
        ["--horizons", "20", "--backends", "daqp", "--scenarios", "paper", "--duration-s", "14",
         "--scanner", "both", "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    d = json.loads(out.read_text())
    off, on = d["results"]
    assert (off["scanner"], on["scanner"]) == (False, True)
    assert d["scan_parts"] == list(step_profile.SCAN_PARTS)
    # the scanner's parts ran only with the scanner, on most of its QP steps
    for part in step_profile.SCAN_PARTS:
        assert off["stages"][part]["max_us"] == 0.0 and on["stages"][part]["median_us"] > 0.0
    (ratio,) = d["scanner_step_median_ratio"]
    med = on["stages"]["step"]["median_us"] / off["stages"]["step"]["median_us"]
    assert ratio["ratio"] == med and ratio["horizon_steps"] == 20
    assert (
        "Step median with the scanner / laser-only: daqp N=20" in out.with_suffix(".md").read_text()
    )
