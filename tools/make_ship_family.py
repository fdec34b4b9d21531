"""Build the bundled ships other than B-354, for the landing Monte-Carlo's ship family.

Four synthetic container ships, each a parametric merchant hull (`ship_model.parametric_hull`)
with its hydrostatics and KN cross curves computed by `ship_model.Hull.to_ship_toml`, in one
loaded condition whose KG sets the metacentric height named below. They span what a crane
meets: a small coaster, a tender feeder (one 40 t box heels her several degrees), a stiff
ship and a large one. Every table is labelled synthetic: these are not any real ship's booklet.

========== ======= ====== ====== ======= ====== ======= =====================================
ship       L (m)   B (m)  D (m)  T (m)   Cb     GM (m)  why
========== ======= ====== ====== ======= ====== ======= =====================================
coaster    90      15     8      5       0.70   0.80    small: short lever, light ship
feeder     120     21     11     6.5     0.66   0.50    tender: large heel per box, long period
stiff      250     27     19     11      0.64   2.00    stiff: short period, hard deck motion
large      330     45     27     13      0.66   2.50    large: long lever, heavy ship
========== ======= ====== ====== ======= ====== ======= =====================================

Drafts of the hydrostatic table run from 0.45 T to 1.5 T (capped below the depth); the cross
curves from 0.55 to 1.4 of the design displacement, heel 0 to 90 deg in 5 deg steps. The free
surface moment is zero (the fluid GM is the solid one). Deterministic; about a minute.

Usage::

    python tools/make_ship_family.py [--out-dir ship_model/data] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from ship_model.parametric import parametric_hull  # noqa: E402

WATER_DENSITY_KG_M3 = 1025.0
HEELS_DEG = np.arange(0.0, 90.0 + 1.0, 5.0)


@dataclass(frozen=True)
class ShipSpec:
    """Particulars of one synthetic ship and the metacentric height of its condition."""

    name: str
    length_m: float
    breadth_m: float
    depth_m: float
    draft_m: float
    block_coefficient: float
    gm_m: float
    description: str


FAMILY = (
    ShipSpec("coaster", 90.0, 15.0, 8.0, 5.0, 0.70, 0.80, "a small coaster"),
    ShipSpec("feeder", 120.0, 21.0, 11.0, 6.5, 0.66, 0.50, "a tender feeder"),
    ShipSpec("stiff", 250.0, 27.0, 19.0, 11.0, 0.64, 2.00, "a stiff container ship"),
    ShipSpec("large", 330.0, 45.0, 27.0, 13.0, 0.66, 2.50, "a large container ship"),
)


def build(spec: ShipSpec, out_dir: Path) -> str:
    """Write ``<out_dir>/<name>.toml``; return a one-line summary."""
    hull = parametric_hull(
        spec.length_m,
        spec.breadth_m,
        spec.depth_m,
        spec.draft_m,
        spec.block_coefficient,
        n_stations=40,
        n_girth=32,
    )
    hs = hull.hydrostatics(spec.draft_m, water_density_kg_m3=WATER_DENSITY_KG_M3)
    displacement_t = hs.displacement_kg / 1000.0
    kg_m = hs.km_m - spec.gm_m
    drafts = np.round(
        np.linspace(0.45 * spec.draft_m, min(1.5 * spec.draft_m, 0.95 * spec.depth_m), 25), 4
    )
    disps_t = np.round(np.linspace(0.55, 1.4, 8) * displacement_t, 1)
    description = (
        f"SYNTHETIC tables of {spec.description}, not any real ship's booklet: hydrostatics and "
        "KN cross curves computed by gantry-mpc from a parametric merchant hull "
        f"(Lpp {spec.length_m:g} m, B {spec.breadth_m:g} m, D {spec.depth_m:g} m, design draft "
        f"{spec.draft_m:g} m, Cb {spec.block_coefficient:g}) in sea water of "
        f"{WATER_DENSITY_KG_M3:g} kg/m^3. KN with free sinkage and trim held (level keel). "
        f"Condition: the design displacement with KG set for GM {spec.gm_m:g} m."
    )
    hull.to_ship_toml(
        out_dir / f"{spec.name}.toml",
        name=spec.name,
        condition={
            "displacement_t": round(displacement_t, 1),
            "kg_m": round(kg_m, 4),
            "free_surface_moment_t_m": 0.0,
            "tcg_m": 0.0,
        },
        drafts_m=drafts,
        displacements_kg=disps_t * 1000.0,
        heels_deg=HEELS_DEG,
        water_density_kg_m3=WATER_DENSITY_KG_M3,
        length_m=spec.length_m,
        breadth_m=spec.breadth_m,
        depth_m=spec.depth_m,
        synthetic=True,
        description=description,
        generated_by="tools/make_ship_family.py",
    )
    return (
        f"{spec.name}: displacement {displacement_t:.0f} t, KM {hs.km_m:.3f} m, KG {kg_m:.3f} m, "
        f"GM {spec.gm_m:g} m, TPC {hs.tpc_t_cm:.2f} t/cm, LCF {hs.lcf_m:.2f} m"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", type=Path, default=REPO / "ship_model" / "data")
    parser.add_argument("--only", nargs="*", default=None, help="names to build (default: all)")
    args = parser.parse_args(argv)
    for spec in FAMILY:
        if args.only and spec.name not in args.only:
            continue
        t0 = time.perf_counter()
        line = build(spec, args.out_dir)
        print(f"{line} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
