"""Every user error of the command line: one line on stderr naming the problem, no traceback,
exit 2, nothing run; a failed landing exits 3; --version, --help, scenarios --show, bench."""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import re
import socket
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

from gantry_mpc_cli import main
from sim.cli import EXIT_LANDING_FAILED, EXIT_USER_ERROR

PAPER = importlib.resources.files("sim.scenarios").joinpath("paper.toml").read_text()


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``gantry-mpc argv`` in process: exit code, stdout, stderr (argparse's exits included)."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def _scenario_file(tmp_path: Path, extra: str, name: str = "mine.toml") -> Path:
    path = tmp_path / name
    path.write_text(PAPER + "\n" + extra)
    return path


# (argv with {tmp} for a temporary folder, what stderr must contain)
USER_ERRORS = [
    (["simulate", "--plot", "{tmp}/no/such/folder/x.png"], "--plot: cannot write"),
    (["simulate", "--json", "{tmp}/no/such/folder/x.json"], "--json: cannot write"),
    (["simulate", "--json", "{tmp}"], "is a folder, not a file"),
    (["simulate", "--plot", "{tmp}/x.nosuchformat"], "unknown image format 'nosuchformat'"),
    (["simulate", "--scenario", "no_such_scenario"], "--scenario: 'no_such_scenario'"),
    (["simulate", "--scenario", "{tmp}/missing.toml"], "neither a bundled scenario"),
    (["simulate", "--duration", "nan"], "--duration: nan is not a finite number"),
    (["simulate", "--duration", "-1"], "outside the allowed range (0, 3600] s"),
    (["simulate", "--seed", "-1"], "--seed: -1 is below 0"),
    (["simulate", "--controller", "pid"], "invalid choice: 'pid'"),
    (
        ["stability", "--container-t", "-5"],
        "--container-t: -5 t is outside the allowed range (0, 80] t",
    ),
    (["stability", "--container-t", "nan"], "--container-t: nan is not a finite number"),
    (["stability", "--container-t", "heavy"], "--container-t: 'heavy' is not a number"),
    (
        ["stability", "--y-fraction", "3"],
        "--y-fraction: 3 is outside the allowed range [-0.5, 0.5]",
    ),
    (["stability", "--ship", "no_such_ship"], "--ship: 'no_such_ship' is neither a bundled ship"),
    (["scenarios", "--show", "nope"], "--show: 'nope' is not a bundled scenario"),
    (["bench", "no_such_benchmark"], "invalid choice: 'no_such_benchmark'"),
    (["bench", "faults", "--scenarios", "nope"], "'nope': not a known bundled scenario"),
    (["bench", "solve_time", "--horizons", "5"], "--horizons: 5 steps is outside"),
    (["bench", "solve_time", "--out", "{tmp}/file.txt/x.json"], "is a file, not a folder"),
    (["serve", "--run-for", "-1"], "--run-for"),
    (["serve", "--landing-point", "70", "40", "13.5"], "--landing-point: container.y_m: 40 m"),
    (["serve", "--config", "{tmp}/missing.toml"], "missing.toml"),
]


@pytest.mark.parametrize(
    ("argv", "message"), USER_ERRORS, ids=[" ".join(a) for a, _ in USER_ERRORS]
)
def test_each_user_error_is_one_clean_line_and_exit_2(argv, message, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("a file where a folder is expected\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, out, err = _run(argv, capsys)
    assert rc == EXIT_USER_ERROR, (rc, err)
    assert "Traceback" not in err
    assert message in err, err
    assert "Closed-loop landing" not in out  # nothing was run
    assert not list(tmp_path.glob("**/*.json")) and not list(tmp_path.glob("**/*.png"))


def test_plot_without_matplotlib_fails_before_the_run(tmp_path, capsys, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    rc, out, err = _run(["simulate", "--plot", str(tmp_path / "x.png")], capsys)
    assert rc == EXIT_USER_ERROR and "Traceback" not in err
    assert "needs matplotlib" in err and "gantry-mpc[plot]" in err
    assert out == ""


def test_controller_table_errors_name_the_file_and_the_table(tmp_path, capsys):
    bad = _scenario_file(tmp_path, "[controller]\nhorizon_steps = 5\n")
    rc, _, err = _run(["simulate", "--scenario", str(bad)], capsys)
    assert rc == EXIT_USER_ERROR and "Traceback" not in err
    assert f"{bad}: controller.horizon_steps: 5 steps is outside the allowed range [10, 400]" in err
    bad2 = _scenario_file(tmp_path, "[controller.weights]\nno_such_weight = 1.0\n", "w.toml")
    rc, _, err = _run(["simulate", "--scenario", str(bad2)], capsys)
    assert rc == EXIT_USER_ERROR
    assert f"{bad2}: controller.weights: unknown key(s) ['no_such_weight']" in err


def test_config_file_errors_name_the_file_and_the_table(tmp_path):
    from controller import ConfigError, MPCConfig

    path = tmp_path / "mpc.toml"
    path.write_text("[weights]\nterminal_cost = 'lqr'\n")
    with pytest.raises(ConfigError, match=r"mpc\.toml'?: weights\.terminal_cost: 'lqr'"):
        MPCConfig.from_toml(path)
    path.write_text("horizon = 50\n")
    with pytest.raises(
        ConfigError, match=r"mpc\.toml'?: top level: unknown key\(s\) \['horizon'\]"
    ):
        MPCConfig.from_toml(path)


def test_landing_point_off_the_ship_is_refused_by_the_mpc():
    import ship_model as sm
    from controller import ConfigError, LandingMPC, LandingPoint

    ship = sm.load_ship("b354")
    half = 0.5 * ship.breadth_m  # 11 m on the 22 m reference ship
    point = LandingPoint(x_m=70.0, y_m=40.0, z_m=13.5, mass_kg=36e3, water_level_m=-2.5)
    with pytest.raises(
        ConfigError, match=rf"landing_point\.y_m: 40 m .* \[-{half:g}, {half:g}\] m"
    ):
        LandingMPC(ship, point)
    aft = LandingPoint(x_m=-1.0, y_m=8.8, z_m=13.5, mass_kg=36e3)
    with pytest.raises(ConfigError, match=r"landing_point\.x_m: -1 m .* \[0, 140\] m"):
        LandingMPC(ship, aft)
    with pytest.raises(ConfigError, match=r"landing_point\.mass_kg: 90000 kg .* \(0, 80000\]"):
        LandingPoint(x_m=70.0, y_m=8.8, z_m=13.5, mass_kg=90e3)
    with pytest.raises(ConfigError, match=r"landing_point\.y_m"):
        LandingPoint(x_m=70.0, y_m=math.nan, z_m=13.5, mass_kg=36e3)


def test_a_landing_that_does_not_land_exits_3_after_writing_its_outputs(tmp_path, capsys):
    out = tmp_path / "m.json"
    argv = ["simulate", "--controller", "static", "--duration", "8", "--json", str(out)]
    rc, text, err = _run(argv, capsys)
    assert rc == EXIT_LANDING_FAILED == 3
    assert "not landed (no contact within 8 s)" in err and "Traceback" not in err
    assert re.search(r"^  landed +NO$", text, flags=re.M), text
    assert json.loads(out.read_text())["landed"] is False


def test_an_early_contact_exits_3(tmp_path, capsys):
    # the laser's bias drifting +5 mm/s makes the MPC meet the deck before its landing phase
    # (benchmarks.faults' gap_bias_drift, an early contact in the fault campaign)
    sc = _scenario_file(tmp_path, "[faults]\ngap_bias_start_s = 5.0\ngap_bias_rate_m_s = 0.005\n")
    out = tmp_path / "m.json"
    rc, _, err = _run(
        ["simulate", "--scenario", str(sc), "--duration", "20", "--json", str(out)], capsys
    )
    d = json.loads(out.read_text())
    assert d["early_contact"] is True and d["landed"] is True
    assert rc == EXIT_LANDING_FAILED and "early contact" in err


def test_landing_failures_name_each_reason():
    from types import SimpleNamespace

    from sim.cli import landing_failures

    ok = SimpleNamespace(landed=True, early_contact=False, dropped_load=False)
    assert landing_failures(ok, 90.0) == []
    drop = SimpleNamespace(landed=True, early_contact=False, dropped_load=True)
    assert [r.split(" (")[0] for r in landing_failures(drop, 90.0)] == ["dropped load"]


def test_scenarios_show_prints_the_bundled_file_as_a_template(tmp_path, capsys):
    rc, out, _ = _run(["scenarios", "--show", "paper"], capsys)
    assert rc == 0 and out == PAPER
    copy = tmp_path / "copy.toml"
    copy.write_text(out)
    from sim.scenario import load_scenario

    assert load_scenario(copy).container == load_scenario("paper").container
    assert tomllib.loads(out)["scenario"]["name"] == "paper"


def test_version_and_help(capsys):
    rc, out, _ = _run(["--version"], capsys)
    assert rc == 0 and out.startswith(f"gantry-mpc {metadata.version('gantry-mpc')}")
    rc, out, _ = _run(["--help"], capsys)
    assert rc == 0 and "``" not in out and "exit codes:" in out and "bench" in out
    for cmd in ("stability", "simulate", "scenarios", "serve", "bench"):
        rc, out, _ = _run([cmd, "--help"], capsys)
        assert rc == 0 and "``" not in out and "exit codes:" in out, cmd
    rc, out, _ = _run(["simulate", "--help"], capsys)
    assert "(default: paper)" in out and "(default: mpc)" in out
    rc, out, _ = _run(["stability", "--help"], capsys)
    assert "(default: 36.0)" in out and "(default: 0.4)" in out


def _cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [sys.executable, "-m", "gantry_mpc_cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
    )


def test_benchmarks_run_from_any_folder(tmp_path):
    # the installed package, from a folder outside the checkout; the output relative to it
    out = _cli(
        ["bench", "linear_landing", "--landings", "1", "--horizon", "10", "--out", "r.json"],
        tmp_path,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "r.json").read_text())["backends"].keys() == {"daqp", "osqp"}
    help_out = _cli(["bench", "faults", "--help"], tmp_path)
    assert help_out.returncode == 0 and "--scenarios NAME" in help_out.stdout


def test_serve_on_a_port_in_use_is_one_line(tmp_path):
    pytest.importorskip("asyncua")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        endpoint = f"opc.tcp://127.0.0.1:{port}"
        out = _cli(
            ["serve", "--controller", "static", "--endpoint", endpoint, "--run-for", "1"], tmp_path
        )
    assert out.returncode == EXIT_USER_ERROR
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        f"gantry-mpc: error: --endpoint: {endpoint}: the port is already in use (another "
        "gateway?); choose another port, or port 0 for any free one"
    ]


def test_progress_bar_shows_the_time_left_and_keeps_logs_apart(capsys):
    import logging

    from sim.progress import progress

    with progress(total=4, desc="runs", unit="run") as bar:  # stderr captured: not a terminal
        bar.update(4)
    assert capsys.readouterr().err == ""
    console = logging.StreamHandler(sys.stderr)  # a console log, as logging.basicConfig makes
    logging.root.addHandler(console)
    try:
        with progress(total=4, desc="runs", unit="run", enabled=True) as bar:
            bar.update(1)
            bar.refresh()
            logging.getLogger("sim.test").warning("a message")
            bar.update(1)
    finally:
        logging.root.removeHandler(console)
    err = capsys.readouterr().err
    assert "runs:  25%" in err and "<" in err  # elapsed<remaining
    pieces = [piece for line in err.split("\n") for piece in line.split("\r")]
    assert "a message" in pieces  # on a line of its own, not across the bar
