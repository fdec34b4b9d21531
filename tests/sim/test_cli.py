"""The CLI: ``simulate`` writes the promised JSON, ``scenarios`` lists the bundled ones."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sim
from sim.cli import EXIT_LANDING_FAILED, main


def test_simulate_writes_json_with_required_keys_and_a_png(tmp_path, capsys, check_promised_keys):
    out = tmp_path / "m.json"
    png = tmp_path / "run.png"
    rc = main(
        [
            "simulate",
            "--controller",
            "static",
            "--duration",
            "40",
            "--json",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0
    # the PNG: a real image (signature, size) with something drawn on it
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[0] > 1000 and img.shape[1] > 800  # six stacked panels
    assert float(np.std(img[..., :3])) > 0.05  # not blank
    # several colours: curves and the phase bands, not one flat fill
    assert np.unique((img[..., :3] * 15).astype(int).reshape(-1, 3), axis=0).shape[0] > 20
    d = json.loads(out.read_text())
    check_promised_keys(d)
    assert d["scenario"] == "paper" and d["controller"] == "static"
    assert d["early_contact"] is False and d["landing_time_s"] > d["time_optimal_s"]
    assert d["released"] is True and d["jerk_violations"] == 0
    assert d["rope_force_after_release_max_n"] >= 0.0
    text = capsys.readouterr().out
    assert "touchdown relative velocity" in text and "landing time / optimal" in text
    assert "rope force after release, max" in text
    assert d["cycle_time_s"] == pytest.approx(d["release_time_s"])  # the descent starts at 0
    assert d["transfer_duration_s"] == pytest.approx(d["transfer_time_s"] - d["landing_time_s"])
    cycle = re.search(r"cycle time \(descent start to release\)\s+([0-9.]+) s", text)
    assert cycle is not None and float(cycle.group(1)) == pytest.approx(
        d["cycle_time_s"], abs=0.006
    )
    assert "caused by the transfer / free roll" in text
    assert f"plot written to {png}" in text


def test_simulate_json_without_timing_is_reproducible(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"m{i}.json"
        argv = ["simulate", "--controller", "reactive", "--duration", "8", "--json", str(out)]
        assert main([*argv, "--no-timing"]) == EXIT_LANDING_FAILED  # 8 s: not landed yet
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    d = json.loads(outs[0])
    assert "step_time_us" not in d and "wall_time_s" not in d


def test_scenarios_lists_the_bundled_ones(capsys):
    assert main(["scenarios"]) == 0
    text = capsys.readouterr().out
    for name in ("paper", "swell", "busy_ship", "light_container"):
        assert name in text


def test_bad_scenario_is_a_clean_error(capsys):
    assert main(["simulate", "--scenario", "no_such_scenario", "--controller", "static"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err


def test_default_controller_is_the_mpc(tmp_path):
    out = tmp_path / "mpc.json"
    assert main(["simulate", "--duration", "5", "--json", str(out)]) == EXIT_LANDING_FAILED
    assert json.loads(out.read_text())["controller"] == "mpc"


def test_sim_does_not_import_the_gateway():
    # imports flow gateway -> sim: the gantry-mpc CLI composes them from above (gantry_mpc_cli)
    code = (
        "import sys, sim, sim.cli\n"
        "assert sim.cli.main(['scenarios']) == 0\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'gateway'))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "[]"
    # nor lazily, inside a function
    for path in Path(sim.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n.split(".")[0] == "gateway" for n in names), (path.name, names)


def test_the_json_says_how_the_solves_were_bounded_and_where_it_comes_from(tmp_path):
    """The provenance: seed, version, commit and the resolved configuration, with the solver's
    deadline the iteration budget unless ``--wall-clock-deadline`` is given."""
    runs = {}
    for flag in ([], ["--wall-clock-deadline"]):
        out = tmp_path / f"m{len(flag)}.json"
        args = ["simulate", "--duration", "3", "--seed", "5", "--json", str(out), *flag]
        assert main(args) == EXIT_LANDING_FAILED  # 3 s: not landed yet
        runs[bool(flag)] = json.loads(out.read_text())["provenance"]
    for wall, p in runs.items():
        assert p["seed"] == 5 and p["package"] == "gantry-mpc" and p["version"]
        assert p["config"]["sim"]["solver_deadline"] == ("wall_clock" if wall else "budget")
        assert p["config"]["sim"]["seed"] == 5 and p["config"]["sim"]["duration_s"] == 3.0
        assert p["config"]["controller"]["horizon_steps"] >= 10  # the complete MPCConfig
        assert set(p["packages"]) >= {"numpy", "casadi", "daqp", "osqp"}
