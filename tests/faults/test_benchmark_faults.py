"""Smoke test of ``python -m benchmarks.faults`` at a tiny size: it runs, writes strict JSON with
the fault-free reference and the faulted runs, and its table and requirement check agree with
the metrics. No timing is asserted."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks import faults as bench  # noqa: E402

pytest.importorskip("controller.mpc")


def test_patches_append_gantry_loads_and_update_tables():
    doc = {"gantry": [{"time_s": 1.0}], "plant": {"gm_factor": 1.0, "hoist_lag_s": 0.2}}
    out = bench.apply_patch(doc, {"gantry": [{"time_s": 2.0}], "plant": {"gm_factor": 0.7}})
    assert [g["time_s"] for g in out["gantry"]] == [1.0, 2.0]
    assert out["plant"] == {"gm_factor": 0.7, "hoist_lag_s": 0.2}
    assert doc["plant"]["gm_factor"] == 1.0  # the original is untouched
    names = [f.name for f in bench.FAULTS]
    assert len(names) == len(set(names)) and names[0] == "none"
    assert sum(f.combined for f in bench.FAULTS) >= 3


def test_quick_run_writes_strict_json_and_a_table(tmp_path, capsys):
    out = tmp_path / "faults.json"
    argv = ["--quick", "--workers", "1", "--scenarios", "paper", "--faults", "gap_inf"]
    assert bench.main([*argv, "--duration", "30", "--out", str(out)]) == 0

    def bad(const: str) -> float:
        raise ValueError(f"non-standard JSON constant {const}")

    d = json.loads(out.read_text(), parse_constant=bad)
    assert d["benchmark"] == "faults" and d["schema_version"] >= 1 and d["git_commit"]
    runs = {(r["scenario"], r["fault"]): r for r in d["results"]}
    assert set(runs) == {("paper", "none"), ("paper", "gap_inf")}
    faulted = runs[("paper", "gap_inf")]
    assert faulted["faults_injected"]["corrupt"] > 5
    assert (
        faulted["metrics"]["status_counts"]["BAD_MEASUREMENT"]
        >= faulted["faults_injected"]["corrupt"]
    )
    assert runs[("paper", "none")]["faults_injected"] == {}
    text = capsys.readouterr().out
    assert "gap_inf" in text and "unsafe" in text
    assert d["failed_requirements"] == bench.check(d["results"])
