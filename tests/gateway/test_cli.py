"""``serve``: arguments -> scenario, controller and gateway config; the process end to end."""

from __future__ import annotations

import argparse
import asyncio
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("asyncua")

import gateway  # noqa: E402
from controller.interface import Measurement, Status  # noqa: E402
from gateway.cli import add_serve_parser, build_serve  # noqa: E402
from gateway.plc import PlcClient  # noqa: E402
from ship_model.errors import ConfigError  # noqa: E402


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    add_serve_parser(sub)
    return parser.parse_args(["serve", *argv])


def test_defaults_are_loopback_and_the_mpc() -> None:
    args = _parse()
    assert args.endpoint == "opc.tcp://127.0.0.1:4840"
    assert args.controller == "mpc"
    assert args.func.__name__ == "serve_command"


def test_landing_point_mass_and_ship_reach_the_controller_and_config() -> None:
    args = _parse(
        "--controller", "reactive", "--landing-point", "60", "-5.5", "13.5",
        "--container-t", "30", "--ship", "b354", "--endpoint", "opc.tcp://127.0.0.1:0",
        "--watchdog-timeout", "1.5",
    )  # fmt: skip
    sc, ctrl, cfg = build_serve(args)
    assert (sc.container.x_m, sc.container.y_m, sc.container.surface_height_m) == (60, -5.5, 13.5)
    assert ctrl.task.y_m == -5.5 and ctrl.task.container_mass_kg == 30_000.0
    assert cfg.landing_point_m == (60.0, -5.5, 13.5)
    assert cfg.container_mass_kg == 30_000.0
    assert cfg.watchdog_timeout_s == 1.5 and cfg.watchdog_period_s <= 1.5
    assert cfg.controller_name == "reactive" and cfg.ship_name == sc.ship.name
    assert cfg.max_accel_m_s2 == sc.hoist.max_accel_m_s2


def test_gc_policy_option_reaches_the_config() -> None:
    assert build_serve(_parse("--controller", "reactive"))[2].gc_policy == "landing"
    cfg = build_serve(_parse("--controller", "reactive", "--gc-policy", "python"))[2]
    assert cfg.gc_policy == "python"
    with pytest.raises(SystemExit):  # argparse: not one of the choices
        _parse("--gc-policy", "off")


def test_mpc_config_file_sets_the_period(tmp_path: Path) -> None:
    pytest.importorskip("controller.mpc")
    toml = tmp_path / "mpc.toml"
    toml.write_text("dt_s = 0.1\nhorizon_steps = 30\n[weights]\ngap_weight_1_m2 = 2.0\n")
    sc, ctrl, cfg = build_serve(_parse("--config", str(toml), "--endpoint", "opc.tcp://[::1]:0"))
    assert cfg.control_period_s == 0.1 == sc.sim.control_period_s
    assert ctrl.config.dt_s == 0.1 and ctrl.config.horizon_steps == 30
    assert ctrl.config.weights.gap_weight_1_m2 == 2.0


@pytest.mark.parametrize(
    "argv, match",
    [
        (("--landing-point", "70", "50", "13.5"), "container.y_m"),
        (("--container-t", "-3"), "container.mass_t"),
        (("--endpoint", "opc.tcp://10.0.0.2:4840"), "loopback"),
        (("--watchdog-timeout", "0"), "watchdog_timeout_s"),
    ],
)
def test_bad_arguments_raise_config_errors(argv: tuple[str, ...], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build_serve(_parse("--controller", "reactive", *argv))


def test_bad_config_file_names_the_key(tmp_path: Path) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text("[weights]\nno_such_weight = 1.0\n")
    with pytest.raises(ConfigError, match="no_such_weight"):
        build_serve(_parse("--controller", "reactive", "--config", str(toml)))


def test_serve_process_end_to_end() -> None:
    root = Path(gateway.__file__).resolve().parents[1]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    cmd = [
        sys.executable, "-m", "gateway.cli", "serve", "--controller", "reactive",
        "--endpoint", "opc.tcp://127.0.0.1:0", "--landing-point", "60", "5", "13.5",
        "--container-t", "30", "--run-for", "120",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True)
    reader.start()
    try:
        line = ""
        deadline = time.monotonic() + 90.0
        while "listening on" not in line:
            assert time.monotonic() < deadline and proc.poll() is None, "server did not start"
            try:
                line = lines.get(timeout=1.0)
            except queue.Empty:
                continue
        endpoint = line.split("listening on ", 1)[1].split()[0]
        assert endpoint.startswith("opc.tcp://127.0.0.1:") and not endpoint.endswith(":0")

        async def body() -> Any:
            async with PlcClient(endpoint) as plc:
                await plc.reset()
                ex = await plc.exchange(Measurement(0.05, 14.0, 20.0, 0.0, 30_000.0 * 9.81))
                return plc.config, ex

        config, ex = asyncio.run(asyncio.wait_for(body(), 60.0))
        assert config["landing_x_m"] == 60.0 and config["container_mass_kg"] == 30_000.0
        assert config["controller"] == "reactive"
        assert ex.command.status == Status.OK and ex.command.hoist_speed_ref_m_s < 0.0
    finally:
        proc.terminate()  # SIGTERM: a clean stop
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=60)
        reader.join(timeout=30)
    err = proc.stderr.read()
    proc.stderr.close()
    assert proc.returncode == 0, err
    out = []
    while not lines.empty():
        out.append(lines.get())
    assert any("gateway stopped: 1 steps" in x for x in out), out


def test_serve_parser_imports_without_asyncua() -> None:
    # gantry_mpc_cli adds `serve` to every gantry-mpc invocation: that must not need the opcua
    # extra.
    root = Path(gateway.__file__).resolve().parents[1]
    code = (
        "import sys, argparse\n"
        "sys.modules['asyncua'] = None  # as if not installed\n"
        "from gateway.cli import add_serve_parser\n"
        "import gateway\n"
        "p = argparse.ArgumentParser(); add_serve_parser(p.add_subparsers())\n"
        "try:\n"
        "    gateway.GatewayServer\n"
        "except ImportError:\n"
        "    print('lazy-ok')\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "lazy-ok" in out.stdout


def test_security_options_build_a_secured_config(tmp_path: Path) -> None:
    from gateway.security import add_user

    trust, pki = tmp_path / "trust", tmp_path / "pki"
    trust.mkdir()
    add_user(tmp_path / "users", "plc", "pw")
    args = _parse(
        "--controller", "reactive", "--endpoint", "opc.tcp://0.0.0.0:0",
        "--trust-dir", str(trust), "--pki-dir", str(pki), "--users-file", str(tmp_path / "users"),
        "--security-policy", "Aes256Sha256RsaPss_SignAndEncrypt", "--anonymous", "read",
    )  # fmt: skip
    _, ctrl, cfg = build_serve(args)
    assert cfg.security is not None
    assert cfg.security.policies == ("Aes256Sha256RsaPss_SignAndEncrypt",)
    assert cfg.security.anonymous == "read" and cfg.endpoint == "opc.tcp://0.0.0.0:0"
    assert cfg.max_jerk_m_s3 == 2.0  # the gateway's default (the reactive baseline has none)


def test_non_loopback_without_security_and_half_security_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="without OPC UA security"):
        build_serve(_parse("--controller", "reactive", "--endpoint", "opc.tcp://0.0.0.0:4840"))
    with pytest.raises(ConfigError, match="--users-file: needs --trust-dir"):
        build_serve(_parse("--controller", "reactive", "--users-file", str(tmp_path / "u")))
