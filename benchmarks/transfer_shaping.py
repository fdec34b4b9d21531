"""Load-transfer strategies against a period error: transfer duration against the roll it leaves.

``python -m benchmarks.transfer_shaping --out transfer_shaping.json`` (and
``transfer_shaping.md``, the table; ``--seeds N`` for more sensor seeds per case)

Each strategy of ``landing.transfer_strategy`` (``instant``; ``ramp`` of
``transfer_period_factor = 1`` period; ``zv``; ``zvd``; ``timed``, the default) lands the
scenario's container in the simulator (`sim.closed_loop.run`, the MPC) on three cases:

* ``paper_calm``: the paper's landing with the ship upright and still (all the roll after the
  transfer is the transfer's own);
* ``paper``: the same with the 1.5 deg free roll left from the previous lift;
* ``swell``: the ship at rest in a JONSWAP swell (Tp 14 s, 1 deg significant roll).

The controller plans with its model's period ``T_model``; the plant's roll inertia is scaled by
``1/(1 + e)^2`` (``[plant] inertia_factor``), so that the model's period is off by
``e = T_model/T_true - 1`` in {-10 %, 0, +10 %} (0: the scenario's own plant, which still
differs from the model by its nonlinear GZ and quadratic damping).

Per run: ``transfer_duration_s`` (touchdown to the rope force below the metrics' transfer
threshold), ``release_after_touchdown_s`` (touchdown to the controller's release) and
``residual_roll_deg`` (`sim.metrics`: the largest roll about the final static heel over one
period after the transfer).
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from benchmarks.common import note_commit_change, run_metadata, write_json  # noqa: E402

#: The strategies compared, in the table's order.
STRATEGIES: tuple[str, ...] = ("instant", "ramp", "zv", "zvd", "timed")
#: Cases: name -> (scenario, initial heel deg or None for the scenario's own).
CASES: dict[str, tuple[str, float | None]] = {
    "paper_calm": ("paper", 0.0),
    "paper": ("paper", None),
    "swell": ("swell", None),
}
#: The model's period error ``T_model/T_true - 1``.
PERIOD_ERRORS: tuple[float, ...] = (-0.1, 0.0, 0.1)


def scenario(case: str, strategy: str, period_error: float, seed: int) -> Any:
    """The scenario of one run (see the module docstring)."""
    from sim.scenario import load_scenario

    name, heel_deg = CASES[case]
    sc = load_scenario(name)
    if heel_deg is not None:
        sc = dataclasses.replace(
            sc, roll=dataclasses.replace(sc.roll, initial_heel_rad=math.radians(heel_deg))
        )
    inertia = sc.plant.inertia_factor / (1.0 + period_error) ** 2
    landing: dict[str, Any] = {"transfer_strategy": strategy}
    if strategy == "ramp":
        landing["transfer_period_factor"] = 1.0
    return sc.replace(
        plant=dataclasses.replace(sc.plant, inertia_factor=inertia),
        sim=dataclasses.replace(sc.sim, seed=sc.sim.seed + seed),
        controller={**dict(sc.controller), "landing": landing},
    )


def land(job: tuple[str, str, float, int]) -> dict[str, Any]:
    """One landing: the metrics the table needs."""
    from sim.closed_loop import make_controller, run

    case, strategy, period_error, seed = job
    sc = scenario(case, strategy, period_error, seed)
    ctl = make_controller("mpc", sc)
    t0 = time.perf_counter()
    m = run(sc, ctl, controller_name="mpc").metrics
    t_land = m.landing_time_s
    return {
        "case": case,
        "strategy": strategy,
        "period_error": period_error,
        "seed": seed,
        "model_period_s": ctl.planner.loaded.op.natural_period_s,
        "landed": m.landed,
        "transferred": m.transferred,
        "released": m.released,
        "dropped_load": m.dropped_load,
        "rope_retension_s": m.rope_retension_s,
        "landing_time_s": t_land,
        "transfer_duration_s": m.transfer_time_s - t_land,
        "release_after_touchdown_s": m.release_time_s - t_land,
        "residual_roll_deg": m.residual_roll_deg,
        "residual_roll_window_s": m.residual_roll_window_s,
        "wall_s": time.perf_counter() - t0,
    }


def _median(rows: list[dict[str, Any]], key: str) -> float:
    vals = [r[key] for r in rows if r[key] is not None and math.isfinite(r[key])]
    return statistics.median(vals) if vals else math.nan


def table(results: list[dict[str, Any]]) -> str:
    """Markdown: per case and strategy, duration and residual roll at each period error."""
    errs = " | ".join(f"roll {e:+.0%}" for e in PERIOD_ERRORS)
    lines = [
        f"| case | strategy | transfer s (0 %) | release s (0 %) | {errs} "
        "| re-tension s (max over errors) |",
        "|---|---|---|---|" + "---|" * len(PERIOD_ERRORS) + "---|",
    ]
    for case in CASES:
        for strategy in STRATEGIES:
            rows = [r for r in results if r["case"] == case and r["strategy"] == strategy]
            nominal = [r for r in rows if r["period_error"] == 0.0]
            rolls = " | ".join(
                f"{_median([r for r in rows if r['period_error'] == e], 'residual_roll_deg'):.3f}°"
                for e in PERIOD_ERRORS
            )
            lines.append(
                f"| {case} | {strategy} | {_median(nominal, 'transfer_duration_s'):.1f} | "
                f"{_median(nominal, 'release_after_touchdown_s'):.1f} | {rolls} | "
                f"{max((r['rope_retension_s'] for r in rows), default=math.nan):.2f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.transfer_shaping",
        description="Load-transfer strategies (landing.transfer_strategy) against a period error.",
    )
    parser.add_argument("--out", default="transfer_shaping.json", help="JSON output file")
    parser.add_argument("--seeds", type=int, default=1, help="sensor seeds per case (>= 1)")
    parser.add_argument("--workers", type=int, default=2, help="local processes")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers: at least 1")
    from sim.serialize import json_safe

    jobs = [
        (case, strategy, err, seed)
        for case in CASES
        for strategy in STRATEGIES
        for err in PERIOD_ERRORS
        for seed in range(args.seeds)
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(land, jobs))
    md = table(results)
    meta = run_metadata(
        seed=0,
        config={
            "strategies": STRATEGIES,
            "cases": CASES,
            "period_errors": PERIOD_ERRORS,
            "seeds": args.seeds,
            "ramp_transfer_period_factor": 1.0,
        },
    )
    payload = {
        "metadata": note_commit_change(meta),
        "wall_s": time.perf_counter() - t0,
        "runs": results,
        "table_md": md,
    }
    write_json(args.out, json_safe(payload))
    Path(args.out).with_suffix(".md").write_text(md)
    sys.stdout.write(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
