"""The ``gantry-mpc`` command line.

Subcommands
-----------
``stability [--ship NAME|FILE]``
    The stability summary of a ship in its loading condition (GM, roll periods, static and dynamic
    heel for the paper's 36 t container at 40 % of the breadth).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence

from ship_model.constants import G_M_S2
from ship_model.errors import GantryMpcError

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gantry-mpc", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("stability", help="stability summary of a ship in its loading condition")
    p.add_argument("--ship", default="b354", help="bundled ship name or ship TOML path")
    p.add_argument("--container-t", type=float, default=36.0, help="container mass, t")
    p.add_argument(
        "--y-fraction", type=float, default=0.4, help="transverse position over B, + port"
    )
    p.set_defaults(func=_stability)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    try:
        return int(args.func(args))
    except GantryMpcError as exc:
        print(f"gantry-mpc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
