"""The ship's condition learnt online: identified GM, period and damping against the plant's.

``python -m benchmarks.identification --out identification.json`` (and ``identification.md``,
the table; ``--ships``, ``--landings`` for a shorter run)

Three mismatched ships, five landings each, in the simulator (`sim.closed_loop.run`) with the
ship's inclinometer fitted (the heel record `controller.LandingMPC.identified` learns from):

* ``b354_soft``: the paper's landing (36 t at y = +8.8 m), the plant's GM 0.7, inertia 1.15 and
  damping 1.5 times the booked ones;
* ``b354_stiff``: the same landing, factors 1.2 / 0.85 / 0.5;
* ``b354_tender``: B-354 with her KG 0.4 m higher (a tender condition, GM 0.66 m booked), 36 t
  at y = -6 m (starboard), factors 1.2 / 1.15 / 1.5.

Landing ``k`` of a sequence starts from its own initial roll (1.5, -1.0, 2.0, -1.5, 1.0 deg) and
sensor seed; its controller takes as prior what landings ``1..k-1`` identified, merged
(`controller.identification.merge_identified`). Each landing from the second on is also run
without a prior (same seed, same roll), so that the touchdown speeds compare like with like.

The plant's values: GM ``gm_factor*GM_booked``; the period and the linear damping ratio about
the plant's loaded static heel, with the contact's own stiffness (the weight on the deck acts
at the landing point's lever, ``-m*g*(y*sin(phi) + (z_p - T)*cos(phi))`` per radian); the
equivalent linear ratio at the identified amplitude ``zeta + 4*phi_a*b2/(3*pi*I)``.
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from benchmarks.common import note_commit_change, run_metadata, write_json  # noqa: E402

#: name -> (gm_factor, inertia_factor, damping_factor, KG raise m, container y m)
SHIPS: dict[str, tuple[float, float, float, float, float]] = {
    "b354_soft": (0.7, 1.15, 1.5, 0.0, 8.8),
    "b354_stiff": (1.2, 0.85, 0.5, 0.0, 8.8),
    "b354_tender": (1.2, 1.15, 1.5, 0.4, -6.0),
}
#: Initial heel of landing k (deg).
INITIAL_HEELS_DEG: tuple[float, ...] = (1.5, -1.0, 2.0, -1.5, 1.0)
G_M_S2 = 9.80665


def scenario(name: str, landing: int) -> Any:
    """The scenario of landing ``landing`` (0-based) of ship ``name``."""
    from sim.scenario import load_scenario

    gm_f, i_f, d_f, dkg, y_m = SHIPS[name]
    sc = load_scenario("paper")
    ship = sc.ship
    if dkg:
        cond = ship.condition
        ship = ship.with_condition(dataclasses.replace(cond, kg_m=cond.kg_m + dkg))
    roll = dataclasses.replace(sc.roll, initial_heel_rad=math.radians(INITIAL_HEELS_DEG[landing]))
    return sc.replace(
        name=f"{name}_{landing + 1}",
        ship=ship,
        container=dataclasses.replace(sc.container, y_m=y_m),
        roll=roll,
        plant=dataclasses.replace(sc.plant, gm_factor=gm_f, inertia_factor=i_f, damping_factor=d_f),
        sensors=dataclasses.replace(sc.sensors, inclinometer_enabled=True),
        sim=dataclasses.replace(sc.sim, seed=landing),
    )


def plant_truth(sc: Any) -> dict[str, float]:
    """The plant's GM, loaded period, linear damping ratio, inertia and b2 (module docstring)."""
    from sim.plant import build_plant

    P = build_plant(sc)
    phi1 = P.loaded_static_heel_rad()
    w = P.container_mass_kg * G_M_S2
    k = P.restoring_slope_n_m_rad(phi1) - w * (
        P.y_m * math.sin(phi1) + P.surface_rel_m * math.cos(phi1)
    )
    inertia = P.inertia_kg_m2
    return {
        "gm_m": sc.plant.gm_factor * float(sc.ship.gm_m),
        "natural_period_s": 2 * math.pi * math.sqrt(inertia / k),
        "linear_damping_ratio": P.linear_damping_n_m_s / (2 * math.sqrt(inertia * k)),
        "inertia_kg_m2": inertia,
        "quadratic_damping_n_m_s2": P.quadratic_damping_n_m_s2,
    }


def land(sc: Any, prior: Any) -> tuple[dict[str, Any], Any]:
    """One closed-loop landing (the MPC with ``prior``); its figures and what it identified."""
    from controller import LandingMPC
    from sim.closed_loop import make_controller, run
    from sim.task import bound_by_iterations

    booked = make_controller("mpc", sc)
    mpc = booked
    if prior is not None:
        mpc = LandingMPC(booked.ship, booked.landing_point, booked.config, prior=prior)
        bound_by_iterations(mpc)
    res = run(sc, mpc)
    m = res.metrics
    figures = {
        "touchdown_rel_velocity_m_s": m.touchdown_rel_velocity_m_s,
        "landing_time_s": m.landing_time_s,
        "early_contact": m.early_contact,
        "residual_roll_deg": m.residual_roll_deg,
        "model_gm_m": float(mpc.model_ship.gm_m),
        "model_period_s": float(mpc.model.before.natural_period_s),
    }
    return figures, mpc.identified


def sequence(name: str, n_landings: int = len(INITIAL_HEELS_DEG)) -> dict[str, Any]:
    """``n_landings`` landings of one ship (module docstring)."""
    from controller.identification import merge_identified

    merged = None
    landings = []
    for k in range(n_landings):
        sc = scenario(name, k)
        t0 = time.perf_counter()
        with_prior, ident = land(sc, merged)
        without = land(sc, None)[0] if merged is not None else with_prior
        if ident is not None:
            merged = merge_identified(merged, ident)
        truth = plant_truth(sc)
        entry: dict[str, Any] = {
            "landing": k + 1,
            "initial_heel_deg": INITIAL_HEELS_DEG[k],
            "with_prior": with_prior,
            "without_prior": without,
            "identified": None if ident is None else ident.to_dict(),
            "merged": None if merged is None else merged.to_dict(),
            "truth": truth,
            "wall_time_s": time.perf_counter() - t0,
        }
        if merged is not None:
            amp = merged.roll_amplitude_rad
            zeta_eq = truth["linear_damping_ratio"] + 4 * amp * truth[
                "quadratic_damping_n_m_s2"
            ] / (3 * math.pi * truth["inertia_kg_m2"])
            entry["truth"]["equivalent_damping_ratio"] = zeta_eq
            entry["error"] = {
                "gm": merged.gm_m / truth["gm_m"] - 1.0,
                "period": merged.natural_period_s / truth["natural_period_s"] - 1.0,
                "damping": merged.damping_ratio / zeta_eq - 1.0,
                "inertia": merged.inertia_kg_m2 / truth["inertia_kg_m2"] - 1.0,
            }
        landings.append(entry)
    gm_f, i_f, d_f, dkg, y_m = SHIPS[name]
    return {
        "ship": name,
        "gm_factor": gm_f,
        "inertia_factor": i_f,
        "damping_factor": d_f,
        "kg_raise_m": dkg,
        "container_y_m": y_m,
        "landings": landings,
    }


def _pct(x: float | None) -> str:
    return "   n/a" if x is None or not math.isfinite(x) else f"{100 * x:+6.1f}"


def table(results: list[dict[str, Any]]) -> str:
    """The text table: identified (merged) vs plant, and the touchdown speeds."""
    head = (
        f"{'ship':12} {'#':>1} {'GM id':>6} {'true':>6} {'err%':>6} {'T id':>6} {'true':>6} "
        f"{'err%':>6} {'zeta':>6} {'true':>6} {'err%':>6} {'I err%':>6} {'alarm':>5} "
        f"{'vtd prior':>9} {'vtd none':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        for e in r["landings"]:
            m, tr, err = e["merged"], e["truth"], e.get("error", {})
            wp, wo = e["with_prior"], e["without_prior"]
            if m is None:
                lines.append(f"{r['ship']:12} {e['landing']:1d}  (nothing identified)")
                continue
            zeta = m["equivalent_damping_ratio"]
            if not (
                math.isfinite(m["equivalent_damping_ratio_std"])
                and m["equivalent_damping_ratio_std"] < m["linear_damping_ratio_std"]
            ):
                zeta = m["linear_damping_ratio"]
            lines.append(
                f"{r['ship']:12} {e['landing']:1d} {m['gm_m']:6.3f} {tr['gm_m']:6.3f} "
                f"{_pct(err.get('gm'))} {m['natural_period_s']:6.2f} "
                f"{tr['natural_period_s']:6.2f} {_pct(err.get('period'))} {zeta:6.4f} "
                f"{tr['equivalent_damping_ratio']:6.4f} {_pct(err.get('damping'))} "
                f"{_pct(err.get('inertia'))} {m['alarm']:5d} "
                f"{wp['touchdown_rel_velocity_m_s']:+9.4f} {wo['touchdown_rel_velocity_m_s']:+9.4f}"
            )
    lines.append("")
    lines.append(
        "|v_td| (m/s)  landing 1   last landing prior / none   mean 2.. prior / none   max 2.. "
        "prior / none"
    )
    for r in results:
        ls = r["landings"]
        first = abs(ls[0]["with_prior"]["touchdown_rel_velocity_m_s"])
        wp = [abs(e["with_prior"]["touchdown_rel_velocity_m_s"]) for e in ls[1:]]
        wo = [abs(e["without_prior"]["touchdown_rel_velocity_m_s"]) for e in ls[1:]]
        if not wp:
            continue
        lines.append(
            f"{r['ship']:12} {first:10.4f}   {wp[-1]:8.4f} / {wo[-1]:6.4f}        "
            f"{sum(wp) / len(wp):7.4f} / {sum(wo) / len(wo):6.4f}      "
            f"{max(wp):6.4f} / {max(wo):6.4f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.identification",
        description="identified GM, period and damping vs the plant over five-landing sequences",
    )
    parser.add_argument("--out", default="identification.json", help="JSON output file")
    parser.add_argument("--workers", type=int, default=2, help="local processes (one per ship)")
    parser.add_argument("--ships", nargs="*", choices=sorted(SHIPS), help="only these ships")
    parser.add_argument(
        "--landings", type=int, default=len(INITIAL_HEELS_DEG), help="landings per ship (1-5)"
    )
    args = parser.parse_args(argv)
    if not 1 <= args.landings <= len(INITIAL_HEELS_DEG):
        parser.error(f"--landings: {args.landings} is outside 1..{len(INITIAL_HEELS_DEG)}")
    meta = run_metadata(config={"ships": SHIPS, "initial_heels_deg": INITIAL_HEELS_DEG})
    meta["caps"] = _CAPS
    names = args.ships or list(SHIPS)
    t0 = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            results = list(pool.map(sequence, names, [args.landings] * len(names)))
    else:
        results = [sequence(n, args.landings) for n in names]
    text = table(results)
    print(text)
    from sim.serialize import json_safe

    payload = {
        "benchmark": "identification",
        "metadata": note_commit_change(meta),
        "wall_time_s": time.perf_counter() - t0,
        "results": results,
        "table": text.splitlines(),
    }
    write_json(args.out, json_safe(payload))
    Path(args.out).with_suffix(".md").write_text("```\n" + text + "\n```\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
