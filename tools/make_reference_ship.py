"""Build the bundled B-354 reference ship file, ``ship_model/data/b354.toml``.

The hull form and cross curves of the Polish semi-container ship B-354 (Krata et al. 2012) are not
published. This script builds a parametric merchant hull (`ship_model.parametric_hull`) matched to
the paper's particulars -- Lpp 140 m, B 22 m, mean draft 6.55 m, displacement 14124 t in sea water
of 1025 kg/m^3, hence Cb = 0.683 -- with an ASSUMED moulded depth of 12.5 m, computes its upright
hydrostatics (drafts 3.0 to 10.0 m in 0.25 m steps) and its KN cross curves (8000 to 20000 t,
heel 0 to 90 deg in 5 deg steps; free sinkage, trim held), and writes them with the paper's
loading condition No. 11 (KG 8.88 m, free-surface moment 2439 t*m). The tables are labelled
synthetic. Deterministic; runs in a few seconds.

Usage::

    python tools/make_reference_ship.py [--out ship_model/data/b354.toml]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from ship_model.hull import Hull  # noqa: E402
from ship_model.parametric import parametric_hull  # noqa: E402

#: Particulars from the paper (Krata, Szpytko, Weintrit 2012).
LENGTH_M = 140.0
BREADTH_M = 22.0
DRAFT_M = 6.55
DISPLACEMENT_T = 14124.0
WATER_DENSITY_KG_M3 = 1025.0
KG_M = 8.88
FREE_SURFACE_MOMENT_T_M = 2439.0
#: ASSUMED: the moulded depth is not published.
DEPTH_M = 12.5

BLOCK_COEFFICIENT = DISPLACEMENT_T * 1000.0 / (WATER_DENSITY_KG_M3 * LENGTH_M * BREADTH_M * DRAFT_M)

#: Form parameters of the parametric hull (see `ship_model.parametric`), chosen for a loaded
#: semi-container ship: short parallel midbody, U sections, wide immersed transom, full waterplane.
FORM = dict(
    parallel_midbody_fraction=0.10,
    entrance_fraction=0.55,
    bilge_radius_m=1.98,
    transom_breadth_fraction=0.80,
    transom_height_fraction=0.85,
    stem_breadth_fraction=0.01,
    waterline_exponent_ratio=2.0,
    stem_bilge_depth_fraction=1.0,
    n_stations=60,
    n_girth=48,
)

DRAFTS_M = np.round(np.linspace(3.0, 10.0, 29), 6)
KN_DISPLACEMENTS_T = np.arange(8000.0, 20000.0 + 1.0, 1500.0)
HEELS_DEG = np.arange(0.0, 90.0 + 1.0, 5.0)

DESCRIPTION = (
    "SYNTHETIC tables, not the ship's stability booklet: hydrostatics and KN cross curves "
    "computed by gantry-mpc from a parametric merchant hull (U sections with a 1.98 m bilge "
    "radius, 10 % parallel midbody, wide immersed transom, flat deck) matched to the particulars "
    "of the Polish semi-container ship B-354 in Krata, Szpytko, Weintrit (2012): Lpp 140 m, "
    "B 22 m, mean draft 6.55 m, displacement 14124 t in sea water of 1025 kg/m^3 (Cb 0.683). "
    "The moulded depth 12.5 m is ASSUMED (not published). KN with free sinkage and trim held "
    "(level keel). Condition: the paper's loading condition No. 11 (KG 8.88 m, free-surface "
    "moment 2439 t*m)."
)


def build_reference_hull() -> Hull:
    """The parametric B-354 hull (deterministic)."""
    return parametric_hull(LENGTH_M, BREADTH_M, DEPTH_M, DRAFT_M, BLOCK_COEFFICIENT, **FORM)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=REPO / "ship_model" / "data" / "b354.toml", help="output file"
    )
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    hull = build_reference_hull()
    hull.to_ship_toml(
        args.out,
        name="B-354",
        condition={
            "displacement_t": DISPLACEMENT_T,
            "kg_m": KG_M,
            "free_surface_moment_t_m": FREE_SURFACE_MOMENT_T_M,
            "tcg_m": 0.0,
        },
        drafts_m=DRAFTS_M,
        displacements_kg=KN_DISPLACEMENTS_T * 1000.0,
        heels_deg=HEELS_DEG,
        water_density_kg_m3=WATER_DENSITY_KG_M3,
        length_m=LENGTH_M,
        breadth_m=BREADTH_M,
        depth_m=DEPTH_M,
        synthetic=True,
        description=DESCRIPTION,
        generated_by="tools/make_reference_ship.py",
    )
    elapsed = time.perf_counter() - t0

    hs = hull.hydrostatics(DRAFT_M, water_density_kg_m3=WATER_DENSITY_KG_M3)
    kg_fluid = KG_M + FREE_SURFACE_MOMENT_T_M / DISPLACEMENT_T
    cb = hs.volume_m3 / (LENGTH_M * BREADTH_M * DRAFT_M)
    cwp = hs.waterplane_area_m2 / (LENGTH_M * BREADTH_M)
    heels = np.radians([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    gz = hull.kn_m(DISPLACEMENT_T * 1000.0, heels) - kg_fluid * np.sin(heels)
    print(f"wrote {args.out} ({len(hull.mesh.faces)} faces) in {elapsed:.2f} s")
    print(
        f"at T = {DRAFT_M} m: displacement {hs.displacement_kg / 1000.0:.2f} t, Cb {cb:.5f}, "
        f"Cwp {cwp:.4f}, KB {hs.kb_m:.3f} m, BM {hs.bm_m:.3f} m, KM {hs.km_m:.3f} m, "
        f"TPC {hs.tpc_t_cm:.2f} t/cm, LCB {hs.lcb_m:.2f} m, LCF {hs.lcf_m:.2f} m, "
        f"KML {hs.kml_m:.1f} m"
    )
    print(f"KG_fluid {kg_fluid:.4f} m -> GM_fluid {hs.km_m - kg_fluid:.3f} m")
    print("GZ at 10..60 deg (m): " + " ".join(f"{v:.3f}" for v in gz))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
