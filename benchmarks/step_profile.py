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
vectors        the backend's `solve` without the solver: the QP's vectors from x0, the result
solve          the solver alone (`QPResult.solve_time_s`)
command        `_command`: the guard, the status, the plan arrays, the `Command`
wiring         the rest of the step: the clock, the requests, the phase's command target
step           the whole step: wall time around ``step()`` (as in `benchmarks.solve_time`)
=============  ==============================================================================

Each stage's median and p99 (µs) are over the steps that solved a QP (the steps the step-time
targets are about), pooled over the scenarios; ``step_all`` is the whole step over every tick.
The timers cost a little each (two ``perf_counter`` calls and a Python call, ~0.2 µs); they are
counted in ``step``, so ``step`` here is a little above `benchmarks.solve_time`'s figure.

Usage::

    python -m benchmarks.step_profile [--horizons 50,100] [--backends daqp,osqp,active_set]
        [--scenarios paper,swell] [--out out/step_profile.json]
"""

from __future__ import annotations

import argparse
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

__all__ = ["STAGES", "StageTimer", "main", "profile_scenario"]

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
        self._t: dict[str, float] = dict.fromkeys(STAGES, 0.0)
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


def profile_scenario(
    scenario: Any, backend: str, horizon_steps: int, *, duration_s: float = DURATION_S
) -> tuple[list[dict[str, float]], list[bool]]:
    """The stage times (s) of every step of one closed-loop landing, and which steps solved."""
    from benchmarks.solve_time import STOP_AFTER_CONTACT_S, scenario_variant
    from sim.closed_loop import make_controller, run

    sc = scenario_variant(
        scenario, backend=backend, horizon_steps=horizon_steps, duration_s=duration_s
    )
    ctl = _Profiled(make_controller("mpc", sc))
    run(scenario_variant(sc, duration_s=min(WARMUP_S, sc.sim.duration_s)), ctl)  # warm-up
    run(sc, ctl, controller_name="mpc", stop_after_contact_s=STOP_AFTER_CONTACT_S)
    return list(ctl.rows), list(ctl.solved)


def stage_table(rows: Sequence[dict[str, float]], solved: Sequence[bool]) -> dict[str, Any]:
    """Median, p99 and max (µs) of each stage over the solved steps, and of the whole step over
    every step (``step_all``)."""
    mask = np.asarray(solved, dtype=bool)
    out: dict[str, Any] = {}
    for k in STAGES:
        v = np.array([r[k] for r in rows])
        out[k] = summarize(v[mask][1:].tolist())  # (the first solved step is the cold one)
    out["step_all"] = summarize([r["step"] for r in rows])
    return out


def _markdown(results: list[dict[str, Any]]) -> str:
    lines = [
        "| backend | N | " + " | ".join(STAGES) + " |",
        "|---|---|" + "---|" * len(STAGES),
    ]
    for r in results:
        cells = [
            f"{r['stages'][k]['median_us']:.1f} / {r['stages'][k]['p99_us']:.1f}" for k in STAGES
        ]
        lines.append(f"| {r['backend']} | {r['horizon_steps']} | " + " | ".join(cells) + " |")
    return (
        "Per-stage time, median / p99 µs over the QP steps (pooled over the scenarios)\n\n"
        + "\n".join(lines)
        + "\n"
    )


def main(argv: Sequence[str] | None = None) -> int:
    from controller.config import HORIZON_STEPS_RANGE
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
        type=name_list(("daqp", "osqp", "active_set"), what="backend"),
        default=["daqp", "osqp"],
        metavar="NAME,...",
        help="QP backends, comma-separated: daqp, osqp and/or active_set",
    )
    p.add_argument(
        "--scenarios",
        type=name_list(bundled, what="bundled scenario"),
        default=None,
        metavar="NAME,...",
        help=f"bundled scenarios, comma-separated (default: all: {','.join(bundled)})",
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
    for backend in args.backends:
        for n in args.horizons:
            rows: list[dict[str, float]] = []
            solved: list[bool] = []
            for sc in scenarios:
                print(f"profile: {backend} N={n} {sc.name} ...", file=sys.stderr, flush=True)
                r, s = profile_scenario(sc, backend, n, duration_s=args.duration_s)
                rows += r
                solved += s
            results.append(
                {
                    "backend": backend,
                    "horizon_steps": n,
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
        "results": results,
    }
    write_json(args.out, payload)
    args.out.with_suffix(".md").write_text(text)
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    from sim.cli import run_guarded

    raise SystemExit(run_guarded(main, prog="python -m benchmarks.step_profile"))
