"""The ``gantry-mpc`` entry point composes the simulator's and the gateway's subcommands."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gantry_mpc_cli import BENCH_COMMANDS, build_parser, main


def test_every_subcommand_is_there():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    own = {"stability", "simulate", "scenarios", "operation", "serve", "bench"}
    assert own <= set(sub.choices)
    # the rest are the benchmarks promoted to commands (BENCH_COMMANDS), when installed
    assert set(sub.choices) - own <= set(BENCH_COMMANDS)


def test_the_subcommands_run(capsys):
    assert main(["scenarios"]) == 0
    assert "light_container" in capsys.readouterr().out
    assert main(["stability", "--container-t", "36"]) == 0
    assert "static heel" in capsys.readouterr().out
    assert main(["simulate", "--scenario", "no_such_scenario", "--controller", "static"]) == 2
    assert "gantry-mpc: error:" in capsys.readouterr().err


def test_serve_takes_its_options():
    args = build_parser().parse_args(["serve", "--controller", "static", "--run-for", "1"])
    assert (args.command, args.controller, args.run_for) == ("serve", "static", 1.0)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["serve", "--controller", "pid"])


def test_the_console_script_names_this_module():
    import tomllib
    from pathlib import Path

    doc = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert doc["project"]["scripts"]["gantry-mpc"] == "gantry_mpc_cli:main"
    assert "gantry_mpc_cli" in doc["tool"]["setuptools"]["py-modules"]


def test_module_runs_as_a_script():
    out = subprocess.run(
        [sys.executable, "-m", "gantry_mpc_cli", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    for name in ("stability", "simulate", "scenarios", "serve", "bench"):
        assert f"\n    {name} " in out.stdout


_PLAN = """[plan]
scenario = "paper"
settle_s = 15.0
[[crane]]
name = "A"
[[crane]]
name = "B"
[sequence]
moves = [
  { crane = "A", x_m = 40.0, y_m = 3.75, tier = 1, mass_t = 20.0 },
  { crane = "B", x_m = 90.0, y_m = -3.75, tier = 2, mass_t = 18.0, kind = "discharge" },
  { crane = "B", x_m = 90.0, y_m = 6.25, tier = 2, mass_t = 12.0, kind = "discharge" },
  { crane = "A", x_m = 40.0, y_m = -1.25, tier = 3, mass_t = 25.0, kind = "discharge" },
]
"""


def test_operation_prints_the_summary_and_writes_its_outputs(tmp_path, capsys):
    import json

    pytest.importorskip("matplotlib")
    plan = tmp_path / "four.toml"
    plan.write_text(_PLAN)
    out_json, out_png = tmp_path / "op.json", tmp_path / "op.png"
    rc = main(["operation", "--plan", str(plan), "--json", str(out_json), "--plot", str(out_png)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "4 (1 landings)" in out and "cycle time p50 / p95" in out and "alarms" in out
    doc = json.loads(out_json.read_text())
    assert doc["summary"]["moves"] == 4 and len(doc["moves"]) == 4
    assert set(doc["summary"]["per_crane"]) == {"A", "B"}
    assert out_png.stat().st_size > 10_000
    # a bad move is a user error naming it, before any run
    plan.write_text(_PLAN.replace("y_m = 6.25", "y_m = 16.25"))
    assert main(["operation", "--plan", str(plan)]) == 2
    assert "move[2].y_m: 16.25 m is outside the allowed range" in capsys.readouterr().err
