"""Where one controller step spends its time: the pipeline's stages, timed one by one.

The MPC lands each bundled scenario in the closed loop (after an untimed warm-up run, as
`benchmarks.solve_time` does) with a timer around each stage of `LandingController._step`
(see controller/README.md):

=============  ==============================================================================
stage          what is timed
=============  ==============================================================================
check          `MeasurementCheck.check` (fields -> checked floats and flags)
monitors       `_monitor` (frozen laser, drive tracking and lag identification)
observer       `_observe` (the Kalman filter, and the laser-drift monitor beside it)
supervisor     `_supervise` (phase transitions and what they start)
planner        `Planner.solve` without the backend: x0, relaxations, output maps, touchdown
vectors        the backend's `solve` (or `solve_plan`, which forms the plan's outputs too)
               without the solver: the QP's vectors from x0, the result
solve          the solver alone (`QPResult.solve_time_s`; the active-set backend's is its one
               compiled call: the vectors, the solve and the outputs)
command        `_command`: the guard, the status, the plan arrays, the `Command`
wiring         the rest of the step: the clock, the requests, the phase's command target
step           the whole step: wall time around ``step()`` (as in `benchmarks.solve_time`)
=============  ==============================================================================

Each stage's median and p99 (µs) are over the steps that solved a QP (the steps the step-time
targets are about), pooled over the scenarios; ``step_all`` is the whole step over every tick.

With ``--scanner on`` the scenarios fit their deck scanner (``[deck_scanner] enabled = true``);
``--scanner both`` lands each scenario laser-only and then with the scanner, one row each, and
prints the ratio of their step medians. Three parts of ``observer`` are timed besides (not
subtracted from it; `SCAN_PARTS`, the table's last columns): ``scan_fit``
(`DeckScanFusion.readings`: the profile's learning and each scan's fit and readings),
``scan_fuse`` (`ScanBiasMonitor.update` and the observer's `apply_scan`) and ``drift``
(`GapDriftMonitor.update`: the laser-free reference filter with its scan updates, and the
laser's check against it), each median and p99 over the same steps as the stages (zero where a
part did not run).

The timers cost a little each (two ``perf_counter`` calls and a Python call, ~0.2 µs); they are
counted in ``step``, so ``step`` here is a little above `benchmarks.solve_time`'s figure.

Usage::

    python -m benchmarks.step_profile [--horizons 50,100] [--backends active_set,daqp,osqp]
        [--scenarios paper,swell] [--scanner off|on|both] [--out out/step_profile.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import (
    cap_threads,
    run_metadata,
    scenarios_provenance,
    summarize,
    write_json,
)

__all__ = ["SCAN_PARTS", "STAGES", "StageTimer", "main", "profile_scenario", "with_scanner"]

#: The stages reported, in the order of a step.
STAGES: tuple[str, ...] = (
    "check",
    "monitors",
    "observer",
    "supervisor",
    "planner",
    "vectors",
    "solve",
    "command",
    "wiring",
    "step",
)
#: Parts of ``observer`` timed besides (the deck scanner's work), not in `STAGES`' sum.
SCAN_PARTS: tuple[str, ...] = ("scan_fit", "scan_fuse", "drift")
#: Closed-loop run length (s) and the untimed warm-up run's (s).
DURATION_S = 40.0
WARMUP_S = 3.0
_pc = time.perf_counter


class StageTimer:
    """Timers around the stages of one `LandingController` (instance attributes shadow its
    methods; the controller's own code is unchanged). `step` times one step and returns the
    stage times of that step (s)."""

    def __init__(self, controller: Any) -> None:
        self._ctl = controller
        self._t: dict[str, float] = dict.fromkeys(STAGES + SCAN_PARTS, 0.0)
        self._solve_s = 0.0
        for name, method in (
            ("monitors", "_monitor"),
            ("observer", "_observe"),
            ("supervisor", "_supervise"),
            ("command", "_command"),
        ):
            setattr(controller, method, self._timed(name, getattr(controller, method)))
        check = controller.measurement_check
        check.check = self._timed("check", check.check)
        planner = controller.planner
        planner.solve = self._timed("planner", planner.solve)
        scan = controller.observer.scan
        scan.readings = self._timed("scan_fit", scan.readings)
        for part, obj, method in (
            ("scan_fuse", controller.scan_bias, "update"),
            ("scan_fuse", controller.observer, "apply_scan"),
            ("drift", controller.gap_drift, "update"),
        ):
            setattr(obj, method, self._timed(part, getattr(obj, method)))
        self._wrap_backend()

    def _timed(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        t = self._t

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = _pc()
            try:
                return fn(*args, **kwargs)
            finally:
                t[name] += _pc() - t0

        return timed

    def _wrap_backend(self) -> None:
        backend = self._ctl.planner.backend
        solve = backend.solve
        t = self._t

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = _pc()
            res = solve(*args, **kwargs)
            t["vectors"] += _pc() - t0
            self._solve_s += res.solve_time_s
            return res

        backend.solve = timed
        solve_plan = getattr(backend, "solve_plan", None)
        if solve_plan is None:
            return

        def timed_plan(*args: Any, **kwargs: Any) -> Any:
            t0 = _pc()
            planned = solve_plan(*args, **kwargs)
            t["vectors"] += _pc() - t0
            self._solve_s += planned.result.solve_time_s
            return planned

        backend.solve_plan = timed_plan

    def step(self, measurement: Any) -> tuple[Any, dict[str, float]]:
        """One controller step; its command and the exclusive time of each stage (s)."""
        t = self._t
        for k in t:
            t[k] = 0.0
        self._solve_s = 0.0
        t0 = _pc()
        cmd = self._ctl.step(measurement)
        wall = _pc() - t0
        out = dict(t)
        out["solve"] = self._solve_s
        out["vectors"] = t["vectors"] - self._solve_s
        out["planner"] = t["planner"] - t["vectors"]
        out["step"] = wall
        out["wiring"] = (
            wall
            - sum(out[k] for k in ("check", "monitors", "observer", "supervisor", "planner"))
            - t["vectors"]
            - out["command"]
        )
        return cmd, out


class _Profiled:
    """A `HoistController` that steps through a `StageTimer` and keeps the stage times."""

    def __init__(self, controller: Any) -> None:
        self._ctl = controller
        self.timer = StageTimer(controller)
        self.rows: list[dict[str, float]] = []
        self.solved: list[bool] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctl, name)

    def reset(self) -> None:
        self._ctl.reset()
        self.rows.clear()
        self.solved.clear()

    def step(self, measurement: Any) -> Any:
        cmd, row = self.timer.step(measurement)
        self.rows.append(row)
        self.solved.append(cmd.iterations > 0 and row["solve"] > 0.0)
        return cmd


def with_scanner(scenario: Any) -> Any:
    """``scenario`` with its deck scanner fitted (``[deck_scanner] enabled = true``)."""
    return scenario.replace(deck_scanner=dataclasses.replace(scenario.deck_scanner, enabled=True))


def profile_scenario(
    scenario: Any,
    backend: str,
    horizon_steps: int,
    *,
    duration_s: float = DURATION_S,
    scanner: bool = False,
) -> tuple[list[dict[str, float]], list[bool]]:
    """The stage times (s) of every step of one closed-loop landing, and which steps solved
    (with ``scanner``, the scenario's deck scanner fitted)."""
    from benchmarks.solve_time import STOP_AFTER_CONTACT_S, scenario_variant
    from sim.closed_loop import make_controller, run

    sc = scenario_variant(
        scenario, backend=backend, horizon_steps=horizon_steps, duration_s=duration_s
    )
    if scanner:
        sc = with_scanner(sc)
    ctl = _Profiled(make_controller("mpc", sc))
    run(scenario_variant(sc, duration_s=min(WARMUP_S, sc.sim.duration_s)), ctl)  # warm-up
    run(sc, ctl, controller_name="mpc", stop_after_contact_s=STOP_AFTER_CONTACT_S)
    return list(ctl.rows), list(ctl.solved)


def stage_table(rows: Sequence[dict[str, float]], solved: Sequence[bool]) -> dict[str, Any]:
    """Median, p99 and max (µs) of each stage and of each of `SCAN_PARTS` over the solved
    steps, and of the whole step over every step (``step_all``)."""
    mask = np.asarray(solved, dtype=bool)
    out: dict[str, Any] = {}
    for k in STAGES + SCAN_PARTS:
        v = np.array([r[k] for r in rows])
        out[k] = summarize(v[mask][1:].tolist())  # (the first solved step is the cold one)
    out["step_all"] = summarize([r["step"] for r in rows])
    return out


def _markdown(results: list[dict[str, Any]]) -> str:
    cols = STAGES + SCAN_PARTS
    lines = [
        "| backend | N | scanner | " + " | ".join(cols) + " |",
        "|---|---|---|" + "---|" * len(cols),
    ]
    for r in results:
        cells = [
            f"{r['stages'][k]['median_us']:.1f} / {r['stages'][k]['p99_us']:.1f}" for k in cols
        ]
        lines.append(
            f"| {r['backend']} | {r['horizon_steps']} | {'on' if r['scanner'] else 'off'} | "
            + " | ".join(cells)
            + " |"
        )
    text = (
        "Per-stage time, median / p99 µs over the QP steps (pooled over the scenarios; "
        + ", ".join(SCAN_PARTS)
        + ": parts of observer)\n\n"
        + "\n".join(lines)
        + "\n"
    )
    ratios = scanner_ratios(results)
    if ratios:
        text += "\nStep median with the scanner / laser-only: " + ", ".join(
            f"{b} N={n} {x:.3f}" for (b, n), x in ratios.items()
        )
        text += "\n"
    return text


def scanner_ratios(results: Sequence[dict[str, Any]]) -> dict[tuple[str, int], float]:
    """Per (backend, N) with both rows: the step median with the scanner over laser-only's."""
    med = {
        (r["backend"], r["horizon_steps"], r["scanner"]): r["stages"]["step"]["median_us"]
        for r in results
    }
    return {
        (b, n): med[(b, n, True)] / med[(b, n, False)]
        for (b, n, s) in med
        if s and (b, n, False) in med
    }


def main(argv: Sequence[str] | None = None) -> int:
    from controller.config import BACKENDS, HORIZON_STEPS_RANGE
    from ship_model.ranges import interval
    from sim.cli import (
        BENCH_EXIT_CODES,
        HelpFormatter,
        check_output_path,
        int_list,
        name_list,
        ranged,
    )
    from sim.scenario import list_scenarios, load_scenario

    lo, hi = HORIZON_STEPS_RANGE
    bundled = list_scenarios()
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.step_profile",
        description=__doc__.splitlines()[0].replace("``", "")
        + " Writes the JSON to --out and the table next to it (.md), relative to the current "
        "folder.",
        formatter_class=HelpFormatter,
        epilog=BENCH_EXIT_CODES,
    )
    p.add_argument(
        "--horizons",
        type=int_list(lo, hi, unit="steps"),
        default=[50, 100],
        metavar="N,...",
        help=f"horizons N, comma-separated, each in [{lo}, {hi}]",
    )
    p.add_argument(
        "--backends",
        type=name_list(BACKENDS, what="backend"),
        default=["active_set", "daqp", "osqp"],
        metavar="NAME,...",
        help="QP backends, comma-separated: active_set (the default backend), daqp and/or osqp",
    )
    p.add_argument(
        "--scenarios",
        type=name_list(bundled, what="bundled scenario"),
        default=None,
        metavar="NAME,...",
        help=f"bundled scenarios, comma-separated (default: all: {','.join(bundled)})",
    )
    p.add_argument(
        "--scanner",
        choices=("off", "on", "both"),
        default="off",
        help="fit the scenarios' deck scanner: off, on, or both (each scenario laser-only, "
        "then with the scanner; the step medians' ratio printed)",
    )
    p.add_argument(
        "--duration-s",
        type=ranged(interval("(0, 3600]"), "s"),
        default=DURATION_S,
        help="closed-loop run length, s",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/step_profile.json"),
        help="JSON output file (its folder is created); the table goes next to it as .md",
    )
    args = p.parse_args(argv)
    check_output_path(args.out, "--out", make_parents=True)
    caps = cap_threads(2, 2)

    names = args.scenarios or bundled
    scenarios = [load_scenario(n) for n in names]
    results = []
    scanner_modes = {"off": (False,), "on": (True,), "both": (False, True)}[args.scanner]
    for backend in args.backends:
        for n in args.horizons:
            pooled: dict[bool, tuple[list[dict[str, float]], list[bool]]] = {
                mode: ([], []) for mode in scanner_modes
            }
            for sc in scenarios:
                for mode in scanner_modes:  # (interleaved: the same load on both)
                    print(
                        f"profile: {backend} N={n} {sc.name} scanner={'on' if mode else 'off'}",
                        file=sys.stderr,
                        flush=True,
                    )
                    r, s = profile_scenario(
                        sc, backend, n, duration_s=args.duration_s, scanner=mode
                    )
                    pooled[mode][0].extend(r)
                    pooled[mode][1].extend(s)
            for mode, (rows, solved) in pooled.items():
                results.append(
                    {
                        "backend": backend,
                        "horizon_steps": n,
                        "scanner": mode,
                        "scenarios": names,
                        "qp_steps": int(sum(solved)),
                        "stages": stage_table(rows, solved),
                    }
                )
    text = _markdown(results)
    print(text)
    payload = {
        "benchmark": "step_profile",
        "schema": 1,
        **run_metadata(**scenarios_provenance(names, args)),
        "thread_caps": caps,
        "duration_s": args.duration_s,
        "stages": list(STAGES),
        "scan_parts": list(SCAN_PARTS),
        "scanner": args.scanner,
        "results": results,
        "scanner_step_median_ratio": [
            {"backend": b, "horizon_steps": n, "ratio": x}
            for (b, n), x in scanner_ratios(results).items()
        ],
    }
    write_json(args.out, payload)
    args.out.with_suffix(".md").write_text(text)
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    from sim.cli import run_guarded

    raise SystemExit(run_guarded(main, prog="python -m benchmarks.step_profile"))
