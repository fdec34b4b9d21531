"""Gateway timing: PLC cycle time and jitter, and the latency from the PLC's write to its read of
the command, with one controller behind the OPC UA gateway on loopback.

``python -m benchmarks.gateway [--out gateway.json] [--controller mpc|static|reactive]
[--scenario paper] [--server process|thread] [--gc-policy landing|python] [--duration S]
[--paced-cycles N] [--period S]``

Three runs of the same scenario, seed and controller:

1. **in process**: `sim.closed_loop.run` (the reference metrics);
2. **lock-step**: the same landing with every step through the gateway (`gateway.plc`), as fast
   as the handshake goes: end-to-end latency (Write issued -> Read answered), the Write round
   trip (the gateway steps inside it), the cycle time (latency plus the plant's integration),
   the controller's step time as the gateway reports it (``Command.step_time_s``: the deadline
   per ``--gc-policy``), the landing metrics beside the in-process ones (they must be
   identical), and, for a server process, its resident memory before the landing and its peak
   after it (``VmRSS``, ``VmHWM`` of ``/proc/PID/status``; Linux) with the objects the
   landing's closing ``gc.collect()`` found unreachable (``Diagnostics.gc_unreachable``);
3. **paced**: the PLC cycles on the wall clock at ``--period`` (default: the control period) for
   ``--paced-cycles`` cycles, like a PLC task: cycle time, jitter (start of cycle k minus its
   schedule ``t0 + k*period``) and latency under a realistic load;
4. **security**: one server process per mode of ``--security-modes`` (``none`` and OPC UA
   policies; default none, Basic256Sha256 Sign and SignAndEncrypt, Aes128Sha256RsaOaep and
   Aes256Sha256RsaPss SignAndEncrypt), with the reactive controller (steps of ~10 us, so the
   latency is the transport's) and a PKI made in a temporary directory (the server's
   certificate generated on first run, the PLC's certificate in its trust list, a password
   user). One PLC client per server; ``--security-cycles`` rounds, each one lock-step cycle on
   every server in turn (the order rotated every round), so that all modes see the same
   machine load: latency median / p99 per mode and the paired difference from ``none``
   (median and quartiles), the cost of the encryption.

The gateway runs in a separate process by default (``gateway.cli serve``, its own interpreter
and GIL, as in deployment), with ``--gc-policy`` (`GatewayConfig.gc_policy`; the security
runs' servers too); ``--server thread`` runs it in this process (then the GC collections
during the lock-step and paced runs, `gc.callbacks`, are the gateway's as well, and reported;
the server's resident memory is reported for a server process). The first
``--warmup`` cycles of each run are left out of the statistics. Threads are capped at 2 and the
process (and its server child) pinned to 2 cores.
"""

from __future__ import annotations

from benchmarks.common import cap_threads, run_metadata, summarize, write_json

_CAPS = cap_threads(2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import gc  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import queue  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from controller.interface import Phase  # noqa: E402

logger = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[1]


def _start_server_process(
    controller: str,
    scenario: str,
    timeout_s: float,
    run_for_s: float,
    extra_args: Sequence[str] = (),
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
        *extra_args,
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


def _memory_kib(pid: int) -> dict[str, int] | None:
    """``VmRSS`` and ``VmHWM`` (peak) of a process, KiB (None off Linux)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    out = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])
    return out


def _gc_unreachable(endpoint: str) -> int:
    """``Diagnostics.gc_unreachable`` of a gateway (one short session)."""
    import asyncio

    from gateway import nodes as N
    from gateway.plc import PlcClient

    async def read() -> int:
        async with PlcClient(endpoint) as plc:
            return int((await plc.read_group(N.DIAGNOSTICS))["gc_unreachable"])

    return asyncio.run(read())


class _GcLog:
    """The cyclic GC's collections in this process (``gc.callbacks``): generation, start
    (``perf_counter``) and duration, s. With ``--server thread`` the gateway's among them."""

    def __init__(self) -> None:
        self.events: list[tuple[int, float, float]] = []
        self._t0 = 0.0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            self.events.append((info["generation"], self._t0, time.perf_counter() - self._t0))

    def during(self, t_from_s: float, t_to_s: float) -> list[dict[str, float]]:
        """The collections that started in [t_from_s, t_to_s]."""
        return [
            {"generation": g, "duration_us": d * 1e6}
            for g, t, d in self.events
            if t_from_s <= t <= t_to_s
        ]


def _release_cycle(phase: np.ndarray) -> int:
    """The first cycle whose command is RELEASED (the landing's end), or the run's length."""
    released = np.flatnonzero(phase == int(Phase.RELEASED))
    return int(released[0]) if released.size else phase.size


def _lockstep_stats(timing: Any, warmup: int, phase: np.ndarray) -> dict[str, Any]:
    """The lock-step run's figures; ``phase``: the command's phase per tick (one cycle each)."""
    ok = np.isfinite(timing.latency_s)
    idx = np.arange(timing.latency_s.size) >= warmup
    sel = ok & idx
    cycle = np.diff(timing.cycle_start_s)[warmup:]
    landing: dict[str, Any] = {"n": 0}
    if phase.size == timing.step_s.size:
        # the landing proper: the cycles before the first RELEASED command (gc_policy landing:
        # the cyclic GC off)
        end = _release_cycle(phase)
        landing = summarize(timing.step_s[sel & (np.arange(phase.size) < end)].tolist())
    return {
        "controller_step_to_release": landing,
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


def _make_pki(root: Path) -> tuple[list[str], Any]:
    """Server options and the PLC's `ClientSecurity` for a secured gateway under ``root``."""
    import secrets

    from gateway.security import ClientSecurity, add_user, make_certificate

    uri = "urn:gantry-mpc:benchmark:plc"
    cert, key = make_certificate(
        root / "trust", application_uri=uri, common_name="plc", key_dir=root / "keys"
    )
    password = secrets.token_urlsafe(16)
    add_user(root / "users.txt", "plc", password)
    server_args = [
        "--trust-dir", str(root / "trust"),
        "--pki-dir", str(root / "pki"),
        "--users-file", str(root / "users.txt"),
    ]  # fmt: skip
    (root / "pki").mkdir()
    client = ClientSecurity(
        certificate=str(cert),
        private_key=str(key),
        application_uri=uri,
        username="plc",
        password=password,
    )
    return server_args, client


def _security_runs(
    modes: Sequence[str],
    scenario: str,
    watchdog_s: float,
    rounds: int,
    warmup: int,
    gc_policy: str,
) -> dict[str, Any]:
    """Paired round trips: one server process per mode, cycled in turn (rotating the order
    each round), so that every mode sees the same machine load; reactive controller."""
    import asyncio
    import tempfile

    from controller.interface import Measurement
    from gateway.plc import PlcClient

    async def cycle(endpoints: dict[str, tuple[str, Any]]) -> dict[str, list[float]]:
        clients = {m: PlcClient(ep, security=sec) for m, (ep, sec) in endpoints.items()}
        for c in clients.values():
            await c.connect()
            await c.reset()
        lat: dict[str, list[float]] = {m: [] for m in clients}
        names = list(clients)
        try:
            for k in range(rounds):
                m = Measurement(0.05 * k, 14.0, 20.0, 0.0, 353_000.0)
                for i in range(len(names)):
                    mode = names[(i + k) % len(names)]
                    lat[mode].append((await clients[mode].exchange(m)).latency_s)
        finally:
            for c in clients.values():
                await c.disconnect()
        return lat

    procs: list[subprocess.Popen[str]] = []
    with tempfile.TemporaryDirectory(prefix="gantry-gw-pki-") as tmp:
        server_args, client = _make_pki(Path(tmp))
        endpoints: dict[str, tuple[str, Any]] = {}
        try:
            for mode in modes:
                extra = ["--gc-policy", gc_policy]
                if mode != "none":
                    extra += [*server_args, "--security-policy", mode]
                sec = None if mode == "none" else dataclasses.replace(client, policy=mode)
                proc, ep = _start_server_process(
                    "reactive", scenario, 3600.0, 600.0 + 0.2 * rounds * len(modes), extra
                )
                procs.append(proc)
                endpoints[mode] = (ep, sec)
            print(f"security: {rounds} paired rounds over {', '.join(modes)} ...", flush=True)
            lat = asyncio.run(cycle(endpoints))
        finally:
            for proc in procs:
                _stop_server_process(proc)
    out: dict[str, Any] = {}
    ref = np.asarray(lat.get("none", []))[warmup:]
    for mode, samples in lat.items():
        a = np.asarray(samples)[warmup:]
        entry: dict[str, Any] = {"latency": summarize(a.tolist())}
        if ref.size and mode != "none":
            d = (a - ref) * 1e6
            entry["paired_diff_vs_none_us"] = {
                "median": float(np.median(d)),
                "p25": float(np.percentile(d, 25)),
                "p75": float(np.percentile(d, 75)),
            }
        out[mode] = entry
    return out


def _crypto_cpu(modes: Sequence[str], size_b: int = 512, reps: int = 2000) -> dict[str, float]:
    """CPU time (``time.process_time``, insensitive to other processes) of asyncua's symmetric
    message security for one ``size_b``-byte message, both ends: pad, sign, encrypt, decrypt,
    verify, us. A lock-step cycle carries four such messages (two requests, two responses)."""
    import asyncio
    import tempfile

    from asyncua import ua
    from asyncua.crypto import security_policies, uacrypto

    from gateway.security import make_certificate

    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="gantry-gw-crypto-") as tmp:
        c, k = make_certificate(tmp, application_uri="urn:gantry-mpc:benchmark", common_name="b")
        cert = asyncio.run(uacrypto.load_certificate(str(c)))
        key = asyncio.run(uacrypto.load_private_key(str(k)))
    data = os.urandom(size_b)
    for mode in modes:
        if mode == "none":
            continue
        cls, sec_mode, _ = security_policies.SECURITY_POLICY_TYPE_MAP[
            getattr(ua.SecurityPolicyType, mode)
        ]
        policy = cls(cert, cert, key, sec_mode)
        secret, seed = os.urandom(32), os.urandom(32)
        policy.make_local_symmetric_key(secret, seed)
        policy.make_remote_symmetric_key(secret, seed, 3_600_000)
        sym = policy.symmetric_cryptography
        n_sig = sym.signature_size()
        t0 = time.process_time()
        for _ in range(reps):
            body = data + sym.padding(len(data) + n_sig)
            wire = sym.encrypt(body + sym.signature(body))
            plain = sym.decrypt(wire)
            sym.verify(plain[:-n_sig], plain[-n_sig:])
        out[mode] = (time.process_time() - t0) / reps * 1e6
    return out


def main(argv: list[str] | None = None) -> int:
    from gateway.gc_policy import GC_POLICIES

    ap = argparse.ArgumentParser(prog="python -m benchmarks.gateway", description=__doc__)
    ap.add_argument("--out", help="write the results as JSON")
    ap.add_argument("--controller", default="mpc", help="mpc, static or reactive")
    ap.add_argument("--scenario", default="paper", help="bundled scenario name or TOML")
    ap.add_argument("--server", choices=("process", "thread"), default="process")
    ap.add_argument(
        "--gc-policy",
        choices=GC_POLICIES,
        default="landing",
        help="the gateway's garbage-collector policy (GatewayConfig.gc_policy)",
    )
    ap.add_argument("--duration", type=float, help="lock-step landing length, s (sim time)")
    ap.add_argument("--paced-cycles", type=int, default=400, help="cycles of the paced run")
    ap.add_argument("--period", type=float, help="paced period, s (default: control period)")
    ap.add_argument("--warmup", type=int, default=20, help="cycles left out of the statistics")
    ap.add_argument(
        "--security-modes",
        default="none,Basic256Sha256_Sign,Basic256Sha256_SignAndEncrypt,"
        "Aes128Sha256RsaOaep_SignAndEncrypt,Aes256Sha256RsaPss_SignAndEncrypt",
        help="comma-separated: none and/or OPC UA policies (gateway.security.POLICIES) for the "
        "security comparison, '' to skip (default %(default)s)",
    )
    ap.add_argument(
        "--security-cycles",
        type=int,
        default=400,
        help="paired rounds of the security comparison (default %(default)s)",
    )
    args = ap.parse_args(argv)
    from gateway.security import POLICIES

    modes = [m.strip() for m in args.security_modes.split(",") if m.strip()]
    bad = [m for m in modes if m != "none" and m not in POLICIES]
    if bad:
        ap.error(f"--security-modes: unknown {bad}; allowed: none, {', '.join(POLICIES)}")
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
        proc, endpoint = _start_server_process(
            name, args.scenario, watchdog_s, bound_s, ["--gc-policy", args.gc_policy]
        )
    else:
        cfg = GatewayConfig.from_task(
            sc.task(),
            endpoint="opc.tcp://127.0.0.1:0",
            controller_name=name,
            scenario_name=sc.name,
            watchdog_timeout_s=watchdog_s,
            gc_policy=args.gc_policy,
        )
        thread = GatewayThread(make_controller(name, sc), cfg).start()
        endpoint = thread.endpoint
    server_summary = ""
    memory: dict[str, Any] = {}
    try:
        print(f"lock-step landing through {endpoint} ({args.server}) ...", flush=True)
        with RemoteController(endpoint, response_timeout_s=30.0) as plc:
            if proc is not None:
                memory["before_lockstep_kib"] = _memory_kib(proc.pid)
            gc_log = _GcLog()
            gc.callbacks.append(gc_log)
            t0 = time.perf_counter()
            try:
                r_ua = run(sc, plc, controller_name=f"{name} via OPC UA")
            finally:
                gc.callbacks.remove(gc_log)
            wall_ua = time.perf_counter() - t0
            lock = _lockstep_stats(plc.timing, args.warmup, r_ua.ticks["phase"])
            server_gc_policy = plc.gateway_config.get("gc_policy")
            starts = plc.timing.cycle_start_s
            if thread is not None and starts.size == r_ua.ticks["phase"].size:
                end = min(_release_cycle(r_ua.ticks["phase"]), starts.size - 1)
                memory["collections_to_release"] = gc_log.during(starts[0], starts[end])
                memory["collections_lockstep"] = gc_log.during(starts[0], math.inf)
        memory["gc_unreachable_after_lockstep"] = _gc_unreachable(endpoint)
        if proc is not None:
            memory["after_lockstep_kib"] = after = _memory_kib(proc.pid)
            before = memory["before_lockstep_kib"]
            if before and after:
                memory["rss_growth_lockstep_kib"] = after["VmRSS"] - before["VmRSS"]
                memory["peak_rise_lockstep_kib"] = after["VmHWM"] - before["VmHWM"]
        print(f"paced run: {n_paced} cycles at {period * 1e3:.1f} ms ...", flush=True)
        with RemoteController(endpoint, period_s=period, response_timeout_s=30.0) as plc:
            gc_log = _GcLog()
            gc.callbacks.append(gc_log)
            try:
                r_paced = run(paced_sc, plc, controller_name=f"{name} via OPC UA, paced")
            finally:
                gc.callbacks.remove(gc_log)
            paced = _paced_stats(plc.timing, period, args.warmup)
            if thread is not None:
                memory["collections_paced"] = gc_log.during(-math.inf, math.inf)
    finally:
        if proc is not None:
            server_summary = _stop_server_process(proc)
        if thread is not None:
            thread.stop()
    sec_cycles = max(int(args.security_cycles), args.warmup + 2)
    security = _security_runs(
        modes, args.scenario, watchdog_s, sec_cycles, args.warmup, args.gc_policy
    )
    crypto = _crypto_cpu(modes)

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
            "gc_policy": args.gc_policy,
            "server_gc_policy": server_gc_policy,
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
        "server_gc_and_memory": memory,
        "paced": {**paced, "landed": bool(r_paced.metrics.landed)},
        "in_process": {
            "wall_time_s": wall_in,
            "controller_step": summarize(step_in.tolist()),
        },
        "security": {
            "rounds": sec_cycles,
            "server": "one process per mode, reactive controller, cycled in turn",
            "identity": "username + password (scrypt) over the secured channel; none: anonymous",
            "modes": security,
            "crypto_cpu_us_per_512_byte_message": crypto,
        },
        "metrics": {"in_process": _metrics(r_in), "opcua": _metrics(r_ua)},
        "comparison": _compare(r_in, r_ua),
        "server_summary": server_summary,
    }

    print()
    print(
        f"Gateway timing: {sc.name} / {name}, server in a {args.server} "
        f"(gc_policy {server_gc_policy}), loopback "
        f"(load average {load0[0]:.2f} -> {os.getloadavg()[0]:.2f})"
    )
    print(f"{'':34}{'p50 us':>9} {'p99 us':>9} {'max us':>9}   n")
    rows = [
        ("in-process controller step", payload["in_process"]["controller_step"]),
        ("lock-step latency (write->read)", lock["latency"]),
        ("  of which controller step", lock["controller_step_server"]),
        ("    descent to release", lock["controller_step_to_release"]),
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
    if memory:
        before, after = memory.get("before_lockstep_kib"), memory.get("after_lockstep_kib")
        rss = (
            f"server RSS {before['VmRSS'] / 1024:.1f} -> {after['VmRSS'] / 1024:.1f} MiB "
            f"over the lock-step landing ({memory['rss_growth_lockstep_kib']:+d} KiB), peak "
            f"{before['VmHWM'] / 1024:.1f} -> {after['VmHWM'] / 1024:.1f} MiB "
            f"({memory['peak_rise_lockstep_kib']:+d} KiB);\n  "
            if before and after
            else ""
        )
        print(
            f"  {rss}the landing's gc.collect() found "
            f"{memory['gc_unreachable_after_lockstep']} unreachable objects"
        )
        for key, label in (
            ("collections_to_release", "descent to release"),
            ("collections_lockstep", "whole lock-step run"),
            ("collections_paced", "paced run"),
        ):
            if key in memory:
                found = [f"gen{c['generation']} {c['duration_us']:.0f} us" for c in memory[key]]
                print(f"  GC collections (this process), {label}: {', '.join(found) or 'none'}")
    if security:
        print()
        print(
            f"  {'security (' + str(sec_cycles) + ' paired round trips)':<38}"
            f"{'p50 us':>9} {'p99 us':>9} {'max us':>9}   paired diff vs none: p50 [p25, p75] us"
        )
        for mode, r in security.items():
            lat = r["latency"]
            d = r.get("paired_diff_vs_none_us")
            diff = f"   {d['median']:+.0f} [{d['p25']:+.0f}, {d['p75']:+.0f}]" if d else ""
            print(
                f"  {mode:<38}{_fmt(lat, 'median_us')} {_fmt(lat, 'p99_us')} "
                f"{_fmt(lat, 'max_us')}{diff}"
            )
        for mode, us in crypto.items():
            print(
                f"  {mode:<38}CPU of the message security, 512 B message, both ends: "
                f"{us:.1f} us (x4 messages per cycle)"
            )
    if args.out:
        write_json(args.out, payload)
        print(f"  written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
