"""The simulator's subcommands of the ``gantry-mpc`` command line (`gantry_mpc_cli`).

`add_stability_parser`, `add_simulate_parser` and `add_scenarios_parser` add them to any
``argparse`` subparsers; ``python -m sim.cli`` runs them alone.

Subcommands
-----------
``stability [--ship NAME|FILE]``
    The stability summary of a ship in its loading condition (GM, roll periods, static and dynamic
    heel for the paper's 36 t container at 40 % of the breadth).
``simulate [--scenario NAME|FILE] [--controller mpc|static|reactive] [--json OUT] [--plot PNG]``
    One closed-loop landing (default: the bundled ``paper`` scenario with the MPC); prints the
    metrics, writes them as JSON and plots the run.
``scenarios``
    The bundled scenarios with their descriptions.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from typing import Any

from ship_model.constants import G_M_S2
from ship_model.errors import GantryMpcError

__all__ = [
    "add_scenarios_parser",
    "add_simulate_parser",
    "add_stability_parser",
    "main",
    "run_command",
]

logger = logging.getLogger(__name__)


def _stability(args: argparse.Namespace) -> int:
    import ship_model as sm

    ship = sm.load_ship(args.ship)
    mass_kg = args.container_t * 1000.0
    y_m = args.y_fraction * ship.breadth_m
    # ship_model's convention: a weight at +y (port) gives the moment -m*g*y and a negative heel.
    moment_n_m = -mass_kg * G_M_S2 * y_m
    heel_s = ship.static_heel_rad(moment_n_m)
    heel_d = ship.dynamic_heel_rad(moment_n_m)
    rows = [
        ("ship", ship.name),
        ("displacement", f"{ship.displacement_kg / 1000:.0f} t"),
        ("mean draft", f"{ship.draft_m:.3f} m"),
        ("KG (solid) / KG fluid", f"{ship.condition.kg_m:.3f} / {ship.condition.kg_fluid_m:.3f} m"),
        ("KM", f"{ship.km_m:.3f} m"),
        ("GM (fluid)", f"{ship.gm_m:.3f} m"),
        ("roll period, IMO eq. 3-4", f"{ship.roll_period_imo_s():.2f} s"),
        (
            "roll period, eq. 2 (f = c*B)",
            f"{ship.roll_period_s(ship.imo_gyration_radius_m):.2f} s",
        ),
        (
            "heeling moment",
            f"{moment_n_m / 1e6:.3f} MN*m ({args.container_t:g} t at y = {y_m:+.2f} m)",
        ),
        ("static heel", f"{math.degrees(heel_s):.3f} deg"),
        ("dynamic heel (sudden)", f"{math.degrees(heel_d):.3f} deg"),
        ("deck height change at y (static)", f"{y_m * math.sin(heel_s) * 1000:+.1f} mm"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"Stability summary: {ship.name}")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    return 0


def _fmt(v: float, spec: str, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:{spec}}{(' ' + unit) if unit else ''}"


def _simulate(args: argparse.Namespace) -> int:
    from sim.closed_loop import make_controller, run
    from sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    changes = {}
    if args.seed is not None or args.duration is not None:
        import dataclasses

        sim_cfg = sc.sim
        if args.seed is not None:
            sim_cfg = dataclasses.replace(sim_cfg, seed=args.seed)
        if args.duration is not None:
            sim_cfg = dataclasses.replace(sim_cfg, duration_s=args.duration)
        changes["sim"] = sim_cfg
    if changes:
        sc = sc.replace(**changes)
    controller = make_controller(args.controller, sc)
    result = run(sc, controller, controller_name=args.controller)
    m = result.metrics
    st = m.step_time_us if m.step_time_us.n else m.step_time_all_us  # (a baseline never solves)
    rows = [
        ("scenario", f"{sc.name} ({sc.ship.name})"),
        ("controller", args.controller),
        ("landed", "yes" if m.landed else "NO"),
        ("touchdown relative velocity", _fmt(m.touchdown_rel_velocity_m_s, "+.3f", "m/s")),
        ("landing time", _fmt(m.landing_time_s, ".2f", "s")),
        ("time-optimal descent", _fmt(m.time_optimal_s, ".2f", "s")),
        ("landing time / optimal", _fmt(m.landing_time_ratio, ".2f")),
        ("min gap in approach", _fmt(m.min_gap_m, ".3f", "m")),
        ("early contact", "YES" if m.early_contact else "no"),
        ("load transfer before contact", _fmt(m.transfer_before_contact_s, ".2f", "s")),
        ("dropped load", "YES" if m.dropped_load else "no"),
        ("peak contact force", _fmt(m.peak_contact_force_n / 1e3, ".1f", "kN")),
        ("load transferred at", _fmt(m.transfer_time_s, ".2f", "s")),
        (
            "rope force after transfer, max",
            _fmt(m.rope_force_after_transfer_max_n / 1e3, ".1f", "kN"),
        ),
        ("released (controller) at", _fmt(m.release_time_s, ".2f", "s")),
        (
            "rope force after release, max",
            _fmt(m.rope_force_after_release_max_n / 1e3, ".1f", "kN")
            + (
                f" ({m.rope_force_after_release_max_n / (sc.container.mass_kg * G_M_S2):.2f} of "
                f"the weight; above 10 % for {m.rope_retension_s:.1f} s)"
                if m.released
                else ""
            ),
        ),
        ("rope paid out after release", _fmt(m.payout_after_release_m, ".2f", "m")),
        (
            "residual roll",
            f"{_fmt(m.residual_roll_deg, '.3f', 'deg')} about "
            f"{m.static_heel_final_deg:+.3f} deg (window {m.residual_roll_window_s:.1f} s)",
        ),
        (
            f"step time median / p99 / max ({st.n} steps"
            + (" that solved)" if m.step_time_us.n else ")"),
            f"{_fmt(st.median, '.0f')} / {_fmt(st.p99, '.0f')} / {_fmt(st.max, '.0f')} us",
        ),
        ("command limit violations", f"{m.command_violations} (jerk: {m.jerk_violations})"),
        ("statuses", ", ".join(f"{k} {v}" for k, v in m.status_counts.items())),
        ("wall time", f"{result.wall_time_s:.2f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"Closed-loop landing: {sc.name} / {args.controller}")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    if args.json:
        result.to_json(args.json, series=args.json_series, timing=not args.no_timing)
        print(f"  metrics written to {args.json}")
    if args.plot:
        from sim.plot import plot_result

        plot_result(result, args.plot)
        print(f"  plot written to {args.plot}")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from sim.scenario import list_scenarios, load_scenario

    names = list_scenarios()
    width = max(len(n) for n in names)
    for n in names:
        sc = load_scenario(n)
        print(f"{n:<{width}}  {sc.description}")
    return 0


def add_stability_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``stability`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    p = subparsers.add_parser(
        "stability", help="stability summary of a ship in its loading condition"
    )
    p.add_argument("--ship", default="b354", help="bundled ship name or ship TOML path")
    p.add_argument("--container-t", type=float, default=36.0, help="container mass, t")
    p.add_argument(
        "--y-fraction", type=float, default=0.4, help="transverse position over B, + port"
    )
    p.set_defaults(func=_stability)
    return p


def add_simulate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    from sim.closed_loop import CONTROLLERS

    p = subparsers.add_parser("simulate", help="run one closed-loop landing and print its metrics")
    p.add_argument("--scenario", default="paper", help="bundled scenario name or scenario TOML")
    p.add_argument("--controller", default="mpc", choices=CONTROLLERS, help="hoist controller")
    p.add_argument("--json", metavar="OUT", help="write the metrics as JSON")
    p.add_argument("--json-series", action="store_true", help="include the time series in the JSON")
    p.add_argument(
        "--no-timing",
        action="store_true",
        help="leave wall-clock figures out of the JSON (bit-identical for the same seed)",
    )
    p.add_argument("--plot", metavar="OUT.png", help="plot the run (needs matplotlib)")
    p.add_argument("--seed", type=int, help="override sim.seed")
    p.add_argument("--duration", type=float, help="override sim.duration_s, s")
    p.set_defaults(func=_simulate)
    return p


def add_scenarios_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``scenarios`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    p = subparsers.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=_scenarios)
    return p


def run_command(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (with ``-v``/``--verbose``) and run the subcommand's ``args.func``.

    Returns its exit code; a `GantryMpcError` is printed as ``gantry-mpc: error: ...`` and
    gives 2.
    """
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    try:
        return int(args.func(args))
    except GantryMpcError as exc:
        print(f"gantry-mpc: error: {exc}", file=sys.stderr)
        return 2


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.cli stability|simulate|scenarios ...`` (as in ``gantry-mpc``)."""
    parser = argparse.ArgumentParser(prog="python -m sim.cli", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    add_stability_parser(sub)
    add_simulate_parser(sub)
    add_scenarios_parser(sub)
    return run_command(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
