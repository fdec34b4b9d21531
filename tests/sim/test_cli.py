"""The CLI: ``simulate`` writes the promised JSON, ``scenarios`` lists the bundled ones."""

from __future__ import annotations

import importlib.util
import json

from sim.cli import main

REQUIRED = (
    "touchdown_rel_velocity_m_s",
    "landing_time_s",
    "time_optimal_s",
    "min_gap_m",
    "early_contact",
    "dropped_load",
    "peak_contact_force_n",
    "residual_roll_deg",
    "step_time_us",
)


def test_simulate_writes_json_with_required_keys(tmp_path, capsys):
    out = tmp_path / "m.json"
    rc = main(["simulate", "--controller", "static", "--duration", "30", "--json", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    for k in REQUIRED:
        assert k in d, k
    assert set(d["step_time_us"]) >= {"median", "p99", "max"}
    assert d["scenario"] == "paper" and d["controller"] == "static"
    assert d["early_contact"] is False and d["landing_time_s"] > d["time_optimal_s"]
    text = capsys.readouterr().out
    assert "touchdown relative velocity" in text and "landing time / optimal" in text


def test_scenarios_lists_the_bundled_ones(capsys):
    assert main(["scenarios"]) == 0
    text = capsys.readouterr().out
    for name in ("paper", "swell", "busy_ship", "light_container"):
        assert name in text


def test_bad_scenario_is_a_clean_error(capsys):
    assert main(["simulate", "--scenario", "no_such_scenario", "--controller", "static"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err


def test_default_controller_is_the_mpc_or_a_clear_error(capsys, tmp_path):
    if importlib.util.find_spec("controller.mpc") is None:
        assert main(["simulate", "--duration", "1"]) == 2
        err = capsys.readouterr().err
        assert "'mpc' is not available" in err and "--controller static" in err
    else:
        out = tmp_path / "mpc.json"
        assert main(["simulate", "--duration", "5", "--json", str(out)]) == 0
        assert json.loads(out.read_text())["controller"] == "mpc"
