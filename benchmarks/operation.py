"""A seeded Monte-Carlo over a bay plan worked by its cranes: coordinated against uncoordinated.

``python -m benchmarks.operation [--plan b354_40m_2c] [--n 8] [--moves N] [--workers 2]
[--scheduler ADDRESS] [--controller mpc] [--static] [--isolated] [--seed 0]
[--out operation.json] [--quiet]``

Each of the ``--n`` variants is the bundled plan (``--plan``, `sim.bayplan`; its first
``--moves`` moves if given) with, drawn from one seeded generator per variant
(`sample_variants`, ``numpy.random.default_rng([seed, k])``: a variant does not change with
``--n``):

* **masses**: every move's mass x [0.85, 1.15] (within (0, 80] t);
* **plant-versus-model mismatch** (``[plant]``, unknown to the controller): GM x [0.85, 1.15],
  roll inertia x [0.9, 1.1], roll damping x [0.6, 1.4];
* **swell** in half of the variants (the landings' starting roll: each landing of
  `sim.operation` starts at its static heel, so without swell the ship is at rest when a
  descent starts): JONSWAP, significant roll 0.2-0.8 deg, peak period 10-16 s;
* **sensors**: laser noise 2-10 mm, latency 20-60 ms, dropouts 0-5 %; encoder speed noise
  2-10 mm/s; load-cell noise 1-4 kN; inclinometer noise 0.01-0.04 deg;
* the landings' seeds: ``run_operation(seed=1000*(seed + 1) + k)``.

Every variant is worked twice with the same draws (and so the same noise): **uncoordinated**
(the other cranes' transfers are unknown moments to a landing's MPC) and **coordinated**
(announced through the ship state, `sim.operation`); with ``--static`` a third time by
static-method cranes (**static**, `sim.baselines.StaticBaseline`), the moves-per-hour
reference; with ``--isolated`` by MPC cranes whose landings have none of the other cranes'
transfers in their windows (**isolated**, `sim.operation`): what the touchdown would be if
the other cranes' moments cost nothing, the bound of what coordination can buy. The runs go
to local processes (``--workers``) or a Dask cluster (``--scheduler``) through
`benchmarks.common.map_tasks`, the executor of `benchmarks.landing`.

Summary per mode (Markdown on stdout and next to the JSON): moves per hour per crane (p50 over
the variants), cycle time p50/p95 and touchdown ``|v|`` p50/p95/max over every move of every
variant, the largest heel (max over the variants, with the variants' p50), early contacts, and
the alarms (counted by kind), the GM error (``|identified - true| / true`` over every move,
`sim.operation`'s ``gm_error``: the largest over the variants and the p50 of their p95s); and,
per variant, the coordinated run's p95 touchdown against the uncoordinated one's (the ratio's
p50 over the variants) and, with ``--static``, each mode's moves per hour against the static
cranes'. The legs (`sim.operation`'s ``legs_s``) summed over every move of every variant: the
summed cycle, the landing legs' share of it, each mode's summed cycle against the static
cranes', and the bound with instant landings ``(L + S)/L`` (``S`` the static landing legs,
``L`` the rest of the static cycles). A table per variant lists its plant GM factor and
swell, the modes' p95 touchdown, early contacts and largest GM error, and the moves-per-hour
ratios.
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import functools  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.common import map_tasks, note_commit_change, run_metadata, write_json  # noqa: E402

__all__ = [
    "ALL_MODES",
    "BENCHMARK",
    "ISOLATED",
    "MODES",
    "apply_variant",
    "execute",
    "format_report",
    "main",
    "run_variant",
    "sample_variants",
    "summarize_runs",
]

BENCHMARK = "operation"
#: The two ways of working a variant: whether the cranes share one ship state.
MODES: dict[str, bool] = {"uncoordinated": False, "coordinated": True}
#: The mode of ``--static``: the variant worked by static-method cranes (uncoordinated).
STATIC = "static"
#: The mode of ``--isolated``: the MPC cranes, each landing without the other cranes'
#: transfers in its window (`sim.operation`): the bound of what coordination can buy.
ISOLATED = "isolated"
#: Every mode in report order.
ALL_MODES: tuple[str, ...] = (*MODES, ISOLATED, STATIC)
_DEG = math.pi / 180.0
_MAX_MASS_KG = 80e3


def sample_variants(n: int, seed: int = 0, n_moves: int = 0) -> list[dict[str, Any]]:
    """``n`` variants (module docstring), each from ``default_rng([seed, k])``; ``n_moves`` mass
    factors each (the plan's moves)."""
    out = []
    for k in range(n):
        rng = np.random.default_rng([seed, k])
        out.append(
            {
                "index": k,
                "seed": 1000 * (seed + 1) + k,
                "mass_factors": rng.uniform(0.85, 1.15, size=n_moves).tolist(),
                "plant_gm_factor": float(rng.uniform(0.85, 1.15)),
                "plant_inertia_factor": float(rng.uniform(0.9, 1.1)),
                "plant_damping_factor": float(rng.uniform(0.6, 1.4)),
                "swell_enabled": bool(rng.random() < 0.5),
                "swell_roll_amplitude_deg": float(rng.uniform(0.2, 0.8)),
                "swell_peak_period_s": float(rng.uniform(10.0, 16.0)),
                "gap_noise_std_m": float(rng.uniform(0.002, 0.010)),
                "gap_latency_s": float(rng.uniform(0.02, 0.06)),
                "gap_dropout_probability": float(rng.uniform(0.0, 0.05)),
                "encoder_speed_noise_std_m_s": float(rng.uniform(0.002, 0.010)),
                "load_cell_noise_std_n": float(rng.uniform(1e3, 4e3)),
                "inclinometer_noise_std_deg": float(rng.uniform(0.01, 0.04)),
            }
        )
    return out


def apply_variant(plan: Any, variant: dict[str, Any]) -> Any:
    """``plan`` (a `sim.bayplan.BayPlan`) with the variant's masses, plant, swell and sensors.

    Raises
    ------
    ConfigError
        If the variant's mass factors do not match the plan's moves.
    """
    from ship_model.errors import ConfigError
    from sim.scenario import SwellConfig

    factors = variant["mass_factors"]
    if len(factors) != len(plan.moves):
        raise ConfigError(
            f"variant.mass_factors: {len(factors)} factors for {len(plan.moves)} moves"
        )
    moves = tuple(
        dataclasses.replace(m, mass_kg=min(m.mass_kg * f, _MAX_MASS_KG))
        for m, f in zip(plan.moves, factors, strict=True)
    )
    sc = plan.scenario
    plant = dataclasses.replace(
        sc.plant,
        gm_factor=variant["plant_gm_factor"],
        inertia_factor=variant["plant_inertia_factor"],
        damping_factor=variant["plant_damping_factor"],
    )
    swell = (
        SwellConfig(
            enabled=True,
            roll_amplitude_rad=variant["swell_roll_amplitude_deg"] * _DEG,
            peak_period_s=variant["swell_peak_period_s"],
        )
        if variant["swell_enabled"]
        else dataclasses.replace(sc.swell, enabled=False)
    )
    sensors = dataclasses.replace(
        sc.sensors,
        gap_noise_std_m=variant["gap_noise_std_m"],
        gap_latency_s=variant["gap_latency_s"],
        gap_dropout_probability=variant["gap_dropout_probability"],
        encoder_speed_noise_std_m_s=variant["encoder_speed_noise_std_m_s"],
        load_cell_noise_std_n=variant["load_cell_noise_std_n"],
        inclinometer_noise_std_rad=variant["inclinometer_noise_std_deg"] * _DEG,
    )
    return dataclasses.replace(
        plan, moves=moves, scenario=sc.replace(plant=plant, swell=swell, sensors=sensors)
    )


def _load(plan_name: str, n_moves: int | None) -> Any:
    from sim.bayplan import load_plan

    plan = load_plan(plan_name)
    if n_moves is not None:
        plan = dataclasses.replace(plan, moves=plan.moves[:n_moves])
    return plan


def run_variant(
    task: tuple[dict[str, Any], str],
    *,
    plan_name: str,
    n_moves: int | None = None,
    controller: str = "mpc",
) -> dict[str, Any]:
    """One variant worked in one mode (``task = (variant, mode)``); never raises (a failed run
    records its error)."""
    from sim.operation import run_operation

    variant, mode = task
    t0 = time.perf_counter()
    out: dict[str, Any] = {"variant": variant["index"], "mode": mode, "pid": os.getpid()}
    try:
        plan = apply_variant(_load(plan_name, n_moves), variant)
        res = run_operation(
            plan,
            controller="static" if mode == STATIC else controller,
            seed=variant["seed"],
            coordinated=MODES.get(mode, False),
            isolated=mode == ISOLATED,
        )
        s = res.summary()
        out["summary"] = s
        out["plant_gm_factor"] = variant["plant_gm_factor"]
        out["swell"] = (
            f"{variant['swell_roll_amplitude_deg']:.2f} deg {variant['swell_peak_period_s']:.1f} s"
            if variant["swell_enabled"]
            else None
        )
        out["cycle_times_s"] = [r.cycle_time_s for r in res.moves]
        out["touchdown_abs_m_s"] = [
            abs(r.landing["touchdown_rel_velocity_m_s"])
            for r in res.moves
            if r.landing is not None and math.isfinite(r.landing["touchdown_rel_velocity_m_s"])
        ]
    except Exception as exc:  # one failed run must not stop the campaign
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc(limit=3)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def execute(
    variants: Sequence[dict[str, Any]],
    *,
    plan_name: str,
    n_moves: int | None = None,
    controller: str = "mpc",
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    static: bool = False,
    isolated: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every variant in every mode (and `ISOLATED` with ``isolated``, `STATIC` with
    ``static``); the results in (variant, mode) order and the executor."""
    from sim.progress import progress as progress_bar

    modes = [*MODES, *([ISOLATED] if isolated else []), *([STATIC] if static else [])]
    tasks = [(v, mode) for v in variants for mode in modes]
    results: dict[tuple[int, str], dict[str, Any]] = {}
    with progress_bar(
        total=len(tasks), desc="operation MC", unit="run", enabled=None if progress else False
    ) as bar:

        def done(res: dict[str, Any]) -> None:
            results[(int(res["variant"]), str(res["mode"]))] = res
            bar.update(1)

        fn = functools.partial(
            run_variant, plan_name=plan_name, n_moves=n_moves, controller=controller
        )
        info = map_tasks(
            fn,
            tasks,
            done=done,
            workers=workers,
            scheduler=scheduler,
            keys=[f"operation-{v['index']}-{mode}" for v, mode in tasks],
            name="benchmarks.operation",
        )
    return [results[(int(v["index"]), mode)] for v, mode in tasks], info


def _pct(values: Sequence[float], *, with_max: bool = False) -> dict[str, Any]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        out: dict[str, Any] = {"n": 0, "p50": None, "p95": None}
        return {**out, "max": None} if with_max else out
    out = {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95))}
    return {**out, "max": float(a.max())} if with_max else out


def _alarm_kind(text: str) -> str:
    """``"move[3] (QC1): 12 fallback steps"`` -> ``"fallback steps"`` (the move and the
    counts dropped: the kind)."""
    kind = text.split(": ", 1)[-1]
    words = [w for w in kind.split() if not w.replace(".", "", 1).isdigit()]
    return " ".join(words)


def _modes(results: Sequence[dict[str, Any]]) -> list[str]:
    """`MODES`, and `ISOLATED` and `STATIC` if a result has them."""
    present = {r["mode"] for r in results}
    return [m for m in ALL_MODES if m in MODES or m in present]


def _legs(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The legs summed over the runs' moves: the cycles' sum, the landing legs' and the
    lift-offs' (the legs a controller sets), and the landing legs' share."""
    cycle = sum(float(r["summary"].get("cycle_sum_s", math.nan)) for r in rs)
    legs: Counter[str] = Counter()
    for r in rs:
        legs.update(r["summary"].get("legs_s", {}))
    return {
        "cycle_sum_s": cycle,
        "landing_s": float(legs["landing"]),
        "landing_share": float(legs["landing"]) / cycle if cycle > 0 else None,
        "legs_s": dict(legs),
    }


def _gm_max(summary: dict[str, Any]) -> float | None:
    g = summary.get("gm_error", {}).get("max")
    return g if g is not None and math.isfinite(g) else None


def summarize_runs(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per mode: the figures of the module docstring; the paired p95 touchdown ratio and
    moves-per-hour ratios; the per-variant rows."""
    out: dict[str, Any] = {}
    for mode in _modes(results):
        rs = [r for r in results if r["mode"] == mode and "summary" in r]
        failed = sum(r["mode"] == mode and "error" in r for r in results)
        cranes = sorted({c for r in rs for c in r["summary"]["per_crane"]})
        per_crane = {
            c: _pct([r["summary"]["per_crane"][c]["moves_per_hour"] for r in rs]) for c in cranes
        }
        heels = [r["summary"]["max_abs_heel_deg"] for r in rs]
        alarms = Counter(_alarm_kind(a) for r in rs for a in r["summary"]["alarms"])
        out[mode] = {
            "runs": len(rs),
            "failed": failed,
            "moves_per_hour": _pct([r["summary"]["moves_per_hour"] for r in rs]),
            "moves_per_hour_per_crane": per_crane,
            "cycle_time_s": _pct([t for r in rs for t in r["cycle_times_s"]]),
            "touchdown_abs_m_s": _pct(
                [v for r in rs for v in r["touchdown_abs_m_s"]], with_max=True
            ),
            "max_abs_heel_deg": {"max": max(heels) if heels else None, **_pct(heels)},
            "max_abs_trim_deg": max((r["summary"]["max_abs_trim_deg"] for r in rs), default=None),
            "early_contacts": sum(int(r["summary"]["early_contacts"]) for r in rs),
            "gm_error": {
                "max": max(
                    (g for r in rs if (g := _gm_max(r["summary"])) is not None), default=None
                ),
                "p95_p50": _pct(
                    [r["summary"].get("gm_error", {}).get("p95", math.nan) for r in rs]
                )["p50"],
            },
            "alarms": sum(alarms.values()),
            "alarms_by_kind": dict(sorted(alarms.items())),
            "legs": _legs(rs),
            "wall_time_s": float(sum(r["wall_time_s"] for r in rs)),
        }
    by_variant: dict[int, dict[str, float]] = {}
    for r in results:
        if "summary" in r:
            p95 = r["summary"]["touchdown_abs_m_s"]["p95"]
            by_variant.setdefault(int(r["variant"]), {})[r["mode"]] = p95
    ratios = [
        d["coordinated"] / d["uncoordinated"]
        for d in by_variant.values()
        if {"coordinated", "uncoordinated"} <= d.keys()
        and all(v is not None and math.isfinite(v) for v in d.values())
        and d["uncoordinated"] > 0
    ]
    rows = _per_variant(results)
    out["paired"] = {
        "touchdown_p95_ratio_coordinated_to_uncoordinated": _pct(ratios),
        "variants_where_coordinated_p95_is_lower": sum(x < 1.0 for x in ratios),
        "variants_compared": len(ratios),
        **{
            f"moves_per_hour_ratio_{m}_to_static": _pct(
                [r[f"moves_per_hour_ratio_{m}_to_static"] for r in rows]
            )
            for m in MODES
        },
    }
    out["per_variant"] = rows
    out["leg_bound"] = _leg_bound(out)
    return out


def _leg_bound(out: dict[str, Any]) -> dict[str, Any]:
    """Moves per hour against the static cranes' from the summed cycles: each mode's ratio
    ``C_static / C_mode`` (the summed cycle, all variants), and the bound with instant
    landings ``(L + S)/(L + 0)``, ``S`` the static landing legs and ``L`` the rest of the
    static cycles (empty without a static run)."""
    st = out.get(STATIC, {}).get("legs")
    if not st or not st["cycle_sum_s"] > 0:
        return {}
    rest = st["cycle_sum_s"] - st["landing_s"]
    return {
        "static_cycle_sum_s": st["cycle_sum_s"],
        "static_landing_s": st["landing_s"],
        "static_other_legs_s": rest,
        "instant_landing_bound": st["cycle_sum_s"] / rest if rest > 0 else None,
        "cycle_ratio_to_static": {
            m: st["cycle_sum_s"] / d["legs"]["cycle_sum_s"]
            for m, d in out.items()
            if isinstance(d, dict) and "legs" in d and d["legs"]["cycle_sum_s"] > 0
        },
    }


def _per_variant(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per variant: its plant GM factor and swell, each mode's p95 touchdown, early
    contacts and largest GM error, the coordinated / uncoordinated p95 ratio and each mode's
    moves per hour over the static cranes' (None where a run is missing or failed)."""
    by: dict[int, dict[str, dict[str, Any]]] = {}
    for r in results:
        if "summary" in r:
            by.setdefault(int(r["variant"]), {})[str(r["mode"])] = r
    rows = []
    for k in sorted(by):
        runs = by[k]
        row: dict[str, Any] = {"variant": k}
        any_run = next(iter(runs.values()))
        row["plant_gm_factor"] = any_run.get("plant_gm_factor")
        row["swell"] = any_run.get("swell")
        for m in MODES:
            s = runs[m]["summary"] if m in runs else None
            row[f"touchdown_p95_{m}"] = None if s is None else s["touchdown_abs_m_s"]["p95"]
            row[f"early_contacts_{m}"] = None if s is None else int(s["early_contacts"])
            row[f"gm_error_max_{m}"] = None if s is None else _gm_max(s)
        iso = runs.get(ISOLATED, {}).get("summary")
        row["touchdown_p95_isolated"] = None if iso is None else iso["touchdown_abs_m_s"]["p95"]
        u, c = row["touchdown_p95_uncoordinated"], row["touchdown_p95_coordinated"]
        ok = all(v is not None and math.isfinite(v) for v in (u, c))
        row["touchdown_p95_ratio"] = c / u if ok and u > 0 else None
        st = runs.get(STATIC, {}).get("summary", {}).get("moves_per_hour")
        for m in MODES:
            mph = runs[m]["summary"]["moves_per_hour"] if m in runs else None
            good = mph is not None and st is not None and math.isfinite(st) and st > 0
            row[f"moves_per_hour_ratio_{m}_to_static"] = mph / st if good else None
        rows.append(row)
    return rows


def _f(v: Any, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def format_report(payload: dict[str, Any]) -> str:
    """The Markdown summary."""
    cfg, s = payload["config"], payload["summary"]
    ex = payload["executor"]
    modes = [m for m in ALL_MODES if m in s]
    lines = [
        f"# Operation Monte-Carlo: {cfg['plan']} ({cfg['moves']} moves), {cfg['controller']}, "
        f"{cfg['n']} variants x {len(modes)} modes",
        "",
        f"{ex['executor']}, {ex.get('workers')} workers, wall time "
        f"{payload['wall_time_s']:.0f} s; seed {cfg['seed']}.",
        "",
        "| | " + " | ".join(modes) + " |",
        "|---|" + "---|" * len(modes),
    ]

    def row(label: str, get: Any) -> None:
        lines.append(f"| {label} | " + " | ".join(get(s[m]) for m in modes) + " |")

    row("runs (failed)", lambda d: f"{d['runs']} ({d['failed']})")
    row("moves per hour, all cranes, p50", lambda d: _f(d["moves_per_hour"]["p50"], ".1f"))
    cranes = sorted({c for m in modes for c in s[m]["moves_per_hour_per_crane"]})
    for c in cranes:
        row(
            f"moves per hour, {c}, p50",
            lambda d, c=c: _f(d["moves_per_hour_per_crane"].get(c, {}).get("p50"), ".1f"),
        )
    row(
        "cycle time p50 / p95, s",
        lambda d: f"{_f(d['cycle_time_s']['p50'], '.1f')} / {_f(d['cycle_time_s']['p95'], '.1f')}",
    )
    row(
        "touchdown \\|v\\| p50 / p95 / max, m/s",
        lambda d: " / ".join(_f(d["touchdown_abs_m_s"][k], ".3f") for k in ("p50", "p95", "max")),
    )
    row(
        "largest \\|heel\\|, max (p50 over variants), deg",
        lambda d: (
            f"{_f(d['max_abs_heel_deg']['max'], '.3f')} ({_f(d['max_abs_heel_deg']['p50'], '.3f')})"
        ),
    )
    row("early contacts", lambda d: str(d["early_contacts"]))
    row(
        "GM \\|error\\|/GM, max (p50 of p95s), %",
        lambda d: (
            f"{_f(_scaled(d['gm_error']['max']), '.1f')} "
            f"({_f(_scaled(d['gm_error']['p95_p50']), '.1f')})"
        ),
    )
    row(
        "alarms",
        lambda d: (
            str(d["alarms"])
            + (
                " (" + ", ".join(f"{k}: {n}" for k, n in d["alarms_by_kind"].items()) + ")"
                if d["alarms"]
                else ""
            )
        ),
    )
    row(
        "summed cycle / landing legs (share), s",
        lambda d: (
            f"{_f(d['legs']['cycle_sum_s'], '.0f')} / {_f(d['legs']['landing_s'], '.0f')} "
            f"({_f(_scaled(d['legs']['landing_share']), '.1f')} %)"
        ),
    )
    p = s["paired"]
    r = p["touchdown_p95_ratio_coordinated_to_uncoordinated"]
    lines += [
        "",
        f"Per variant, coordinated p95 touchdown / uncoordinated: p50 {_f(r['p50'], '.2f')}, "
        f"p95 {_f(r['p95'], '.2f')}; lower in {p['variants_where_coordinated_p95_is_lower']} "
        f"of {p['variants_compared']} variants.",
    ]
    if STATIC in s:
        lines.append(
            "Moves per hour over the static cranes', p50 over the variants: "
            + ", ".join(
                f"{m} {_f(p[f'moves_per_hour_ratio_{m}_to_static']['p50'], '.2f')}" for m in MODES
            )
            + "."
        )
    b = s.get("leg_bound", {})
    if b:
        lines.append(
            "Summed cycles over the static cranes' (all variants): "
            + ", ".join(f"{m} {v:.3f}x" for m, v in b["cycle_ratio_to_static"].items())
            + f"; with instant landings at most {_f(b['instant_landing_bound'], '.3f')}x "
            f"((L + S)/L: S {b['static_landing_s']:.0f} s of static landing legs, L "
            f"{b['static_other_legs_s']:.0f} s of the other legs)."
        )
    if ISOLATED in s:
        iso = s[ISOLATED]["touchdown_abs_m_s"]
        lines.append(
            "Isolated (no other cranes' transfers in a landing's window) touchdown |v| p50 / "
            f"p95 / max: {_f(iso['p50'], '.3f')} / {_f(iso['p95'], '.3f')} / "
            f"{_f(iso['max'], '.3f')} m/s."
        )
    lines += [
        "",
        "| variant | plant GM x | swell | p95 \\|v\\| unc. / coo. / iso., m/s | coo./unc. | early "
        "unc. / coo. | GM \\|error\\| max unc. / coo., % | moves/h over static unc. / coo. |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in s.get("per_variant", []):
        lines.append(
            f"| {v['variant']} | {_f(v['plant_gm_factor'], '.3f')} | {v['swell'] or '-'} | "
            f"{_f(v['touchdown_p95_uncoordinated'], '.3f')} / "
            f"{_f(v['touchdown_p95_coordinated'], '.3f')} / "
            f"{_f(v.get('touchdown_p95_isolated'), '.3f')} | "
            f"{_f(v['touchdown_p95_ratio'], '.2f')} | "
            f"{_f(v['early_contacts_uncoordinated'], 'd')} / "
            f"{_f(v['early_contacts_coordinated'], 'd')} | "
            f"{_f(_scaled(v['gm_error_max_uncoordinated']), '.1f')} / "
            f"{_f(_scaled(v['gm_error_max_coordinated']), '.1f')} | "
            f"{_f(v['moves_per_hour_ratio_uncoordinated_to_static'], '.2f')} / "
            f"{_f(v['moves_per_hour_ratio_coordinated_to_static'], '.2f')} |"
        )
    return "\n".join(lines)


def _scaled(v: float | None, k: float = 100.0) -> float | None:
    return None if v is None else k * v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.operation",
        description="Monte-Carlo over a bay plan: coordinated against uncoordinated cranes "
        "(module docstring).",
    )
    p.add_argument("--plan", default="b354_40m_2c", help="bundled plan name or plan TOML")
    p.add_argument("--n", type=int, default=8, help="variants (each worked in both modes)")
    p.add_argument("--moves", type=int, default=None, help="work only the first N moves")
    p.add_argument("--workers", type=int, default=2, help="local processes (1: serial)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--controller", default="mpc", help="mpc, static or reactive")
    p.add_argument(
        "--static",
        action="store_true",
        help="also work every variant with static-method cranes (the moves-per-hour reference)",
    )
    p.add_argument(
        "--isolated",
        action="store_true",
        help="also work every variant with MPC cranes whose landings have no other cranes' "
        "transfers in their windows (the bound of what coordination can buy)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="operation.json", help="JSON out (the .md next to it)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the Monte-Carlo; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    from ship_model.errors import ConfigError
    from sim.closed_loop import CONTROLLERS
    from sim.serialize import json_safe

    if args.n < 1:
        parser.error(f"--n: {args.n} must be >= 1")
    if args.moves is not None and args.moves < 1:
        parser.error(f"--moves: {args.moves} must be >= 1")
    if args.controller not in CONTROLLERS:
        parser.error(f"--controller: {args.controller!r} is not one of {', '.join(CONTROLLERS)}")
    try:
        plan = _load(args.plan, args.moves)
    except ConfigError as exc:
        parser.error(f"--plan: {exc}")
    t0 = time.perf_counter()
    meta = run_metadata(["dask", "distributed"], seed=args.seed)
    variants = sample_variants(args.n, args.seed, len(plan.moves))
    results, info = execute(
        variants,
        plan_name=args.plan,
        n_moves=args.moves,
        controller=args.controller,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
        static=args.static,
        isolated=args.isolated,
    )
    payload: dict[str, Any] = {
        "benchmark": BENCHMARK,
        "metadata": {**note_commit_change(meta), "caps": _CAPS},
        "config": {
            "plan": plan.name,
            "moves": len(plan.moves),
            "cranes": [c.name for c in plan.cranes],
            "n": args.n,
            "seed": args.seed,
            "controller": args.controller,
            "modes": {
                **MODES,
                **({ISOLATED: False} if args.isolated else {}),
                **({STATIC: False} if args.static else {}),
            },
            "sampling": "see benchmarks/operation.py (module docstring, sample_variants)",
        },
        "executor": info,
        "variants": variants,
        "summary": summarize_runs(results),
        "runs": results,
        "wall_time_s": time.perf_counter() - t0,
    }
    write_json(args.out, json_safe(payload))
    text = format_report(payload)
    md = Path(args.out).with_suffix(".md")
    md.write_text(text + "\n")
    print(text)
    errors = [f"variant {r['variant']} {r['mode']}: {r['error']}" for r in results if "error" in r]
    for e in errors:
        print(f"failed: {e}", file=sys.stderr)
    print(f"\nwrote {args.out}, {md.name}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
