"""Solve time of the landing MPC on 2 cores: closed-loop runs and the same QP in peer tools.

``python -m benchmarks.solve_time [--horizons 10,20,50,100,200,400]
[--backends active_set,daqp,osqp] [--move-blocks 12] [--scenarios paper,swell,...]
[--out out/solve_time.json] [--quick]``

1. **Closed loop.** For every bundled scenario (or ``--scenarios``), backend and horizon ``N``
   (``[controller] backend, horizon_steps``; ``dt_s`` is the scenario's control period), one
   untimed warm-up run of ``--warmup-s`` seconds, then the timed run of at most
   ``--duration-s`` seconds, ended 2 s after the first contact (`sim.closed_loop.run`).
   ``active_set`` is `controller.qp_active_set.ActiveSetBackend` (DAQP's problem, our compiled
   solver; the default backend). Besides the controller's backends, ``--backends
   ...,daqp_blocked,active_set_blocked`` runs that backend with move blocking
   (``solver.daqp_move_blocks = --move-blocks``, at most ``N``): a smaller QP, not the same plan
   (controller/README.md §2). Per step: the wall time of the whole ``step()`` as the simulator
   measures it around the call (estimator, vector update, solve, checks), its thread CPU time
   (`time.thread_time`: without the preemption by the machine's other work, the measure of the
   1 ms deadline target), the controller's own ``Command.step_time_s`` and
   the QP solve alone (``Command.solve_time_s``), iterations, statuses. Statistics over the
   steps that solved a QP, **after the first step** (the first step initialises the estimator
   and solves cold; its time is reported apart), pooled over the scenarios and per scenario.
   Also per run: the construction (``make_controller``, ``build ms``) and the first step after
   it (the warm-up run's first step, ``first step after build us``); the first-step target
   takes the larger of that and the timed run's first step (after a `reset`). ``--no-prime``
   runs the controllers without the primer a `reset` steps (``solver.prime_on_reset``,
   controller/README.md §5, "The first step").
2. **The floor.** At every horizon and sample time of the closed-loop runs, in the same run:
   a bare 4-state linear landing MPC (roll oscillator and hoist; gap, speed and acceleration
   constraints only), condensed and solved by DAQP hot-started in a tight loop
   (`benchmarks.floor`). It is what any controller of this kind costs on this machine; the
   step-time targets are ratios to it (``step_median_over_floor``, ``step_p99_over_floor``),
   since on a shared machine only ratios taken in one run hold.
3. **The same QP.** At each ``--qp-horizons`` ``N`` the sequence of initial states ``x0`` of a
   closed-loop run (``--qp-scenario``, ``--record-backend``) is recorded from the controller's
   QP backend, and the controller's own `controller.LandingQP` (identical matrices and bounds)
   is solved for that sequence, in order, by our two backends and the peers of
   `benchmarks.peers` (naive OSQP, CasADi + qpOASES, CasADi Opti + IPOPT, do-mpc). Each solver:
   a warm-up over the first states, a reset, then the timed pass; the time is the wall time of
   the whole call from ``x0`` to the solution (vector update included), beside the solver's
   own time where it reports one. The slow peers (IPOPT, do-mpc) run only at
   ``--slow-peer-horizons`` and on at most ``--peer-steps`` states. The first planned input
   of each is compared with DAQP's (an exact active-set solution).

Threads are capped at 2 and the process pinned to 2 cores before numpy is imported
(`benchmarks.common.cap_threads`). Everything is measured on every run (no result is reused).
Output: the JSON (``--out``), and the tables on stdout and next to the JSON (``.md``).
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import gc  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.common import (  # noqa: E402
    run_metadata,
    scenarios_provenance,
    summarize,
    write_json,
)
from benchmarks.peers import PEERS, PeerUnavailableError, make_peer  # noqa: E402
from controller.interface import Command, Measurement, Phase, Status  # noqa: E402
from sim.closed_loop import make_controller, run  # noqa: E402
from sim.scenario import Scenario, list_scenarios, load_scenario  # noqa: E402
from sim.serialize import json_safe  # noqa: E402

__all__ = [
    "BENCHMARK",
    "CommandRecorder",
    "closed_loop_timing",
    "compare_on_same_qp",
    "main",
    "record_qp_sequence",
    "scenario_variant",
]

logger = logging.getLogger(__name__)

#: Name written into the JSON.
BENCHMARK = "solve_time"
_thread_time = time.thread_time
#: Peers that are too slow for every horizon and every state.
SLOW_PEERS: tuple[str, ...] = ("casadi_opti_ipopt", "do_mpc")
#: The closed-loop runs end this long after the first contact (the QP steps are over by then).
STOP_AFTER_CONTACT_S = 2.0
#: States solved (then the solver reset) before a peer's timed pass.
PEER_WARMUP_STEPS = 10


# ---------------------------------------------------------------------------- closed loop
class CommandRecorder:
    """A `HoistController` that passes through to ``inner`` and keeps every `Command`, with
    the thread CPU time of each ``step()`` (s, `time.thread_time`: the time this thread ran,
    without the time the machine's other work preempted it; the deadline target's measure)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.commands: list[Command] = []
        self.cpu_s: list[float] = []

    def reset(self) -> None:
        self.inner.reset()
        self.commands.clear()
        self.cpu_s.clear()

    def step(self, measurement: Measurement) -> Command:
        t0 = _thread_time()
        cmd = self.inner.step(measurement)
        self.cpu_s.append(_thread_time() - t0)
        self.commands.append(cmd)
        return cmd


def scenario_variant(
    scenario: Scenario,
    *,
    backend: str | None = None,
    horizon_steps: int | None = None,
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
) -> Scenario:
    """``scenario`` with the MPC's backend / horizon / extra ``[controller]`` keys and duration."""
    ctrl = dict(scenario.controller)
    if controller:
        for key, value in controller.items():
            if isinstance(value, dict):
                ctrl[key] = {**dict(ctrl.get(key, {})), **value}
            else:
                ctrl[key] = value
    if backend is not None:
        ctrl["backend"] = backend
    if horizon_steps is not None:
        ctrl["horizon_steps"] = int(horizon_steps)
    changes: dict[str, Any] = {"controller": ctrl}
    if duration_s is not None:
        changes["sim"] = dataclasses.replace(scenario.sim, duration_s=float(duration_s))
    return scenario.replace(**changes)


#: Closed-loop backend names beyond the controller's own: name -> the backend it runs.
BACKEND_VARIANTS: dict[str, str] = {"daqp_blocked": "daqp", "active_set_blocked": "active_set"}


def backend_run(name: str, horizon_steps: int, move_blocks: int) -> tuple[str, dict[str, Any]]:
    """The controller backend and extra ``[controller]`` keys of a closed-loop backend name.

    ``daqp_blocked`` and ``active_set_blocked``: that backend with
    ``solver.daqp_move_blocks = min(move_blocks, N)``.
    """
    if name in BACKEND_VARIANTS:
        blocks = {"solver": {"daqp_move_blocks": min(move_blocks, int(horizon_steps))}}
        return BACKEND_VARIANTS[name], blocks
    return name, {}


class _X0Recorder:
    """Proxy of a QP backend that keeps a copy of every ``x0`` it is asked to solve for.

    Only the QPs without the post-contact relaxation (``free_from`` None, the whole approach
    but its last second or two) are kept: the peers are set up with the QP's fixed bounds.
    """

    def __init__(self, backend: Any) -> None:
        self._inner = backend
        self.x0s: list[np.ndarray] = []
        self.relaxed = 0

    def solve(self, x0: np.ndarray, free_from: int | None = None) -> Any:
        if free_from is None:
            self.x0s.append(np.array(x0, dtype=float))
        else:
            self.relaxed += 1
        return self._inner.solve(x0, free_from)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def _stats_int(values: Sequence[int]) -> dict[str, float | int]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": int(a.max()),
    }


def _timing_from(res: Any, commands: Sequence[Command], cpu_s: Sequence[float]) -> dict[str, Any]:
    """Per-step samples of one run: wall (sim), thread CPU time (`CommandRecorder`),
    Command.step_time_s, solve, iterations."""
    tk = res.ticks
    n = len(commands)
    wall = np.asarray(tk["wall_time_s"], dtype=float)[:n]
    cpu = np.asarray(cpu_s, dtype=float)[:n]
    step = np.array([c.step_time_s for c in commands])
    solve = np.array([c.solve_time_s for c in commands])
    its = np.array([c.iterations for c in commands])
    qp_mask = (solve > 0.0) | (its > 0)
    return {
        "wall": wall,
        "cpu": cpu,
        "step": step,
        "solve": solve,
        "iterations": its,
        "qp": qp_mask,
    }


def _summarise_samples(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics over several runs' samples (each without its first step)."""
    wall = np.concatenate([s["wall"][1:][s["qp"][1:]] for s in samples])
    cpu = np.concatenate([s["cpu"][1:][s["qp"][1:]] for s in samples])
    step = np.concatenate([s["step"][1:][s["qp"][1:]] for s in samples])
    solve = np.concatenate([s["solve"][1:][s["qp"][1:]] for s in samples])
    its = np.concatenate([s["iterations"][1:][s["qp"][1:]] for s in samples])
    wall_all = np.concatenate([s["wall"][1:] for s in samples])
    return {
        "step_us": summarize(wall.tolist()),
        "step_cpu_us": summarize(cpu.tolist()),
        "controller_step_us": summarize(step.tolist()),
        "solve_us": summarize(solve.tolist()),
        "iterations": _stats_int(its.tolist()),
        "step_all_ticks_us": summarize(wall_all.tolist()),
        "first_step_us": [float(s["wall"][0] * 1e6) for s in samples if s["wall"].size],
        # the construction (`make_controller`) and the first step after it, one per run
        "build_ms": [float(s["build_s"] * 1e3) for s in samples if "build_s" in s],
        "first_step_after_build_us": [
            float(s["first_after_build_us"])
            for s in samples
            if math.isfinite(s.get("first_after_build_us", math.nan))
        ],
        "qp_steps": int(wall.size),
    }


def closed_loop_timing(
    scenario: Scenario,
    backend: str,
    horizon_steps: int,
    *,
    duration_s: float | None = None,
    warmup_s: float = 3.0,
    controller: dict[str, Any] | None = None,
    disable_gc: bool = False,
    freeze_gc: bool = False,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One timed closed-loop run of the MPC (after an untimed warm-up run).

    ``disable_gc`` switches Python's cyclic garbage collector off for the timed run (what a
    real-time deployment would do; reference counting still frees everything here).
    ``freeze_gc`` collects, then moves every object to the permanent generation
    (`gc.freeze`) before the timed run and back after it: the collector stays on, but its
    collections scan only what the run allocates (controller/README.md §5).

    Returns
    -------
    summary : dict
        JSON-ready: timing statistics (see `_summarise_samples`), status counts, landing metrics.
    samples : dict
        The raw per-step arrays (for pooling over scenarios).
    """
    sc = scenario_variant(
        scenario,
        backend=backend,
        horizon_steps=horizon_steps,
        duration_s=duration_s,
        controller=controller,
    )
    t_build = time.perf_counter()
    ctrl = make_controller("mpc", sc)
    build_s = time.perf_counter() - t_build
    cfg = getattr(ctrl, "config", None)
    rec = CommandRecorder(ctrl)
    first_after_build_us = math.nan  # the first step of a controller just built
    if warmup_s > 0.0:
        warm = scenario_variant(sc, duration_s=min(warmup_s, sc.sim.duration_s))
        warm_res = run(warm, rec, controller_name="mpc")
        warm_wall = _timing_from(warm_res, rec.commands, rec.cpu_s)["wall"]
        if warm_wall.size:
            first_after_build_us = float(warm_wall[0] * 1e6)
    gc_was_enabled = gc.isenabled()
    if disable_gc or freeze_gc:
        gc.collect()
    if freeze_gc:
        gc.freeze()
    if disable_gc:
        gc.disable()
    try:
        res = run(sc, rec, controller_name="mpc", stop_after_contact_s=STOP_AFTER_CONTACT_S)
    finally:
        if gc_was_enabled:
            gc.enable()
        if freeze_gc:
            gc.unfreeze()
    samples = _timing_from(res, rec.commands, rec.cpu_s)
    if warmup_s <= 0.0 and samples["wall"].size:
        first_after_build_us = float(samples["wall"][0] * 1e6)
    samples["build_s"] = build_s
    samples["first_after_build_us"] = first_after_build_us
    statuses: dict[str, int] = {}
    qp_statuses: dict[str, int] = {}
    for c, is_qp in zip(rec.commands, samples["qp"], strict=True):
        statuses[Status(c.status).name] = statuses.get(Status(c.status).name, 0) + 1
        if is_qp:
            qp_statuses[Status(c.status).name] = qp_statuses.get(Status(c.status).name, 0) + 1
    m = res.metrics
    summary = {
        "scenario": scenario.name,
        "backend": backend,
        "horizon_steps": int(horizon_steps),
        "dt_s": float(cfg.dt_s) if cfg is not None else sc.sim.control_period_s,
        "horizon_s": float(cfg.horizon_s) if cfg is not None else math.nan,
        "daqp_move_blocks": int(cfg.solver.daqp_move_blocks) if cfg is not None else 0,
        "prime_on_reset": bool(cfg.solver.prime_on_reset) if cfg is not None else False,
        "duration_s": sc.sim.duration_s,
        "gc_disabled": bool(disable_gc),
        "gc_frozen": bool(freeze_gc),
        "build_s": build_s,
        "ticks": len(rec.commands),
        **_summarise_samples([samples]),
        "status_counts": statuses,
        "qp_status_counts": qp_statuses,
        "approach_steps": int(sum(1 for c in rec.commands if c.phase == Phase.APPROACH)),
        "fallback_steps": int(sum(1 for c in rec.commands if c.fallback)),
        "landing": {
            "landed": m.landed,
            "touchdown_rel_velocity_m_s": m.touchdown_rel_velocity_m_s,
            "landing_time_s": m.landing_time_s,
            "landing_time_ratio": m.landing_time_ratio,
            "early_contact": m.early_contact,
            "dropped_load": m.dropped_load,
            "command_violations": m.command_violations,
        },
        "wall_time_s": res.wall_time_s,
    }
    return summary, samples


# ---------------------------------------------------------------------------- the same QP
def record_qp_sequence(
    scenario: Scenario,
    backend: str,
    horizon_steps: int,
    *,
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
) -> tuple[Any, Any, list[np.ndarray]]:
    """Run the MPC once (untimed) and record the ``x0`` of every QP it solved.

    Returns the controller's `LandingQP`, its `MPCConfig` and the list of ``x0`` (shape (7,)).
    """
    sc = scenario_variant(
        scenario,
        backend=backend,
        horizon_steps=horizon_steps,
        duration_s=duration_s,
        controller=controller,
    )
    ctrl = make_controller("mpc", sc)
    backend_obj = ctrl.backend
    proxy = _X0Recorder(backend_obj)
    ctrl.set_backend(proxy)  # the controller's public hook (LandingController.set_backend)
    run(sc, ctrl, controller_name="mpc", stop_after_contact_s=STOP_AFTER_CONTACT_S)
    ctrl.set_backend(backend_obj)
    return backend_obj.qp, ctrl.config, proxy.x0s


def _solve_sequence(peer: Any, x0s: Sequence[np.ndarray]) -> dict[str, Any]:
    for x0 in x0s[:PEER_WARMUP_STEPS]:
        peer.solve(x0)
    peer.reset()
    call, solver, du0, its, ok, status = [], [], [], [], [], {}
    for x0 in x0s:
        t0 = time.perf_counter()
        r = peer.solve(x0)
        t1 = time.perf_counter()
        call.append(t1 - t0)
        solver.append(r.solver_time_s)
        du0.append(r.du0_m_s)
        its.append(r.iterations)
        ok.append(r.ok)
        status[r.status] = status.get(r.status, 0) + 1
    return {
        "call_s": np.asarray(call),
        "solver_s": np.asarray(solver),
        "du0": np.asarray(du0),
        "iterations": its,
        "ok": np.asarray(ok),
        "status": status,
    }


def compare_on_same_qp(
    qp: Any,
    cfg: Any,
    x0s: Sequence[np.ndarray],
    peers: Sequence[str],
    *,
    slow_steps: int | None = None,
    include_slow: bool = True,
) -> dict[str, Any]:
    """Solve the QP for the sequence ``x0s`` with each peer; times, iterations, accuracy.

    ``ours_daqp`` is always run (it is the reference for the first input). Slow peers
    (`SLOW_PEERS`) run on the first ``slow_steps`` states only (or are skipped when
    ``include_slow`` is false); their ratios are against ours on the same states.
    """
    names = ["ours_daqp", *[p for p in peers if p != "ours_daqp"]]
    out: dict[str, Any] = {"horizon_steps": int(qp.N), "states": len(x0s), "solvers": {}}
    raw: dict[str, dict[str, Any]] = {}
    for name in names:
        slow = name in SLOW_PEERS
        if slow and not include_slow:
            out["solvers"][name] = {"available": True, "skipped": "not run at this horizon"}
            continue
        seq = list(x0s[:slow_steps]) if (slow and slow_steps) else list(x0s)
        t0 = time.perf_counter()
        try:
            peer = make_peer(name, qp, cfg)
        except PeerUnavailableError as exc:
            logger.warning("%s", exc)
            out["solvers"][name] = {"available": False, "error": str(exc)}
            continue
        setup_s = time.perf_counter() - t0
        try:
            r = _solve_sequence(peer, seq)
        except Exception as exc:  # a peer failing mid-run is reported, not fatal
            logger.warning("%s failed: %s", name, exc)
            out["solvers"][name] = {"available": True, "error": f"{type(exc).__name__}: {exc}"}
            continue
        raw[name] = r
        ref = raw["ours_daqp"]["du0"][: len(seq)]
        diff = np.abs(r["du0"] - ref)
        solver_t = r["solver_s"][np.isfinite(r["solver_s"])]
        out["solvers"][name] = {
            "available": True,
            "states": len(seq),
            "setup_s": setup_s,
            "call_us": summarize(r["call_s"].tolist()),
            "solver_own_us": summarize(solver_t.tolist()) if solver_t.size else {"n": 0},
            "iterations": _stats_int(r["iterations"]),
            "failures": int(np.sum(~r["ok"])),
            "status_counts": r["status"],
            "du0_abs_diff_vs_daqp_m_s": {
                "median": float(np.nanmedian(diff)) if np.any(np.isfinite(diff)) else None,
                "max": float(np.nanmax(diff)) if np.any(np.isfinite(diff)) else None,
            },
        }
    # ratios against ours on the same states
    for name, r in raw.items():
        n = len(r["call_s"])
        entry = out["solvers"][name]
        for ours in ("ours_daqp", "ours_osqp"):
            if ours not in raw:
                continue
            mine = raw[ours]["call_s"][:n]
            entry[f"ratio_median_vs_{ours}"] = float(np.median(r["call_s"]) / np.median(mine))
            entry[f"ratio_p99_vs_{ours}"] = float(
                np.percentile(r["call_s"], 99) / np.percentile(mine, 99)
            )
    return out


# ---------------------------------------------------------------------------- tables
def _f(v: Any, nd: int = 0) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _closed_loop_table(pooled: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| backend | N | horizon s | QP steps | step median us | step p99 us | step max us |"
        " step CPU median / p99 / max us |"
        " solve median us | solve p99 us | solve max us | iter median | iter p99 | iter max |"
        " first step us | build ms | first step after build us |"
        " floor step median / p99 us | step / floor (median, p99) | QP step statuses |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in pooled:
        s, v, it = p["step_us"], p["solve_us"], p["iterations"]
        c = p.get("step_cpu_us", {})
        fl = p.get("floor_step_us", {})
        first = max(p["first_step_us"]) if p["first_step_us"] else math.nan
        build = max(p.get("build_ms") or [math.nan])
        first_built = max(p.get("first_step_after_build_us") or [math.nan])
        lines.append(
            f"| {p['backend']} | {p['horizon_steps']} | {_f(p['horizon_s'], 2)} | {p['qp_steps']} |"
            f" {_f(s.get('median_us'))} | {_f(s.get('p99_us'))} | {_f(s.get('max_us'))} |"
            f" {_f(c.get('median_us'))} / {_f(c.get('p99_us'))} / {_f(c.get('max_us'))} |"
            f" {_f(v.get('median_us'))} | {_f(v.get('p99_us'))} | {_f(v.get('max_us'))} |"
            f" {_f(it.get('median'), 0)} | {_f(it.get('p99'), 0)} | {_f(it.get('max'))} |"
            f" {_f(first)} | {_f(build, 1)} | {_f(first_built)} |"
            f" {_f(fl.get('median_us'), 1)} / {_f(fl.get('p99_us'), 1)} |"
            f" {_f(p.get('step_median_over_floor'), 2)}, {_f(p.get('step_p99_over_floor'), 2)} |"
            f" {', '.join(f'{k} {v}' for k, v in p.get('qp_status_counts', {}).items())} |"
        )
    return lines


def _landing_table(runs: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| scenario | backend | N | touchdown v m/s | landing / optimal | early contact |"
        " slack steps | fallback steps | step median us | step p99 us |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        la = r["landing"]
        lines.append(
            f"| {r['scenario']} | {r['backend']} | {r['horizon_steps']} |"
            f" {_f(la['touchdown_rel_velocity_m_s'], 4)} | {_f(la['landing_time_ratio'], 3)} |"
            f" {'yes' if la['early_contact'] else 'no'} |"
            f" {r['status_counts'].get('CONSTRAINT_SLACK', 0)} | {r['fallback_steps']} |"
            f" {_f(r['step_us'].get('median_us'))} | {_f(r['step_us'].get('p99_us'))} |"
        )
    return lines


def _peer_table(cmp: dict[str, Any]) -> list[str]:
    lines = [
        f"Same QP, N = {cmp['horizon_steps']}, {cmp['states']} states from a closed-loop run"
        " (call = x0 to solution; ratio = peer / ours on the same states):",
        "",
        "| solver | states | median us | p99 us | max us | solver's own median us |"
        " iter median | max abs du0 - daqp m/s | median / ours_daqp | p99 / ours_daqp |"
        " median / ours_osqp | p99 / ours_osqp |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, e in cmp["solvers"].items():
        if not e.get("available", False) or "error" in e:
            why = e.get("error", "unavailable")
            lines.append(f"| {name} | - | {why} | | | | | | | | | |")
            continue
        if "skipped" in e:
            lines.append(f"| {name} | - | skipped ({e['skipped']}) | | | | | | | | | |")
            continue
        c, so = e["call_us"], e["solver_own_us"]
        lines.append(
            f"| {name} | {e['states']} | {_f(c['median_us'])} | {_f(c['p99_us'])} |"
            f" {_f(c['max_us'])} | {_f(so.get('median_us'))} |"
            f" {_f(e['iterations'].get('median'), 0)} |"
            f" {_f(e['du0_abs_diff_vs_daqp_m_s']['max'], 6)} |"
            + "".join(
                f" {_f(e.get(f'ratio_{q}_vs_{ours}'), 2)} |"
                for ours in ("ours_daqp", "ours_osqp")
                for q in ("median", "p99")
            )
        )
    return lines


def floor_runs(pooled: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The bare reference (`benchmarks.floor`) at each horizon and sample time of the closed-loop
    runs, in this run; each pooled entry gets its step's median and p99 over the floor's."""
    from benchmarks.floor import run_floor

    floors: dict[tuple[int, float], dict[str, Any]] = {}
    for p in pooled:
        key = (int(p["horizon_steps"]), float(p["dt_s"]))
        if key not in floors:
            print(f"floor: N={key[0]} dt={key[1]:g} s ...", file=sys.stderr, flush=True)
            floors[key] = run_floor(key[0], dt_s=key[1])
        f = floors[key]["step_time"]
        s = p["step_us"]
        p["floor_step_us"] = {"median_us": f["median_us"], "p99_us": f["p99_us"]}
        p["step_median_over_floor"] = s.get("median_us", math.nan) / f["median_us"]
        p["step_p99_over_floor"] = s.get("p99_us", math.nan) / f["p99_us"]
    return list(floors.values())


def targets(
    pooled: list[dict[str, Any]],
    comparisons: list[dict[str, Any]],
    floors: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """The solve-time targets (the limits below), evaluated on this run's numbers (None: not
    measured). The step-time targets are ratios to the bare reference of the same run
    (`floor_runs`): the machine is shared, only ratios taken in one run hold."""
    by = {(p["backend"], p["horizon_steps"]): p for p in pooled}
    out: list[dict[str, Any]] = []

    def add(name: str, value: float | None, limit: str, ok: bool | None) -> None:
        out.append({"target": name, "value": value, "limit": limit, "met": ok})

    # the controller's own backends: a variant (move blocking) solves a smaller QP, another plan
    n50 = [p for (b, n), p in by.items() if n == 50 and b not in BACKEND_VARIANTS]
    if n50:
        best = min(n50, key=lambda p: p["step_us"].get("median_us", math.inf))
        s = best["step_us"]
        r_med, r_p99 = best.get("step_median_over_floor"), best.get("step_p99_over_floor")
        add(
            f"N=50 fastest backend ({best['backend']}) step median / floor's",
            r_med,
            "<= 1.7",
            None if r_med is None else r_med <= 1.7,
        )
        add(
            f"N=50 fastest backend ({best['backend']}) step p99 / floor's",
            r_p99,
            "<= 2",
            None if r_p99 is None else r_p99 <= 2.0,
        )
        add(
            f"N=50 fastest backend ({best['backend']}) step max us (after the first)",
            s.get("max_us"),
            "<= 1000",
            s.get("max_us", math.inf) <= 1000.0,
        )
        cpu_max = best.get("step_cpu_us", {}).get("max_us")
        add(
            f"N=50 fastest backend ({best['backend']}) step max thread CPU us (after the first)",
            cpu_max,
            "<= 1000",
            None if cpu_max is None else cpu_max <= 1000.0,
        )
        # the first step after a reset and the first after construction, the larger
        firsts = list(best.get("first_step_us") or []) + list(
            best.get("first_step_after_build_us") or []
        )
        first = max(firsts) if firsts else None
        r_first = None if first is None else first / s.get("median_us", math.nan)
        add(
            f"N=50 fastest backend ({best['backend']}) first step / median",
            r_first,
            "<= 2",
            None if r_first is None else r_first <= 2.0,
        )
    for variant in BACKEND_VARIANTS:
        v50 = by.get((variant, 50))
        if v50:
            add(
                f"N=50 {variant} step median us (report: a smaller QP, not the same plan)",
                v50["step_us"].get("median_us"),
                "(report)",
                None,
            )
    # the cost of a long horizon, per backend (the target is on the one controller/README.md
    # recommends for long horizons: a move-blocked backend)
    for (b, n), p200 in sorted(by.items()):
        p50 = by.get((b, 50))
        if n == 200 and p50 and b != "osqp":
            r = p200["step_us"]["median_us"] / p50["step_us"]["median_us"]
            add(f"{b} step median N=200 / N=50", r, "<= 4.5", r <= 4.5)
    o50 = by.get(("osqp", 50))
    if o50:
        r_med, r_p99 = o50.get("step_median_over_floor"), o50.get("step_p99_over_floor")
        add("N=50 osqp step median / floor's", r_med, "<= 8", None if r_med is None else r_med <= 8)
        add("N=50 osqp step p99 / floor's", r_p99, "<= 10", None if r_p99 is None else r_p99 <= 10)
    o200 = by.get(("osqp", 200))
    if o50 and o200:
        r = o200["step_us"]["median_us"] / o50["step_us"]["median_us"]
        add("osqp step median N=200 / N=50", r, "<= 4.5", r <= 4.5)
    cmp50 = next((c for c in comparisons if c["horizon_steps"] == 50), None)
    if cmp50:
        sv = cmp50["solvers"]

        def ratio(peer: str, key: str) -> float | None:
            e = sv.get(peer, {})
            return e.get(key) if e.get("available") and "error" not in e else None

        r = ratio("osqp_default", "ratio_p99_vs_ours_osqp")
        add(
            "same QP N=50: naive OSQP p99 / ours_osqp p99",
            r,
            ">= 4",
            None if r is None else r >= 4.0,
        )

        # against the fastest of our backends on this QP (the smallest median call)
        def call(name: str, key: str) -> float | None:
            e = sv.get(name, {})
            if not e.get("available") or "error" in e or not e.get("call_us"):
                return None
            v = e["call_us"].get(key)
            return None if v is None else float(v)

        ours = [n for n in ("ours_daqp", "ours_osqp", "ours_active_set") if call(n, "median_us")]
        best_ours = min(ours, key=lambda n: call(n, "median_us") or math.inf, default="ours_daqp")

        def over_best(peer: str, key: str) -> float | None:
            a, b = call(peer, key), call(best_ours, key)
            return None if a is None or not b else a / b

        r = over_best("do_mpc", "median_us")
        add(
            f"same QP N=50: do-mpc median / {best_ours} median",
            r,
            ">= 1500",
            None if r is None else r >= 1500.0,
        )
        r = over_best("casadi_qpoases", "p99_us")
        add(
            f"same QP N=50: qpOASES p99 / {best_ours} p99",
            r,
            ">= 30",
            None if r is None else r >= 30.0,
        )
    # where the condensed backend stops paying off
    ns = sorted({n for (_, n) in by})
    cross = None
    for n in ns:
        d, o = by.get(("daqp", n)), by.get(("osqp", n))
        if d and o and d["step_us"].get("median_us", 0) > o["step_us"].get("median_us", 0):
            cross = n
            break
    if any(b == "daqp" for (b, _) in by) and any(b == "osqp" for (b, _) in by):
        add("smallest N where daqp's median step exceeds osqp's", cross, "(report)", None)
    return out


def _targets_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| target | value | limit | met |", "|---|---|---|---|"]
    for r in rows:
        v = r["value"]
        vs = _f(v, 2) if isinstance(v, float) else ("-" if v is None else str(v))
        met = "-" if r["met"] is None else ("yes" if r["met"] else "NO")
        lines.append(f"| {r['target']} | {vs} | {r['limit']} | {met} |")
    return lines


def format_report(payload: dict[str, Any]) -> str:
    """The markdown tables of a result payload."""
    meta = payload["metadata"]
    lines = [
        f"# Solve time ({meta.get('cpu')}, affinity {meta.get('affinity')}, "
        f"threads {meta.get('thread_env', {}).get('OMP_NUM_THREADS')}, commit "
        f"{meta.get('git_commit')})",
        "",
        "## Closed loop, pooled over scenarios "
        f"({', '.join(payload['config']['scenarios'])}); QP steps after the first step",
        "",
        *_closed_loop_table(payload["closed_loop"]["pooled"]),
        "",
        "## Closed loop per scenario",
        "",
        *_landing_table(payload["closed_loop"]["runs"]),
        "",
    ]
    for cmp in payload["same_qp"]:
        lines += ["## " + f"Same QP at N = {cmp['horizon_steps']}", "", *_peer_table(cmp), ""]
    lines += ["## Targets", "", *_targets_table(payload["targets"]), ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (``python -m benchmarks.solve_time --help``)."""
    from controller.config import BACKENDS, DEFAULT_BACKEND, HORIZON_STEPS_RANGE
    from ship_model.ranges import interval
    from sim.cli import BENCH_EXIT_CODES, HelpFormatter, int_in, int_list, name_list, ranged

    lo, hi = HORIZON_STEPS_RANGE
    names = list_scenarios()
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.solve_time",
        description=__doc__.split("\n\n")[0].replace("``", "")
        + " Writes the JSON to --out and the Markdown tables next to it (.md), relative to "
        "the current folder; the tables also go to stdout.",
        formatter_class=HelpFormatter,
        epilog=BENCH_EXIT_CODES,
    )
    p.add_argument(
        "--horizons",
        metavar="N,...",
        type=int_list(lo, hi, unit="steps"),
        default=None,
        help=f"closed-loop horizons N, comma-separated, each in [{lo}, {hi}] "
        "(default: 10,20,50,100,200,400; --quick: 10,50)",
    )
    p.add_argument(
        "--backends",
        metavar="NAME,...",
        type=name_list((*BACKENDS, *BACKEND_VARIANTS), what="backend"),
        default=["active_set", "daqp", "osqp"],
        help="closed-loop backends, comma-separated: active_set (the default backend: the "
        "compiled dual active-set solver on DAQP's problem), daqp, osqp, and daqp_blocked and "
        "active_set_blocked (that backend with solver.daqp_move_blocks = --move-blocks)",
    )
    p.add_argument(
        "--move-blocks", type=int_in(2, hi), default=12, help="blocks of the *_blocked runs"
    )
    p.add_argument(
        "--scenarios",
        metavar="NAME,...",
        type=name_list(names, what="bundled scenario"),
        default=None,
        help=f"bundled scenarios, comma-separated (default: all: {','.join(names)}; --quick: "
        "paper)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/solve_time.json"),
        help="JSON output file, relative to the current folder (its folder is created); the "
        "tables go next to it as .md",
    )
    p.add_argument("--quick", action="store_true", help="paper only, N 10 and 50, short runs")
    p.add_argument(
        "--duration-s",
        type=ranged(interval("(0, 3600]"), "s"),
        default=None,
        help="closed-loop run length, s (default: 40; --quick: 22)",
    )
    p.add_argument(
        "--warmup-s",
        type=ranged(interval("[0, 3600]"), "s"),
        default=3.0,
        help="untimed warm-up run length, s",
    )
    p.add_argument(
        "--qp-scenario",
        default="paper",
        choices=names,
        help="bundled scenario whose closed loop gives the same-QP states x0",
    )
    p.add_argument(
        "--qp-horizons",
        metavar="N,...",
        type=int_list(lo, hi, unit="steps"),
        default=None,
        help="horizons N of the same-QP comparison, comma-separated (default: 50,200; --quick: 50)",
    )
    p.add_argument(
        "--slow-peer-horizons",
        metavar="N,...",
        type=int_list(lo, hi, unit="steps"),
        default=[50],
        help="same-QP horizons at which the slow peers (IPOPT, do-mpc) also run",
    )
    p.add_argument(
        "--record-backend",
        default=DEFAULT_BACKEND,
        choices=BACKENDS,
        help="backend of the closed-loop run that records the same-QP states",
    )
    p.add_argument(
        "--peers",
        metavar="NAME,...",
        type=name_list(list(PEERS), what="peer solver"),
        default=list(PEERS),
        help="peer solvers of the same-QP comparison, comma-separated",
    )
    p.add_argument(
        "--peer-steps",
        type=int_in(1),
        default=None,
        help="states for the slow peers (default: all; --quick: 20)",
    )
    p.add_argument(
        "--disable-gc", action="store_true", help="cyclic GC off during the timed closed-loop runs"
    )
    p.add_argument(
        "--freeze-gc",
        action="store_true",
        help="gc.collect() and gc.freeze() before each timed closed-loop run (the GC stays on)",
    )
    p.add_argument(
        "--no-prime",
        action="store_true",
        help="solver.prime_on_reset = false in the closed-loop runs (no primer stepped at reset)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit code."""
    from sim.cli import check_output_path
    from sim.progress import progress

    parser = build_parser()
    args = parser.parse_args(argv)
    check_output_path(args.out, "--out", make_parents=True)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    caps = cap_threads(2, 2)
    quick = args.quick
    horizons = args.horizons or ([10, 50] if quick else [10, 20, 50, 100, 200, 400])
    scen_names = args.scenarios or (["paper"] if quick else list_scenarios())
    duration = args.duration_s or (22.0 if quick else 40.0)
    qp_horizons = args.qp_horizons or ([50] if quick else [50, 200])
    peer_steps = args.peer_steps or (20 if quick else None)
    t_start = time.perf_counter()

    scenarios = {name: load_scenario(name) for name in scen_names}
    runs: list[dict[str, Any]] = []
    pooled: list[dict[str, Any]] = []
    n_runs = len(args.backends) * len(horizons) * len(scenarios)
    bar_cm = progress(total=n_runs + len(qp_horizons), desc="solve_time", unit="run")
    bar = bar_cm.__enter__()
    for backend in args.backends:
        for n in horizons:
            samples = []
            first: dict[str, Any] | None = None
            for name, sc in scenarios.items():
                bar.set_postfix_str(f"closed loop {backend} N={n} {name}")
                logger.info("closed loop: %s N=%d %s", backend, n, name)
                real, extra = backend_run(backend, n, args.move_blocks)
                if args.no_prime:
                    solver = {**extra.get("solver", {}), "prime_on_reset": False}
                    extra = {**extra, "solver": solver}
                summary, smp = closed_loop_timing(
                    sc,
                    real,
                    n,
                    duration_s=duration,
                    warmup_s=args.warmup_s,
                    controller=extra,
                    disable_gc=args.disable_gc,
                    freeze_gc=args.freeze_gc,
                )
                summary["backend"] = backend
                runs.append(summary)
                samples.append(smp)
                first = first or summary
                bar.update(1)
            if first is None:  # no scenario selected
                continue
            pooled.append(
                {
                    "backend": backend,
                    "horizon_steps": n,
                    "dt_s": first["dt_s"],
                    "horizon_s": first["horizon_s"],
                    "scenarios": list(scenarios),
                    **_summarise_samples(samples),
                    "qp_status_counts": _sum_counts(
                        r["qp_status_counts"] for r in runs[-len(scenarios) :]
                    ),
                    "status_counts": _sum_counts(
                        r["status_counts"] for r in runs[-len(scenarios) :]
                    ),
                }
            )

    floors = floor_runs(pooled)
    comparisons: list[dict[str, Any]] = []
    qp_sc = load_scenario(args.qp_scenario)
    for n in qp_horizons:
        bar.set_postfix_str(f"same QP N={n}")
        logger.info("same QP: recording x0 at N=%d", n)
        qp, cfg, x0s = record_qp_sequence(qp_sc, args.record_backend, n, duration_s=duration)
        logger.info("same QP: %d states, solving with peers", len(x0s))
        cmp = compare_on_same_qp(
            qp,
            cfg,
            x0s,
            args.peers,
            slow_steps=peer_steps,
            include_slow=n in args.slow_peer_horizons,
        )
        cmp["scenario"] = qp_sc.name
        cmp["record_backend"] = args.record_backend
        comparisons.append(cmp)
        bar.update(1)
    bar_cm.__exit__(None, None, None)

    payload: dict[str, Any] = {
        "benchmark": BENCHMARK,
        "metadata": {
            **run_metadata(["do-mpc", "threadpoolctl"], **scenarios_provenance(scen_names, args)),
            "caps": caps,
        },
        "config": {
            "horizons": horizons,
            "backends": args.backends,
            "move_blocks": args.move_blocks if "daqp_blocked" in args.backends else None,
            "scenarios": list(scenarios),
            "duration_s": duration,
            "warmup_s": args.warmup_s,
            "qp_scenario": args.qp_scenario,
            "qp_horizons": qp_horizons,
            "slow_peer_horizons": args.slow_peer_horizons,
            "record_backend": args.record_backend,
            "peers": args.peers,
            "peer_steps": peer_steps,
            "quick": quick,
            "disable_gc": args.disable_gc,
            "freeze_gc": args.freeze_gc,
            "prime_on_reset": not args.no_prime,
            "controller_config": _controller_config(qp_sc),
            "statistics": "QP steps after the first step; step = wall time around step()",
        },
        "closed_loop": {"runs": runs, "pooled": pooled, "floor": floors},
        "same_qp": comparisons,
        "targets": targets(pooled, comparisons, floors),
        "wall_time_s": time.perf_counter() - t_start,
    }
    payload = json_safe(payload)
    write_json(args.out, payload)
    text = format_report(payload)
    md = Path(args.out).with_suffix(".md")
    md.write_text(text + "\n")
    print(text)
    print(f"\nwrote {args.out} and {md}", file=sys.stderr)
    return 0


def _sum_counts(counts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + int(v)
    return out


def _controller_config(sc: Scenario) -> dict[str, Any] | None:
    """The MPC configuration the scenario builds (weights etc., for the metadata)."""
    try:
        ctrl = make_controller("mpc", sc)
    except Exception:  # pragma: no cover - reported as missing
        return None
    cfg = getattr(ctrl, "config", None)
    return cfg.to_dict() if cfg is not None and hasattr(cfg, "to_dict") else None


if __name__ == "__main__":
    from sim.cli import run_guarded

    sys.exit(run_guarded(main, prog="python -m benchmarks.solve_time"))
