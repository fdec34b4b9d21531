"""The ``serve`` subcommand: run the OPC UA gateway for one controller and one landing.

``gantry-mpc serve [--endpoint opc.tcp://127.0.0.1:4840] [--controller mpc|static|reactive]
[--scenario NAME|FILE] [--config MPC.toml] [--ship NAME|FILE] [--landing-point X Y Z]
[--container-t T] [--watchdog-timeout S] [--gc-policy landing|python] [--run-for S]``

The landing is taken from a scenario (default ``paper``: ship, container, hoist limits, control
period), with the ship, the landing point (ship axes: x from the AP, y to port, z the landing
surface above the keel, m) and the container mass overridden from the command line, and the
controller configured from an MPCConfig TOML (``--config``; it becomes the scenario's
``[controller]`` table and its ``dt_s``, if given, the control period). The server prints
the endpoint it listens on (with the real port when ``:0`` was asked for) and runs until
Ctrl-C / SIGTERM or ``--run-for`` seconds.

`add_serve_parser` adds the subcommand to any ``argparse`` subparsers (`gantry_mpc_cli`
does) and needs no asyncua (the server is imported when ``serve`` runs: without the ``opcua``
extra it fails then with a `GantryMpcError` saying so); this module also runs standalone:
``python -m gateway.cli serve ...``, and has a second subcommand for the other end of the wire,
the simulated PLC: ``python -m gateway.cli plc --endpoint URL [--scenario NAME|FILE]
[--period S] [--duration S] [--json OUT]`` runs one landing of the scenario's plant through
that gateway and prints its metrics as JSON.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import errno
import json
import logging
import signal
import sys
import tomllib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from gateway.gc_policy import GC_POLICIES
from gateway.nodes import DEFAULT_ENDPOINT
from ship_model.errors import ConfigError, GantryMpcError

if TYPE_CHECKING:
    from gateway.server import GatewayConfig

__all__ = [
    "add_security_options",
    "add_serve_parser",
    "build_serve",
    "main",
    "plc_command",
    "security_from_args",
    "serve_command",
]

logger = logging.getLogger(__name__)


def add_serve_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``serve`` subcommand to ``subparsers`` (from ``ArgumentParser.add_subparsers``).

    The handler is `serve_command` (``args.func``).
    """
    from sim.cli import EXIT_CODES, HelpFormatter
    from sim.closed_loop import CONTROLLERS

    p = subparsers.add_parser(
        "serve",
        help="run the OPC UA gateway (PLC interface) for one controller",
        description="Run the OPC UA gateway for one controller and one landing: a PLC writes "
        "the measurements and reads the hoist speed reference (node layout, handshake and "
        "watchdog in gateway/README.md). The landing is the scenario's, with the ship, landing "
        "point and container mass overridden by the options; the server prints the endpoint it "
        "listens on and runs until Ctrl-C, SIGTERM or --run-for. Needs the opcua extra.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument(
        "--endpoint",
        default=DEFAULT_ENDPOINT,
        help="opc.tcp://HOST:PORT, loopback unless secured (port 0: any free port)",
    )
    p.add_argument("--controller", default="mpc", choices=CONTROLLERS, help="hoist controller")
    p.add_argument("--scenario", default="paper", help="scenario giving the landing (name or TOML)")
    p.add_argument(
        "--config",
        metavar="MPC.toml",
        help="MPCConfig TOML for the controller (default: the scenario's [controller] table)",
    )
    p.add_argument("--ship", help="bundled ship name or ship TOML (default: the scenario's)")
    p.add_argument(
        "--landing-point",
        nargs=3,
        type=float,
        metavar=("X_M", "Y_M", "Z_M"),
        help="landing point, ship axes (x from the AP, y to port, surface above the keel), m "
        "(default: the scenario's)",
    )
    p.add_argument(
        "--container-t", type=float, metavar="T", help="container mass, t (default: the scenario's)"
    )
    p.add_argument(
        "--watchdog-timeout",
        type=float,
        default=0.5,
        metavar="S",
        help="measurement age that commands the safe stop, s",
    )
    p.add_argument(
        "--heartbeat-period", type=float, default=0.1, metavar="S", help="heartbeat period, s"
    )
    p.add_argument(
        "--step-in-thread", action="store_true", help="run controller steps in a worker thread"
    )
    p.add_argument(
        "--gc-policy",
        default="landing",
        choices=GC_POLICIES,
        help="the cyclic garbage collector: off from a landing's first step to its end, "
        "collected between landings (landing), or left alone (python); gateway/README.md",
    )
    p.add_argument(
        "--run-for",
        type=float,
        metavar="S",
        help="stop after S seconds (default: run until stopped)",
    )
    add_security_options(p)
    p.set_defaults(func=serve_command)
    return p


def add_security_options(p: argparse.ArgumentParser) -> None:
    """The OPC UA security options of ``serve`` (and of the ship-state server) on ``p``;
    `security_from_args` turns them into a `SecurityConfig`."""
    sec = p.add_argument_group(
        "OPC UA security (gateway/README.md#security; --trust-dir turns it on)"
    )
    sec.add_argument(
        "--trust-dir", metavar="DIR", help="trusted client certificates (DER/PEM), secures"
    )
    sec.add_argument(
        "--security-policy",
        action="append",
        metavar="NAME",
        help="offered policy, repeatable (default all: Basic256Sha256, Aes128Sha256RsaOaep, "
        "Aes256Sha256RsaPss, each _Sign and _SignAndEncrypt)",
    )
    sec.add_argument(
        "--pki-dir", metavar="DIR", help="server certificate generated here on first run"
    )
    sec.add_argument("--certificate", metavar="FILE", help="server certificate (DER/PEM)")
    sec.add_argument("--private-key", metavar="FILE", help="server private key (PEM)")
    sec.add_argument(
        "--users-file", metavar="FILE", help="users and scrypt hashes (python -m gateway.security)"
    )
    sec.add_argument("--user-cert-dir", metavar="DIR", help="trusted user certificates")
    sec.add_argument(
        "--anonymous",
        choices=("refuse", "read"),
        default="refuse",
        help="anonymous sessions when secured",
    )


def build_serve(args: argparse.Namespace) -> tuple[Any, Any, GatewayConfig]:
    """The scenario, the controller and the gateway config the ``serve`` arguments describe.

    Raises
    ------
    ConfigError
        On a bad file, landing point, mass or option (naming it).
    """
    from sim.cli import load_scenario_arg, load_ship_arg
    from sim.closed_loop import make_controller

    GatewayConfig = _server().GatewayConfig  # noqa: N806 - the class

    sc = load_scenario_arg(args.scenario)
    if args.ship:
        try:
            sc = sc.replace(ship=load_ship_arg(args.ship), ship_source=str(args.ship))
        except ConfigError as exc:
            raise ConfigError(f"--ship: {str(exc).removeprefix('--ship: ')}") from None
    container = sc.container
    options = []
    if args.landing_point is not None:
        x, y, z = (float(v) for v in args.landing_point)
        options.append("--landing-point")
    if args.container_t is not None:
        options.append("--container-t")
    if options:
        try:
            if args.landing_point is not None:
                container = dataclasses.replace(container, x_m=x, y_m=y, surface_height_m=z)
            if args.container_t is not None:
                container = dataclasses.replace(container, mass_kg=float(args.container_t) * 1000.0)
            sc = sc.replace(container=container)
        except ConfigError as exc:  # the file keys' names, said in terms of the options
            raise ConfigError(f"{' / '.join(options)}: {exc}") from None
    if args.config:
        from controller.config import MPCConfig

        mpc_cfg = MPCConfig.from_toml(args.config)  # validates (raises ConfigError)
        with open(args.config, "rb") as fh:
            raw = tomllib.load(fh)
        sim_cfg = sc.sim
        if "dt_s" in raw and mpc_cfg.dt_s != sim_cfg.control_period_s:
            # The config's controller period is the PLC's cycle (sim checks they agree).
            logger.info("serve: control period %.3f s from %s", mpc_cfg.dt_s, args.config)
            sim_cfg = dataclasses.replace(sim_cfg, control_period_s=mpc_cfg.dt_s)
        sc = sc.replace(controller=raw, sim=sim_cfg)
    # a gateway runs in real time: its solves are bounded by the controller's wall-time deadline
    sc = sc.replace(sim=dataclasses.replace(sc.sim, solver_deadline="wall_clock"))
    controller = make_controller(args.controller, sc)
    timeout = float(args.watchdog_timeout)
    cfg = GatewayConfig.from_task(
        sc.task(),
        controller,
        endpoint=args.endpoint,
        controller_name=args.controller,
        scenario_name=sc.name,
        watchdog_timeout_s=timeout,
        watchdog_period_s=min(0.02, timeout) if timeout > 0 else 0.02,
        heartbeat_period_s=float(args.heartbeat_period),
        step_in_thread=bool(args.step_in_thread),
        gc_policy=str(args.gc_policy),
        security=security_from_args(args),
    )
    return sc, controller, cfg


def security_from_args(args: argparse.Namespace) -> Any:
    """The `SecurityConfig` the security options describe (None without ``--trust-dir``)."""
    names = ("security_policy", "pki_dir", "certificate", "private_key", "users_file")
    given = [
        f"--{name.replace('_', '-')}"
        for name in (*names, "user_cert_dir")
        if getattr(args, name, None)
    ]
    trust = getattr(args, "trust_dir", None)
    if trust is None:
        if given:
            raise ConfigError(f"{', '.join(given)}: needs --trust-dir (which turns security on)")
        return None
    from gateway.security import POLICIES, SecurityConfig

    return SecurityConfig(
        trust_dir=trust,
        policies=tuple(args.security_policy) if args.security_policy else POLICIES,
        pki_dir=args.pki_dir,
        certificate=args.certificate,
        private_key=args.private_key,
        users_file=args.users_file,
        user_cert_dir=args.user_cert_dir,
        anonymous=args.anonymous,
    )


def _server() -> Any:
    """``gateway.server`` (asyncua), or a `GantryMpcError` naming the missing extra."""
    try:
        from gateway import server
    except ImportError as exc:
        raise GantryMpcError(
            f"serve needs the optional dependency asyncua ({exc}); "
            "install it with: pip install 'gantry-mpc[opcua]'"
        ) from exc
    return server


async def _serve(controller: Any, cfg: GatewayConfig, run_for_s: float | None) -> int:
    GatewayServer = _server().GatewayServer  # noqa: N806 - the class
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError, ValueError):  # pragma: no cover - platform
            pass
    async with GatewayServer(controller, cfg) as gw:
        print(
            f"gantry-mpc gateway listening on {gw.endpoint} "
            f"(controller {cfg.controller_name}, watchdog {cfg.watchdog_timeout_s:g} s, "
            f"gc_policy {cfg.gc_policy})",
            flush=True,
        )
        await gw.serve(duration_s=run_for_s, stop_event=stop)
        s = gw.stats
    print(
        f"gateway stopped: {s.steps} steps, {s.watchdog_trips} watchdog trips, "
        f"{s.bad_inputs} bad inputs, {s.internal_errors} internal errors",
        flush=True,
    )
    return 0


class _NoStartTraceback(logging.Filter):
    """Drops asyncua's "error starting server" record (logged with its traceback): the
    failure reaches the user as `GatewayServer.start`'s `GantryMpcError`, in one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().endswith("error starting server")


_START_FILTER = _NoStartTraceback()


def serve_command(args: argparse.Namespace) -> int:
    """Handler of ``serve``: build the gateway and run it (blocks).

    Raises
    ------
    GantryMpcError
        On a bad option or file, a missing ``opcua`` extra, or an endpoint that cannot be
        bound (a port in use: saying so, and how to choose another).
    """
    if args.run_for is not None and not args.run_for >= 0.0:
        raise ConfigError(f"--run-for: {args.run_for!r} s must be >= 0")
    if not getattr(args, "verbose", False):
        logging.getLogger("asyncua").setLevel(logging.ERROR)
    logging.getLogger("asyncua.server.server").addFilter(_START_FILTER)
    _, controller, cfg = build_serve(args)
    try:
        return asyncio.run(_serve(controller, cfg, args.run_for))
    except GantryMpcError as exc:
        cause = exc.__cause__
        if isinstance(cause, OSError) and cause.errno == errno.EADDRINUSE:
            raise GantryMpcError(
                f"--endpoint: {cfg.endpoint}: the port is already in use (another gateway?); "
                "choose another port, or port 0 for any free one"
            ) from None
        raise


def plc_command(args: argparse.Namespace) -> int:
    """Handler of ``plc``: one landing through an external gateway; prints the metrics."""
    import numpy as np

    _server()
    from gateway.plc import simulate_landing
    from sim.cli import check_output_path, load_scenario_arg

    if not getattr(args, "verbose", False):
        logging.getLogger("asyncua").setLevel(logging.ERROR)
    if args.json:
        check_output_path(args.json, "--json")
    sc = load_scenario_arg(args.scenario)
    if args.duration is not None:
        sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=float(args.duration)))
    out = simulate_landing(sc, endpoint=args.endpoint, period_s=args.period)
    d = out.result.to_dict()
    lat = out.timing.latency_s[np.isfinite(out.timing.latency_s)] * 1e6

    def pct(q: float) -> float | None:
        return float(np.percentile(lat, q)) if lat.size else None

    d["plc"] = {
        "endpoint": args.endpoint,
        "cycles": int(out.timing.reads.size),
        "failures": int(out.timing.failures),
        "latency_p50_us": pct(50),
        "latency_p99_us": pct(99),
        "latency_max_us": pct(100),
    }
    text = json.dumps(d, indent=2, allow_nan=False)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0 if out.timing.failures == 0 else 1


def _add_plc_parser(subparsers: Any) -> None:
    from sim.cli import EXIT_CODES, HelpFormatter

    p = subparsers.add_parser(
        "plc",
        help="run the simulated PLC (one landing) against a gateway",
        description="The simulated PLC: one landing of the scenario's plant through a running "
        "gateway; prints the metrics and the PLC's cycle latencies as JSON. Exit 1 if a cycle "
        "failed.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument("--endpoint", required=True, help="the gateway's endpoint")
    p.add_argument("--scenario", default="paper", help="scenario (name or TOML) of the plant")
    p.add_argument(
        "--period",
        type=float,
        metavar="S",
        help="pace cycles on the wall clock, s (default: as fast as the gateway answers)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="override sim.duration_s, s (default: the scenario's)",
    )
    p.add_argument("--json", metavar="OUT", help="also write the JSON to OUT")
    p.set_defaults(func=plc_command)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gateway.cli serve|plc ...`` (``serve`` as in ``gantry-mpc serve``)."""
    from sim.cli import EXIT_CODES, HelpFormatter, run_command

    parser = argparse.ArgumentParser(
        prog="python -m gateway.cli",
        description="The OPC UA gateway (serve) and the simulated PLC at the other end (plc).",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_serve_parser(sub)
    _add_plc_parser(sub)
    return run_command(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
