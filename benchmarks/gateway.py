"""Gateway timing: PLC cycle time and jitter, and the latency from the PLC's write to its read of
the command, with one controller behind the OPC UA gateway on loopback.

``python -m benchmarks.gateway [--out gateway.json] [--controller mpc|static|reactive]
[--scenario paper] [--server process|thread] [--duration S] [--paced-cycles N] [--period S]``

Three runs of the same scenario, seed and controller:

1. **in process**: `sim.closed_loop.run` (the reference metrics);
2. **lock-step**: the same landing with every step through the gateway (`gateway.plc`), as fast
   as the handshake goes: end-to-end latency (Write issued -> Read answered), the Write round
   trip (the gateway steps inside it), the cycle time (latency plus the plant's integration),
   and the landing metrics beside the in-process ones (they must be identical);
3. **paced**: the PLC cycles on the wall clock at ``--period`` (default: the control period) for
   ``--paced-cycles`` cycles, like a PLC task: cycle time, jitter (start of cycle k minus its
   schedule ``t0 + k*period``) and latency under a realistic load.

The gateway runs in a separate process by default (``gateway.cli serve``, its own interpreter
and GIL, as in deployment); ``--server thread`` runs it in this process. The first
``--warmup`` cycles of each run are left out of the statistics. Threads are capped at 2 and the
process (and its server child) pinned to 2 cores.
"""

from __future__ import annotations

from benchmarks.common import cap_threads, run_metadata, summarize, write_json

_CAPS = cap_threads(2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import logging  # noqa: E402
import os  # noqa: E402
import queue  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

logger = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[1]


def _start_server_process(
    controller: str, scenario: str, timeout_s: float, run_for_s: float
) -> tuple[subprocess.Popen[str], str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_ROOT), env.get("PYTHONPATH")) if p)
    cmd = [
        sys.executable,
        "-m",
        "gateway.cli",
        "serve",
        "--controller",
        controller,
        "--scenario",
        scenario,
        "--endpoint",
        "opc.tcp://127.0.0.1:0",
        "--watchdog-timeout",
        f"{timeout_s:g}",
        "--run-for",
        f"{run_for_s:g}",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=_ROOT
    )
    lines: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        for text in proc.stdout or ():
            lines.put(text)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + 120.0
    line = ""
    while "listening on" not in line:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            proc.wait(timeout=30)
            raise RuntimeError("gateway server did not start (run gateway.cli serve by hand)")
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            continue
    _SERVER_LINES[proc.pid] = lines
    return proc, line.split("listening on ", 1)[1].split()[0]


_SERVER_LINES: dict[int, queue.Queue[str]] = {}


def _stop_server_process(proc: subprocess.Popen[str]) -> str:
    proc.terminate()  # our own child, by its handle
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=30)
    lines = _SERVER_LINES.pop(proc.pid, None)
    last = ""
    deadline = time.monotonic() + 5.0
    while lines is not None and time.monotonic() < deadline:
        try:
            last = lines.get(timeout=0.5).strip() or last
        except queue.Empty:
            break
    return last


def _lockstep_stats(timing: Any, warmup: int) -> dict[str, Any]:
    ok = np.isfinite(timing.latency_s)
    idx = np.arange(timing.latency_s.size) >= warmup
    sel = ok & idx
    cycle = np.diff(timing.cycle_start_s)[warmup:]
    return {
        "cycles": int(timing.latency_s.size),
        "failures": int(timing.failures),
        "reads_per_cycle_max": int(timing.reads.max()) if timing.reads.size else 0,
        "latency": summarize(timing.latency_s[sel].tolist()),
        "transport": summarize((timing.latency_s - timing.step_s)[sel].tolist()),
        "controller_step_server": summarize(timing.step_s[sel].tolist()),
        "write_round_trip": summarize(timing.write_s[sel].tolist()),
        "cycle_time": summarize(cycle.tolist()),
    }


def _paced_stats(timing: Any, period_s: float, warmup: int) -> dict[str, Any]:
    t = timing.cycle_start_s
    k = np.arange(t.size)
    late = t - (t[0] + k * period_s)
    cycle = np.diff(t)
    sel = np.isfinite(timing.latency_s) & (k >= warmup)
    return {
        "cycles": int(t.size),
        "failures": int(timing.failures),
        "period_s": period_s,
        "cycle_time": summarize(cycle[warmup:].tolist()),
        "cycle_time_std_us": float(np.std(cycle[warmup:]) * 1e6) if cycle.size > warmup else None,
        "jitter_abs": summarize(np.abs(late[warmup:]).tolist()),
        "overruns": int(np.sum(cycle[warmup:] > 1.5 * period_s)),
        "latency": summarize(timing.latency_s[sel].tolist()),
        "transport": summarize((timing.latency_s - timing.step_s)[sel].tolist()),
        "controller_step_server": summarize(timing.step_s[sel].tolist()),
    }


def _metrics(result: Any) -> dict[str, Any]:
    d = result.metrics.to_dict()
    return {k: d[k] for k in d}


def _compare(r0: Any, r1: Any) -> dict[str, Any]:
    u0, u1 = r0.ticks["hoist_speed_ref_m_s"], r1.ticks["hoist_speed_ref_m_s"]
    n = min(u0.size, u1.size)
    series_equal = all(
        np.array_equal(r0.series[k], r1.series[k], equal_nan=True) for k in r0.series
    )
    return {
        "ticks": [int(u0.size), int(u1.size)],
        "max_abs_speed_ref_diff_m_s": float(np.max(np.abs(u0[:n] - u1[:n]))) if n else None,
        "statuses_equal": bool(np.array_equal(r0.ticks["status"], r1.ticks["status"])),
        "series_bit_identical": bool(series_equal),
    }


def _fmt(s: dict[str, Any], key: str) -> str:
    v = s.get(key)
    return f"{v:9.0f}" if isinstance(v, float) else f"{'n/a':>9}"


def _val(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gateway", description=__doc__)
    ap.add_argument("--out", help="write the results as JSON")
    ap.add_argument("--controller", default="mpc", help="mpc, static or reactive")
    ap.add_argument("--scenario", default="paper", help="bundled scenario name or TOML")
    ap.add_argument("--server", choices=("process", "thread"), default="process")
    ap.add_argument("--duration", type=float, help="lock-step landing length, s (sim time)")
    ap.add_argument("--paced-cycles", type=int, default=400, help="cycles of the paced run")
    ap.add_argument("--period", type=float, help="paced period, s (default: control period)")
    ap.add_argument("--warmup", type=int, default=20, help="cycles left out of the statistics")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("asyncua").setLevel(logging.ERROR)

    from gateway.plc import RemoteController
    from gateway.server import GatewayConfig, GatewayThread
    from sim.closed_loop import make_controller, run
    from sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=args.duration))
    period = float(args.period or sc.sim.control_period_s)
    n_paced = max(int(args.paced_cycles), args.warmup + 2)
    paced_sc = sc.replace(
        sim=dataclasses.replace(sc.sim, duration_s=n_paced * sc.sim.control_period_s)
    )
    name = args.controller
    watchdog_s = 5.0

    load0 = list(os.getloadavg())
    print(f"in-process landing: {sc.name} / {name} ...", flush=True)
    t0 = time.perf_counter()
    r_in = run(sc, make_controller(name, sc), controller_name=name)
    wall_in = time.perf_counter() - t0

    bound_s = 3.0 * wall_in + 2.0 * n_paced * period + 300.0  # the server stops by itself
    proc = None
    thread = None
    if args.server == "process":
        proc, endpoint = _start_server_process(name, args.scenario, watchdog_s, bound_s)
    else:
        cfg = GatewayConfig.from_task(
            sc.task(),
            endpoint="opc.tcp://127.0.0.1:0",
            controller_name=name,
            scenario_name=sc.name,
            watchdog_timeout_s=watchdog_s,
        )
        thread = GatewayThread(make_controller(name, sc), cfg).start()
        endpoint = thread.endpoint
    server_summary = ""
    try:
        print(f"lock-step landing through {endpoint} ({args.server}) ...", flush=True)
        with RemoteController(endpoint, response_timeout_s=30.0) as plc:
            t0 = time.perf_counter()
            r_ua = run(sc, plc, controller_name=f"{name} via OPC UA")
            wall_ua = time.perf_counter() - t0
            lock = _lockstep_stats(plc.timing, args.warmup)
        print(f"paced run: {n_paced} cycles at {period * 1e3:.1f} ms ...", flush=True)
        with RemoteController(endpoint, period_s=period, response_timeout_s=30.0) as plc:
            r_paced = run(paced_sc, plc, controller_name=f"{name} via OPC UA, paced")
            paced = _paced_stats(plc.timing, period, args.warmup)
    finally:
        if proc is not None:
            server_summary = _stop_server_process(proc)
        if thread is not None:
            thread.stop()

    step_in = r_in.ticks["step_time_s"][args.warmup :]
    payload = {
        "benchmark": "gateway",
        "meta": {
            **run_metadata(["asyncua"]),
            "caps": _CAPS,
            "loadavg_start_end": [load0, list(os.getloadavg())],
        },
        "config": {
            "scenario": sc.name,
            "controller": name,
            "server": args.server,
            "endpoint": endpoint,
            "control_period_s": sc.sim.control_period_s,
            "duration_s": sc.sim.duration_s,
            "paced_period_s": period,
            "paced_cycles": n_paced,
            "warmup_cycles": args.warmup,
            "watchdog_timeout_s": watchdog_s,
            "handshake": "lock-step: one Write (measurements, sequence last), step inside it, "
            "one Read of the command",
        },
        "lockstep": {**lock, "wall_time_s": wall_ua},
        "paced": {**paced, "landed": bool(r_paced.metrics.landed)},
        "in_process": {
            "wall_time_s": wall_in,
            "controller_step": summarize(step_in.tolist()),
        },
        "metrics": {"in_process": _metrics(r_in), "opcua": _metrics(r_ua)},
        "comparison": _compare(r_in, r_ua),
        "server_summary": server_summary,
    }

    print()
    print(
        f"Gateway timing: {sc.name} / {name}, server in a {args.server}, loopback "
        f"(load average {load0[0]:.2f} -> {os.getloadavg()[0]:.2f})"
    )
    print(f"{'':34}{'p50 us':>9} {'p99 us':>9} {'max us':>9}   n")
    rows = [
        ("lock-step latency (write->read)", lock["latency"]),
        ("  of which controller step", lock["controller_step_server"]),
        ("  transport (latency - step)", lock["transport"]),
        ("lock-step write round trip", lock["write_round_trip"]),
        ("lock-step cycle time", lock["cycle_time"]),
        (f"paced cycle time ({period * 1e3:.0f} ms)", paced["cycle_time"]),
        ("paced |jitter| vs schedule", paced["jitter_abs"]),
        ("paced latency (write->read)", paced["latency"]),
        ("  of which controller step", paced["controller_step_server"]),
        ("  transport (latency - step)", paced["transport"]),
    ]
    for label, s in rows:
        print(
            f"  {label:<32}{_fmt(s, 'median_us')} {_fmt(s, 'p99_us')} {_fmt(s, 'max_us')}"
            f"   {s.get('n', 0)}"
        )
    m0, m1 = payload["metrics"]["in_process"], payload["metrics"]["opcua"]
    print()
    print(f"  {'landing metric':<32}{'in process':>14} {'through OPC UA':>15}")
    for key in (
        "landed",
        "touchdown_rel_velocity_m_s",
        "landing_time_s",
        "min_gap_m",
        "peak_contact_force_n",
        "transfer_time_s",
        "residual_roll_deg",
        "command_violations",
        "fallback_steps",
    ):
        print(f"  {key:<32}{_val(m0.get(key)):>14} {_val(m1.get(key)):>15}")
    c = payload["comparison"]
    print(
        f"  series bit-identical: {c['series_bit_identical']}, statuses equal: "
        f"{c['statuses_equal']}, max |du| = {c['max_abs_speed_ref_diff_m_s']}"
    )
    print(
        f"  failures: lock-step {lock['failures']}, paced {paced['failures']}; "
        f"paced overruns (> 1.5 period): {paced['overruns']}; {server_summary}"
    )
    if args.out:
        write_json(args.out, payload)
        print(f"  written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
