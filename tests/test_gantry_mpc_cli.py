"""The ``gantry-mpc`` entry point composes the simulator's and the gateway's subcommands."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gantry_mpc_cli import BENCH_COMMANDS, build_parser, main


def test_every_subcommand_is_there():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert {"stability", "simulate", "scenarios", "serve", "bench"} <= set(sub.choices)
    # the rest are the benchmarks promoted to commands (BENCH_COMMANDS), when installed
    assert set(sub.choices) - {"stability", "simulate", "scenarios", "serve", "bench"} <= set(
        BENCH_COMMANDS
    )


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
