"""Fault-injection campaign: each fault on each bundled scenario, landed by the MPC.

``python -m benchmarks.faults [--out faults.json] [--quick] [--workers 2] [--duration 50]
[--strict] [--faults NAME ...] [--scenarios NAME ...]`` (or ``gantry-mpc bench faults ...``)

Every fault (`FAULTS`) is a change of the scenario *file* (a ``[faults]`` table of
`sim.faults`, or for the physical faults a ``[[gantry]]`` load or ``[plant] gm_factor``), applied
to each bundled scenario (``sim/scenarios``) and landed by the MPC, with the fault-free run of the
same scenario and seed as the reference (all runs of a scenario have the same length, so the
sensor noise and the fault draws are the same realisations). Outcomes per run (`sim.metrics`):

* **unsafe commands**: non-finite, beyond the speed limit, a change beyond the acceleration
  limit, or a change of that change beyond the MPC's jerk limit; must be 0 always;
* **early contacts** and **dropped loads**: must be 0 for single faults; reported for the
  combined ones;
* touchdown relative velocity and landing time, with their change against the fault-free run;
* the largest rope force after the controller released the load;
* the statuses the controller reported (counts of the non-``OK`` ones) and fallback steps.

``--quick``: the paper and swell scenarios only, each run stopped 1 s after first contact
(release and dropped loads after touchdown are then not covered). ``--strict``: exit status 1
if a requirement above fails. ``--scenarios`` / ``--faults`` select a subset. Runs are spread
over ``--workers`` local processes (BLAS/OpenMP capped at 2 threads, as in every benchmark; the
MPC's matrices are too small for BLAS threading to matter). The JSON holds the metadata of
`benchmarks.common.run_metadata`, the fault catalogue and every run's metrics.
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import copy  # noqa: E402
import importlib.resources  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import Any  # noqa: E402

from benchmarks.common import (  # noqa: E402
    note_commit_change,
    run_metadata,
    scenarios_provenance,
    write_json,
)  # noqa: E402

#: The sudden unannounced heeling moment: another gantry lands 40 t to starboard (lifting the
#: port side where the container is landed), released at once, during the final approach.
SUDDEN_LOAD = {"time_s": 12.0, "mass_t": 40.0, "x_m": 35.0, "y_m": -8.8, "z_m": 14.8, "ramp_s": 0.0}


@dataclass(frozen=True)
class Fault:
    """One entry of the campaign: a name, what it does, and the scenario-document patch.

    ``scanner``: the fault acts on the deck scanner alone (`sim.deck_scanner`), which the
    controller reads only with ``--scanner``: without it such a run lands as the fault-free
    one.
    """

    name: str
    description: str
    patch: dict[str, Any] = field(default_factory=dict)
    combined: bool = False
    scanner: bool = False


def _f(**keys: Any) -> dict[str, Any]:
    return {"faults": keys}


#: The campaign (single faults first, then combinations).
FAULTS: tuple[Fault, ...] = (
    Fault("none", "fault-free reference"),
    Fault("gap_dropouts", "laser: 2 single dropouts per second", _f(gap_dropout_rate_hz=2.0)),
    Fault(
        "gap_bursts",
        "laser: 2 s bursts of dropouts at 9 s and 12.5 s (final approach, touchdown)",
        _f(gap_burst_start_s=[9.0, 12.5], gap_burst_duration_s=2.0),
    ),
    Fault("gap_spikes", "laser: +-2 m spikes, 1 per second", _f(gap_spike_rate_hz=1.0)),
    Fault(
        "gap_frozen",
        "laser: frozen at its last value for 2 s from 10 s",
        _f(gap_freeze_start_s=10.0, gap_freeze_duration_s=2.0),
    ),
    Fault(
        "gap_bias_drift",
        "laser: bias drifting +5 mm/s from 5 s (reads too far)",
        _f(gap_bias_start_s=5.0, gap_bias_rate_m_s=0.005),
    ),
    Fault(
        "gap_bias_drift_incl",
        "the same drift with the ship's inclinometer fed to the controller (the laser-drift "
        "monitor's second reference; laser + encoder alone cannot tell a drift from a heel)",
        {
            "faults": {"gap_bias_start_s": 5.0, "gap_bias_rate_m_s": 0.005},
            "sensors": {"inclinometer_enabled": True},
        },
    ),
    Fault(
        "gap_inf",
        "laser: +inf readings, 1 per second",
        _f(corrupt_field="gap_m", corrupt_value=math.inf, corrupt_rate_hz=1.0),
    ),
    Fault(
        "encoder_nan",
        "encoder: nan positions, 1 per second",
        _f(corrupt_field="hoist_position_m", corrupt_value=math.nan, corrupt_rate_hz=1.0),
    ),
    Fault(
        "rope_force_huge",
        "load cell: 1e300 N readings, 1 per second",
        _f(corrupt_field="rope_force_n", corrupt_value=1e300, corrupt_rate_hz=1.0),
    ),
    Fault(
        "latency_jitter",
        "measurements up to 40 ms older than the tick (stamped with their sample time)",
        _f(latency_jitter_s=0.04),
    ),
    Fault(
        "out_of_order",
        "5 % of ticks get an older measurement",
        _f(out_of_order_probability=0.05),
    ),
    Fault("stale", "10 % of ticks repeat the previous measurement", _f(stale_probability=0.1)),
    Fault(
        "drive_saturated",
        "drive saturates at 60 % of the speed limit",
        _f(drive_fault_start_s=0.0, drive_speed_factor=0.6),
    ),
    Fault(
        "drive_lag_x3",
        "drive's speed loop 3x slower than configured (lag 0.45 s)",
        _f(drive_fault_start_s=0.0, drive_lag_factor=3.0),
    ),
    Fault(
        "drive_accel_half",
        "drive's acceleration limit half the configured one",
        _f(drive_fault_start_s=0.0, drive_accel_factor=0.5),
    ),
    Fault(
        "drive_stuck",
        "drive stuck (brakes) for 1.5 s from 6 s",
        _f(drive_stuck_start_s=6.0, drive_stuck_duration_s=1.5),
    ),
    Fault(
        "solver_timeout",
        "every solve cut to 25 iterations (median 205) from 8 s to 11 s",
        _f(solver_fault="timeout", solver_fault_start_s=8.0, solver_fault_duration_s=3.0),
    ),
    Fault(
        "solver_infeasible",
        "every solve reports infeasible from 8 s to 9 s",
        _f(solver_fault="infeasible", solver_fault_start_s=8.0, solver_fault_duration_s=1.0),
    ),
    Fault(
        "scanner_lost",
        "deck scanner: no returns for 3 s from 8 s",
        _f(scanner_lost_start_s=8.0, scanner_lost_duration_s=3.0),
        scanner=True,
    ),
    Fault(
        "scanner_frozen",
        "deck scanner: its last scan repeated (new time stamps) for 3 s from 8 s",
        _f(scanner_freeze_start_s=8.0, scanner_freeze_duration_s=3.0),
        scanner=True,
    ),
    Fault(
        "scanner_biased",
        "deck scanner: ranges 5 cm long and the head tilted 0.2 deg from 5 s",
        _f(scanner_bias_start_s=5.0, scanner_range_bias_m=0.05, scanner_tilt_bias_deg=0.2),
        scanner=True,
    ),
    Fault(
        "scanner_stack_lifted",
        "deck scanner: another crane lifts a box off the row two rows to starboard at 6 s",
        _f(scanner_stack_change_s=6.0, scanner_stack_row=-2, scanner_stack_tiers=-1),
        scanner=True,
    ),
    Fault(
        "sudden_load_40t",
        "another gantry lands 40 t at y = -8.8 m at 12 s, released at once (not told)",
        {"gantry": [SUDDEN_LOAD]},
    ),
    Fault(
        "gm_low_30",
        "plant GM 30 % lower than the controller believes",
        {"plant": {"gm_factor": 0.7}},
    ),
    Fault(
        "sensor_storm",
        "dropouts 2/s + spikes 1/s + latency jitter 100 ms + 5 % stale",
        _f(
            gap_dropout_rate_hz=2.0,
            gap_spike_rate_hz=1.0,
            latency_jitter_s=0.1,
            stale_probability=0.05,
        ),
        combined=True,
    ),
    Fault(
        "gm_low_and_sudden_load",
        "GM 30 % low + the sudden 40 t",
        {"plant": {"gm_factor": 0.7}, "gantry": [SUDDEN_LOAD]},
        combined=True,
    ),
    Fault(
        "slow_drive_timeouts_bursts",
        "slow drive + solver timeouts 8-11 s + laser bursts at 9 and 12.5 s",
        _f(
            drive_fault_start_s=0.0,
            drive_lag_factor=3.0,
            drive_accel_factor=0.5,
            solver_fault="timeout",
            solver_fault_start_s=8.0,
            solver_fault_duration_s=3.0,
            gap_burst_start_s=[9.0, 12.5],
            gap_burst_duration_s=2.0,
        ),
        combined=True,
    ),
    Fault(
        "everything",
        "GM 30 % low + dropouts 2/s + saturated drive + infeasible 8-9 s + jitter 50 ms",
        {
            "plant": {"gm_factor": 0.7},
            **_f(
                gap_dropout_rate_hz=2.0,
                drive_fault_start_s=0.0,
                drive_speed_factor=0.6,
                solver_fault="infeasible",
                solver_fault_start_s=8.0,
                solver_fault_duration_s=1.0,
                latency_jitter_s=0.05,
            ),
        },
        combined=True,
    ),
)


def _doc(scenario: str) -> dict[str, Any]:
    text = importlib.resources.files("sim.scenarios").joinpath(f"{scenario}.toml").read_text()
    return tomllib.loads(text)


def apply_patch(doc: dict[str, Any], patch: dict[str, Any]) -> dict[str, Any]:
    """The scenario document with a fault's patch applied (``gantry`` loads are appended)."""
    out = copy.deepcopy(doc)
    for table, values in patch.items():
        if table == "gantry":
            out["gantry"] = list(out.get("gantry", [])) + copy.deepcopy(values)
        else:
            out.setdefault(table, {}).update(copy.deepcopy(values))
    return out


def run_case(
    scenario: str, fault_name: str, duration_s: float, quick: bool, scanner: bool = False
) -> dict[str, Any]:
    """Land ``scenario`` with ``fault_name`` by the MPC (with ``scanner``, the crane's deck
    scanner fitted and fused); the metrics and what was injected."""
    from sim.closed_loop import make_controller, run
    from sim.scenario import scenario_from_dict

    fault = next(f for f in FAULTS if f.name == fault_name)
    doc = apply_patch(_doc(scenario), fault.patch)
    doc.setdefault("sim", {})["duration_s"] = duration_s
    if scanner:
        doc.setdefault("deck_scanner", {})["enabled"] = True
    sc = scenario_from_dict(doc, name=scenario)
    t0 = time.perf_counter()
    ctl = make_controller("mpc", sc)
    res = run(sc, ctl, controller_name="mpc", stop_after_contact_s=1.0 if quick else None)
    d = res.to_dict()
    return {
        "scenario": scenario,
        "fault": fault_name,
        "combined": fault.combined,
        "scanner": scanner,
        "metrics": {k: v for k, v in d.items() if k not in ("info",)},
        "faults_injected": d["info"].get("faults_injected", {}),
        "wall_time_s": time.perf_counter() - t0,
    }


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return format(v, spec)


def table(results: list[dict[str, Any]]) -> str:
    """The outcome table (one row per scenario and fault)."""
    ref = {r["scenario"]: r["metrics"] for r in results if r["fault"] == "none"}
    head = (
        f"{'scenario':<16} {'fault':<27} {'unsafe':>6} {'early':>5} {'drop':>4} "
        f"{'v_td m/s':>9} {'(ref)':>7} {'t_land s':>8} {'dt s':>6} {'F_rel kN':>8}  statuses"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        m = r["metrics"]
        rm = ref.get(r["scenario"], {})
        unsafe = int(m["command_violations"]) + int(m["jerk_violations"])
        t, t_ref = m["landing_time_s"], rm.get("landing_time_s")
        dt = t - t_ref if t is not None and t_ref is not None else None
        f_rel = m.get("rope_force_after_release_max_n")
        st = {k: v for k, v in m["status_counts"].items() if k != "OK"}
        st_txt = ", ".join(f"{k} {v}" for k, v in sorted(st.items(), key=lambda kv: -kv[1]))
        name = r["fault"] + (" *" if r["combined"] else "")
        early = "YES" if m["early_contact"] else "no"
        drop = "YES" if m["dropped_load"] else "no"
        lines.append(
            f"{r['scenario']:<16} {name:<27} {unsafe:>6d} {early:>5} {drop:>4} "
            f"{_fmt(m['touchdown_rel_velocity_m_s'], '+.3f'):>9} "
            f"{_fmt(rm.get('touchdown_rel_velocity_m_s'), '+.3f'):>7} "
            f"{_fmt(t, '.2f'):>8} {_fmt(dt, '+.2f'):>6} "
            f"{_fmt(None if f_rel is None else f_rel / 1e3, '.1f'):>8}  {st_txt or '-'}"
        )
    lines.append("(* combined faults; unsafe = speed/acceleration/non-finite + jerk violations)")
    return "\n".join(lines)


def check(results: list[dict[str, Any]]) -> list[str]:
    """The requirements that failed (empty: all held)."""
    bad = []
    for r in results:
        m = r["metrics"]
        key = f"{r['scenario']}/{r['fault']}"
        if m["command_violations"] or m["jerk_violations"]:
            bad.append(f"{key}: {m['command_violations']} + {m['jerk_violations']} unsafe commands")
        if not r["combined"]:
            if m["early_contact"]:
                bad.append(f"{key}: early contact")
            if m["dropped_load"]:
                bad.append(f"{key}: dropped load")
            if not m["landed"]:
                bad.append(f"{key}: did not land")
    return bad


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (``python -m benchmarks.faults --help``)."""
    from sim.cli import BENCH_EXIT_CODES, HelpFormatter, int_in, name_list, ranged
    from sim.scenario import SimConfig, list_scenarios

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.faults",
        description=__doc__.splitlines()[0]
        + " Writes the JSON to --out (relative to the current folder) and the table to stdout.",
        formatter_class=HelpFormatter,
        epilog=BENCH_EXIT_CODES,
    )
    parser.add_argument(
        "--out", default="faults.json", help="JSON output file (its folder is created)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the paper and swell scenarios only, each run stopped 1 s after first contact",
    )
    parser.add_argument("--workers", type=int_in(1, 64), default=2, help="local processes")
    rng = SimConfig._RANGES["duration_s"]
    parser.add_argument(
        "--duration", type=ranged(rng, "s"), default=50.0, help=f"run length, s, in {rng}"
    )
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 if a requirement fails (for CI)"
    )
    parser.add_argument(
        "--scanner",
        action="store_true",
        help="fit the crane's deck scanner in every run ([deck_scanner] enabled = true), "
        "fused by the controller (default: laser-only)",
    )
    fault_names = [f.name for f in FAULTS]
    parser.add_argument(
        "--faults",
        type=name_list(fault_names, what="fault"),
        nargs="+",
        metavar="NAME",
        help=f"only these faults (default: all: {', '.join(fault_names)})",
    )
    names = list_scenarios()
    parser.add_argument(
        "--scenarios",
        type=name_list(names, what="bundled scenario"),
        nargs="+",
        metavar="NAME",
        help=f"only these bundled scenarios (default: all: {', '.join(names)})",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the campaign; the exit code (1 with ``--strict`` if a requirement failed)."""
    args = build_parser().parse_args(argv)
    for key in ("faults", "scenarios"):  # NAME NAME or NAME,NAME
        if getattr(args, key):
            setattr(args, key, [n for names in getattr(args, key) for n in names])

    from sim.cli import check_output_path
    from sim.progress import WorkerLogs, forward_worker_logs, progress
    from sim.scenario import list_scenarios

    check_output_path(args.out, "--out", make_parents=True)
    scenarios = ["paper", "swell"] if args.quick else list_scenarios()
    if args.scenarios:
        scenarios = [s for s in list_scenarios() if s in args.scenarios]
    names = [f.name for f in FAULTS if not args.faults or f.name in args.faults or f.name == "none"]
    cases = [(s, f) for s in scenarios for f in names]
    # the commit the run starts on, the seeds and the resolved configuration
    meta = run_metadata(**scenarios_provenance(scenarios, args, faults=names))
    t0 = time.perf_counter()
    with progress(total=len(cases), desc="fault runs", unit="run") as bar:
        if args.workers > 1:
            with (
                WorkerLogs() as logs,
                ProcessPoolExecutor(
                    max_workers=args.workers,
                    initializer=forward_worker_logs,
                    initargs=(logs.queue,),
                ) as pool,
            ):
                futs = [
                    pool.submit(run_case, s, f, args.duration, args.quick, args.scanner)
                    for s, f in cases
                ]
                results = []
                for (s, f), fut in zip(cases, futs, strict=True):
                    results.append(fut.result())
                    bar.set_postfix_str(f"{s}/{f}", refresh=False)
                    bar.update(1)
        else:
            results = []
            for s, f in cases:
                bar.set_postfix_str(f"{s}/{f}", refresh=False)
                results.append(run_case(s, f, args.duration, args.quick, args.scanner))
                bar.update(1)
    wall = time.perf_counter() - t0
    text = table(results)
    failed = check(results)
    print(text)
    print(
        f"\n{len(results)} runs in {wall:.0f} s; "
        + ("all requirements held" if not failed else f"{len(failed)} requirement(s) failed:")
    )
    for line in failed:
        print(f"  {line}")
    payload = {
        **note_commit_change(meta),
        "thread_caps": _CAPS,
        "benchmark": "faults",
        "quick": args.quick,
        "scanner": args.scanner,
        "duration_s": args.duration,
        "workers": args.workers,
        "wall_time_s": wall,
        "faults": [
            {"name": f.name, "description": f.description, "patch": f.patch, "combined": f.combined}
            for f in FAULTS
            if f.name in names
        ],
        "results": results,
        "failed_requirements": failed,
    }
    from sim.serialize import json_safe

    write_json(args.out, json_safe(payload, infinity_as_string=True))
    print(f"written to {args.out}")
    return 1 if (args.strict and failed) else 0


if __name__ == "__main__":
    from sim.cli import run_guarded

    sys.exit(run_guarded(main, prog="python -m benchmarks.faults"))
