"""The ``gantry-mpc`` command line: the simulator's and the gateway's subcommands in one.

``gantry-mpc stability|simulate|scenarios ...`` (`sim.cli`) and ``gantry-mpc serve ...``
(`gateway.cli`; it needs the ``opcua`` extra only when it runs). Each package builds its own
subcommands; this module only composes them.

It is a top-level module, not a module of one of the packages, because the command line sits
above all of them: imports flow ``gateway -> sim -> controller -> ship_model``, and the
composition has to import ``gateway``, which ``sim`` must not. A single module is enough for a
parser and a ``main``; a package would hold nothing else.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gateway.cli import add_serve_parser
from sim.cli import (
    add_scenarios_parser,
    add_simulate_parser,
    add_stability_parser,
    run_command,
)

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``gantry-mpc`` parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="gantry-mpc",
        description="Model-predictive hoist control for container gantries: simulator and PLC "
        "gateway.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    add_stability_parser(sub)
    add_simulate_parser(sub)
    add_scenarios_parser(sub)
    add_serve_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gantry-mpc`` with ``argv`` (default: the process's); the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["sweep"]:  # the designer's sweep: benchmarks.sweep, with its own parser
        from benchmarks.sweep import main as sweep_main

        return sweep_main(args[1:], prog="gantry-mpc sweep")
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
