"""Load-transfer strategies against a period error: transfer duration against the roll it leaves.

``python -m benchmarks.transfer_shaping --out transfer_shaping.json`` (and
``transfer_shaping.md``, the table; ``--seeds N`` for more sensor seeds per case)

Each strategy of ``landing.transfer_strategy`` (``instant``; ``ramp`` of
``transfer_period_factor = 1`` period; ``zv``; ``zvd``; ``bangbang``; ``auto``, the default;
``min_time``; ``timed``) lands the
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
STRATEGIES: tuple[str, ...] = (
    "instant",
    "ramp",
    "zv",
    "zvd",
    "bangbang",
    "auto",
    "min_time",
    "timed",
)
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


def land(
    job: tuple[str, str, float, int], stop_after_contact_s: float | None = None
) -> dict[str, Any]:
    """One landing: the metrics the table needs (the run ends ``stop_after_contact_s`` after
    the first contact if given)."""
    from sim.closed_loop import make_controller, run

    case, strategy, period_error, seed = job
    sc = scenario(case, strategy, period_error, seed)
    ctl = make_controller("mpc", sc)
    t0 = time.perf_counter()
    r = run(sc, ctl, controller_name="mpc", stop_after_contact_s=stop_after_contact_s)
    m = r.metrics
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
        "plant_period_s": r.info["roll_period_s"],
        "caused_roll_deg": m.caused_roll_deg,
        "caused_roll_fraction": m.caused_roll_fraction,
        "residual_roll_window_s": m.residual_roll_window_s,
        "wall_s": time.perf_counter() - t0,
    }


def _median(rows: list[dict[str, Any]], key: str) -> float:
    vals = [r[key] for r in rows if r[key] is not None and math.isfinite(r[key])]
    return statistics.median(vals) if vals else math.nan


def table(results: list[dict[str, Any]]) -> str:
    """Markdown: per case and strategy, duration and residual roll at each period error."""
    errs = (
        " | ".join(f"roll {e:+.0%}" for e in PERIOD_ERRORS)
        + " | "
        + " | ".join(f"caused / D {e:+.0%}" for e in PERIOD_ERRORS)
    )
    lines = [
        f"| case | strategy | transfer s (0 %) | release s (0 %) | {errs} "
        "| re-tension s (max over errors) |",
        "|---|---|---|---|" + "---|" * (2 * len(PERIOD_ERRORS)) + "---|",
    ]
    for case in CASES:
        for strategy in STRATEGIES:
            rows = [r for r in results if r["case"] == case and r["strategy"] == strategy]
            nominal = [r for r in rows if r["period_error"] == 0.0]
            rolls = " | ".join(
                f"{_median([r for r in rows if r['period_error'] == e], 'residual_roll_deg'):.3f}°"
                for e in PERIOD_ERRORS
            )
            by_err = [[r for r in rows if r["period_error"] == e] for e in PERIOD_ERRORS]
            rolls += " | " + " | ".join(
                f"{_median(sel, 'caused_roll_fraction'):.2f}" for sel in by_err
            )
            lines.append(
                f"| {case} | {strategy} | {_median(nominal, 'transfer_duration_s'):.1f} | "
                f"{_median(nominal, 'release_after_touchdown_s'):.1f} | {rolls} | "
                f"{max((r['rope_retension_s'] for r in rows), default=math.nan):.2f} |"
            )
    return "\n".join(lines) + "\n"


def linear_caused_fraction(steps: tuple[tuple[float, float], ...], period_s: float) -> float:
    """The roll a transfer in ``steps`` (time s, fraction of the heel change) causes on an
    undamped linear roll of ``period_s``, as a fraction of an instant transfer's:
    ``|sum A_i exp(2 pi i t_i / T)|`` (each step starts a free oscillation of its own size)."""
    z = sum(
        a * complex(math.cos(2 * math.pi * t / period_s), math.sin(2 * math.pi * t / period_s))
        for t, a in steps
    )
    return abs(z)


def tradeoff_curves(
    period_errors: tuple[float, ...] = PERIOD_ERRORS, n: int = 41
) -> list[dict[str, Any]]:
    """Transfer duration against caused roll, per strategy, on the linear undamped roll.

    The controller plans on its model's period ``T_m = (1 + e) T`` (``e`` in
    ``period_errors``, ``T`` the ship's true period, 1 here: durations are in true periods);
    the steps are `controller.transfer.shaper_steps` at ``T_m``, ``"min_time"``'s
    `min_time_steps` (the bang-bang at a budget ``f`` swept over [0, 1], nothing kept on the
    deck) and ``"auto"``'s, the shortest two monotone steps at the same budget
    (`budget_steps`); the ramps of ``k`` model periods
    (``k`` over [0, 2]) leave ``|sin(x)/x|``, ``x = pi k T_m / T``. The duration is the last
    step's time or the ramp's length (the force loop's tail, about a second, comes on top).

    Returns
    -------
    list of dict
        One per (strategy, period error): ``strategy``, ``period_error``,
        ``duration_periods`` and ``caused_fraction`` (lists; a single point for the shapers).
    """
    from controller.transfer import budget_steps, min_time_steps, shaper_steps

    out: list[dict[str, Any]] = []
    for e in period_errors:
        tm = 1.0 + e
        ks = [2.0 * i / (n - 1) for i in range(n)]
        ramp = [abs(math.sin(math.pi * k * tm) / (math.pi * k * tm)) if k > 0 else 1.0 for k in ks]
        out.append(
            {
                "strategy": "ramp",
                "period_error": e,
                "duration_periods": [k * tm for k in ks],
                "caused_fraction": ramp,
            }
        )
        fs = [i / (n - 1) for i in range(n)]
        for name, solve in (("min_time", min_time_steps), ("auto", budget_steps)):
            sts = [solve(period_s=tm, damping_ratio=0.0, fraction=f) for f in fs]
            out.append(
                {
                    "strategy": name,
                    "period_error": e,
                    "duration_periods": [st[-1][0] for st in sts],
                    "caused_fraction": [linear_caused_fraction(st, 1.0) for st in sts],
                    "budget": fs,
                }
            )
        for strategy in ("instant", "zv", "zvd", "bangbang"):
            st = shaper_steps(strategy=strategy, period_s=tm, damping_ratio=0.0)
            out.append(
                {
                    "strategy": strategy,
                    "period_error": e,
                    "duration_periods": [st[-1][0]],
                    "caused_fraction": [linear_caused_fraction(st, 1.0)],
                }
            )
    return out


#: The model's period errors ``T_model/T_true - 1`` of `robustness_table`.
ROBUSTNESS_ERRORS: tuple[float, ...] = (-0.1, -0.05, 0.0, 0.05, 0.1)
#: Budgets of `robustness_table` (``"min_time"``'s ``caused_roll_fraction_max``).
ROBUSTNESS_BUDGETS: tuple[float, ...] = (0.1, 0.25, 0.5)


def robustness_table(errors: tuple[float, ...] = ROBUSTNESS_ERRORS) -> list[dict[str, Any]]:
    """Duration (model periods) and caused roll (fraction of an instant transfer's) on the
    undamped linear roll of the bang-bang profiles (`controller.transfer.min_time_steps`: zero
    residual and each of `ROBUSTNESS_BUDGETS`), against ZV and the two monotone steps at 0.25
    (``"auto"``'s `budget_steps`), with the model's period off by each of ``errors``
    (``T_model/T_true - 1``).

    Returns
    -------
    list of dict
        ``profile``, ``duration_periods`` and ``caused_fraction`` (one per error).
    """
    from controller.transfer import budget_steps, min_time_steps, shaper_steps

    profiles = [("ZV", shaper_steps(strategy="zv", period_s=1.0, damping_ratio=0.0))]
    profiles.append(
        ("bang-bang, f = 0", min_time_steps(period_s=1.0, damping_ratio=0.0, fraction=0.0))
    )
    for f in ROBUSTNESS_BUDGETS:
        profiles.append(
            (f"bang-bang, f = {f:g}", min_time_steps(period_s=1.0, damping_ratio=0.0, fraction=f))
        )
    profiles.append(
        ("two steps, f = 0.25", budget_steps(period_s=1.0, damping_ratio=0.0, fraction=0.25))
    )
    return [
        {
            "profile": name,
            "duration_periods": steps[-1][0],
            # the steps planned on a model period of 1, the true one 1 / (1 + e)
            "caused_fraction": [linear_caused_fraction(steps, 1.0 / (1.0 + e)) for e in errors],
        }
        for name, steps in profiles
    ]


def robustness_markdown(
    rows: list[dict[str, Any]], errors: tuple[float, ...] = ROBUSTNESS_ERRORS
) -> str:
    """`robustness_table` as a markdown table (caused roll per model period error)."""
    head = " | ".join(f"{e:+.0%}" for e in errors)
    lines = [f"| profile | duration / T | {head} |", "|---|---|" + "---|" * len(errors)]
    for r in rows:
        vals = " | ".join(f"{v:.3f}" for v in r["caused_fraction"])
        lines.append(f"| {r['profile']} | {r['duration_periods']:.3f} | {vals} |")
    return "\n".join(lines) + "\n"


def tradeoff_figure(curves: list[dict[str, Any]], runs: list[dict[str, Any]] | None = None) -> Any:
    """The trade-off plot: caused roll (fraction of an instant transfer's) against the transfer
    duration (true roll periods), per strategy and period error (`tradeoff_curves`), with the
    closed-loop runs of `land` (``runs``; their touchdown-to-transfer time over the plant's
    period, their caused roll over the heel change) as markers."""
    import matplotlib.pyplot as plt

    colours = {
        "instant": "C3",
        "ramp": "C0",
        "zv": "C1",
        "zvd": "C2",
        "auto": "C4",
        "timed": "C5",
        "bangbang": "C6",
        "min_time": "C7",
    }
    styles = {-0.1: ":", 0.0: "-", 0.1: "--"}
    fig, ax = plt.subplots(figsize=(8, 5))
    for c in curves:
        e = c["period_error"]
        label = f"{c['strategy']} (model period {e:+.0%})"
        x, y = c["duration_periods"], c["caused_fraction"]
        if len(x) == 1:
            ax.plot(x, y, "o", color=colours[c["strategy"]], mfc="none", label=label)
        else:
            ax.plot(x, y, styles.get(e, "-"), color=colours[c["strategy"]], label=label)
    for r in runs or []:
        period = r.get("plant_period_s")
        if not period or r.get("caused_roll_fraction") is None:
            continue
        marker = "s" if r["case"] == "swell" else "^"
        ax.plot(
            r["transfer_duration_s"] / period,
            r["caused_roll_fraction"],
            marker,
            color=colours.get(r["strategy"], "k"),
            ms=8,
            label=f"sim {r['case']} {r['strategy']} ({r['period_error']:+.0%})",
        )
    ax.axhline(0.25, color="0.5", lw=0.8)
    ax.axvline(0.5, color="0.5", lw=0.8)
    ax.set_xlabel("transfer duration / true roll period")
    ax.set_ylabel("caused roll / instant transfer's")
    ax.set_xlim(0.0, 2.0)
    ax.set_ylim(0.0, 1.05)
    ax.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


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
