"""Recorded measurement sequences, replayed into a fresh controller.

A change meant to keep the controller's behaviour is proven by replay, as PX4 replays its
estimator: the measurements that reached the MPC in a closed loop are recorded with the
commands it returned (`record`), and later fed to a fresh controller built from the same
scenario document (`replay`); `compare` lists every difference. The replay is open loop: the
plant is not simulated again, so a difference cannot grow through the dynamics.

Determinism
-----------
The QP's wall-time limit is lifted in both the recording and the replay
(`sim.task.budget_backend`, the simulator's default): the solver's budget is its iteration cap
alone, so a loaded machine cannot change a command. A scenario's injected solver faults
(`sim.faults.FaultyBackend`) are recorded per step and replayed as recorded. Bitwise equality
holds for the same versions of numpy, scipy, casadi, osqp and daqp (stored in the trace,
`version_mismatch`) and the same BLAS kernels. OpenBLAS picks its kernels for the CPU it loads
on, and they round differently: replayed on an AVX-512 CPU with its own kernels, traces recorded
with the Haswell (AVX2) kernels differ from the first step by about 3e-16 m/s under DAQP, and
under OSQP its status changes at step 65 of the paper landing. Recording and replay therefore
run with `BLAS_ENV` (``OPENBLAS_CORETYPE=Haswell``, which any x86-64 CPU with AVX2 and FMA runs)
set before numpy loads: ``python -m sim.replay check TRACE...`` starts such a process
(`check_in_subprocess`), and `blas_pinned` says whether the running one is.

Trace file (``.npz``, compressed): ``meta`` (JSON: name, scenario document, package versions),
``meas`` (n, 7) in `MEASUREMENT_FIELDS` order with ``meas_none`` marking ``None`` fields, one
array per command field of `COMMAND_FIELDS`, the three plan arrays concatenated with
``plan_len`` per step, and ``solver_fault`` (per step: -1 no solve, else the index in
`sim.faults.SOLVER_FAULTS`).
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.interface import Measurement
from sim.faults import SOLVER_FAULTS

__all__ = [
    "COMMAND_FIELDS",
    "MEASUREMENT_FIELDS",
    "PLAN_FIELDS",
    "BLAS_ENV",
    "Trace",
    "blas_pinned",
    "check_in_subprocess",
    "compare",
    "load_trace",
    "record",
    "replay",
    "save_trace",
    "version_mismatch",
]

#: Schema of the trace files.
SCHEMA = 1
#: The measurement's scalar fields, in the order of the trace's ``meas`` columns. The deck
#: scan (``scan_*``) is not in schema 1: a trace loads with ``None`` scans (laser-only), and
#: `save_trace` refuses a measurement that holds one.
MEASUREMENT_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(Measurement) if not f.name.startswith("scan_")
)
#: Scalar command fields compared by `compare` (wall times are not: they are not reproducible).
COMMAND_FIELDS: dict[str, Any] = {
    "hoist_speed_ref_m_s": np.float64,
    "phase": np.int8,
    "status": np.int8,
    "flags": np.int64,
    "fallback": np.bool_,
    "iterations": np.int64,
    "slack_m": np.float64,
    "touchdown_time_s": np.float64,
    "touchdown_rel_velocity_m_s": np.float64,
}
#: The plan arrays of a command (variable length per step).
PLAN_FIELDS: tuple[str, ...] = ("plan_time_s", "plan_gap_m", "plan_speed_ref_m_s")
#: Packages whose versions the bitwise comparison depends on.
PACKAGES: tuple[str, ...] = ("numpy", "scipy", "casadi", "osqp", "daqp")
#: The environment recording and replay run in: the same OpenBLAS kernels on every x86-64 CPU.
BLAS_ENV: dict[str, str] = {"OPENBLAS_CORETYPE": "Haswell"}


@dataclass(frozen=True, eq=False)
class Trace:
    """One recorded closed loop: what reached the controller and what it returned.

    ``commands`` maps each of `COMMAND_FIELDS` and `PLAN_FIELDS` to an array (plans: a list of
    per-step arrays); ``solver_fault`` is per step (-1: no solve).
    """

    name: str
    document: Mapping[str, Any]
    measurements: tuple[Measurement, ...]
    commands: Mapping[str, Any]
    solver_fault: np.ndarray
    versions: Mapping[str, str]

    @property
    def n_steps(self) -> int:
        return len(self.measurements)


def package_versions() -> dict[str, str]:
    """The installed versions of `PACKAGES`."""
    return {p: importlib.metadata.version(p) for p in PACKAGES}


def version_mismatch(trace: Trace) -> str | None:
    """Why a bitwise replay of ``trace`` cannot be expected here (None when it can)."""
    now = package_versions()
    diff = [
        f"{p} {trace.versions.get(p)} -> {now[p]}"
        for p in PACKAGES
        if trace.versions.get(p) != now[p]
    ]
    return None if not diff else "recorded with other package versions: " + ", ".join(diff)


def blas_pinned() -> str | None:
    """Why this process's BLAS is not the traces' (None when it is, see the module docstring)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return f"the pinned OpenBLAS kernels are x86-64 ones, this CPU is {platform.machine()}"
    from numpy._core._multiarray_umath import __cpu_features__

    if not (__cpu_features__.get("AVX2") and __cpu_features__.get("FMA3")):
        return "the pinned OpenBLAS kernels (Haswell) need AVX2 and FMA, this CPU lacks them"
    wrong = [f"{k}={os.environ.get(k)!r}" for k, v in BLAS_ENV.items() if os.environ.get(k) != v]
    return None if not wrong else "BLAS kernels not pinned: " + ", ".join(wrong)


def check_in_subprocess(
    paths: Sequence[str | os.PathLike[str]],
    *,
    controller_patch: Mapping[str, Any] | None = None,
    tolerances: Mapping[str, float] | None = None,
    timeout_s: float = 900.0,
) -> dict[str, Any]:
    """Replay each trace and compare, in a fresh process with `BLAS_ENV` set.

    ``tolerances``: `compare`'s, per field (absolute, in the field's unit; absent: bit for bit).
    Returns trace name -> list of differences (`compare`), or -> ``{"skip": reason}`` where a
    bitwise replay cannot be expected here (`version_mismatch`, `blas_pinned`).
    """
    cmd = [sys.executable, "-m", "sim.replay", "check", *map(str, paths)]
    if controller_patch:
        cmd += ["--patch", json.dumps(controller_patch)]
    if tolerances:
        cmd += ["--tolerances", json.dumps(dict(tolerances))]
    env = {**os.environ, **BLAS_ENV}
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        cmd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} ... failed:\n{done.stderr[-4000:]}")
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def _check(
    paths: Sequence[str],
    patch: Mapping[str, Any] | None,
    tolerances: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    why_not = blas_pinned()
    out: dict[str, Any] = {}
    for p in paths:
        trace = load_trace(p)
        why = why_not or version_mismatch(trace)
        if why is not None:
            out[trace.name] = {"skip": why}
        else:
            actual = replay(trace, controller_patch=patch)
            out[trace.name] = compare(trace.commands, actual, tolerances)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.replay check TRACE... [--patch JSON] [--tolerances JSON]``: JSON of
    `check_in_subprocess`."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m sim.replay", description=main.__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    chk = sub.add_parser("check", help="replay traces and print their differences as JSON")
    chk.add_argument("traces", nargs="+", help="trace files (.npz)")
    chk.add_argument("--patch", default=None, help="JSON merged into [controller] (see replay)")
    chk.add_argument(
        "--tolerances", default=None, help="JSON field -> absolute tolerance (see compare)"
    )
    args = parser.parse_args(argv)
    patch = json.loads(args.patch) if args.patch else None
    tolerances = json.loads(args.tolerances) if args.tolerances else None
    print(json.dumps(_check(args.traces, patch, tolerances)))
    return 0


def _build_controller(document: Mapping[str, Any], name: str) -> Any:
    from sim.closed_loop import make_controller
    from sim.scenario import scenario_from_dict

    sc = scenario_from_dict(json.loads(json.dumps(document)), name=name)
    if sc.sim.solver_deadline != "budget":
        sc = sc.replace(sim=dataclasses.replace(sc.sim, solver_deadline="budget"))
    return sc, make_controller("mpc", sc)


class _FaultLog:
    """Stands for a `sim.faults.FaultInjector` inside a `FaultyBackend`: passes its solver
    faults through and writes down the one of each step (recording), or hands out recorded
    ones (replay, ``inner`` None)."""

    def __init__(self, config: Any, inner: Any = None, modes: np.ndarray | None = None) -> None:
        self.config = config
        self.inner = inner
        self.modes = modes
        self.step = 0
        self.log: dict[int, int] = {}

    def solver_fault_now(self) -> str:
        if self.inner is None:
            code = int(self.modes[self.step]) if self.modes is not None else -1
            return SOLVER_FAULTS[code] if code >= 0 else "none"
        mode = self.inner.solver_fault_now()
        self.log[self.step] = SOLVER_FAULTS.index(mode)
        return mode


class _Recorder:
    """Forwards to the controller; keeps each measurement and command (see `record`)."""

    def __init__(self, controller: Any) -> None:
        self._ctl = controller
        self.measurements: list[Measurement] = []
        self.commands: list[Any] = []
        self.fault_log: _FaultLog | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctl, name)

    def reset(self) -> None:
        self._ctl.reset()

    def set_backend(self, backend: Any) -> Any:
        from sim.faults import FaultyBackend

        if isinstance(backend, FaultyBackend) and self.fault_log is None:
            self.fault_log = _FaultLog(backend.injector.config, inner=backend.injector)
            backend.injector = self.fault_log
        return self._ctl.set_backend(backend)

    def step(self, measurement: Measurement) -> Any:
        if self.fault_log is not None:
            self.fault_log.step = len(self.commands)
        cmd = self._ctl.step(measurement)
        self.measurements.append(measurement)
        self.commands.append(cmd)
        return cmd


def _collect(commands: Sequence[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {
        k: np.array([getattr(c, k) for c in commands], dtype=t) for k, t in COMMAND_FIELDS.items()
    }
    for k in PLAN_FIELDS:
        out[k] = [np.array(getattr(c, k), dtype=np.float64) for c in commands]
    return out


def record(document: Mapping[str, Any], name: str) -> Trace:
    """Run the closed loop of a scenario document with the MPC and record it.

    Parameters
    ----------
    document : mapping
        A scenario document (the TOML layout of `sim.scenario`, JSON-serialisable); its
        ``[controller]`` table configures the MPC (``backend``...), its ``[faults]`` what is
        injected.
    name : str
        The trace's (and the scenario's) name.
    """
    from sim.closed_loop import run

    sc, ctl = _build_controller(document, name)
    rec = _Recorder(ctl)
    run(sc, rec, controller_name="mpc")  # type: ignore[arg-type]
    n = len(rec.commands)
    faults = np.full(n, -1, dtype=np.int8)
    if rec.fault_log is not None:
        for k, code in rec.fault_log.log.items():
            faults[k] = code
    return Trace(
        name=name,
        document=json.loads(json.dumps(document)),
        measurements=tuple(rec.measurements),
        commands=_collect(rec.commands),
        solver_fault=faults,
        versions=package_versions(),
    )


def replay(trace: Trace, *, controller_patch: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Feed the trace's measurements to a fresh controller; its commands (as in `Trace`).

    ``controller_patch``, optional: tables merged into the document's ``[controller]`` table
    before the controller is built, e.g. ``{"weights": {"gap_weight_1_m2": 10.00000001}}`` (to
    show that `compare` sees a perturbation).
    """
    from sim.faults import FaultyBackend

    document = json.loads(json.dumps(trace.document))
    if controller_patch:
        table = document.setdefault("controller", {})
        for key, value in controller_patch.items():
            if isinstance(value, Mapping):
                table.setdefault(key, {}).update(value)
            else:
                table[key] = value
    sc, ctl = _build_controller(document, trace.name)
    log: _FaultLog | None = None
    if (trace.solver_fault >= 0).any():
        log = _FaultLog(sc.faults, modes=trace.solver_fault)
        ctl.set_backend(FaultyBackend(ctl.backend, log))
    ctl.reset()
    commands = []
    for k, m in enumerate(trace.measurements):
        if log is not None:
            log.step = k
        commands.append(ctl.step(m))
    return _collect(commands)


def compare(
    expected: Mapping[str, Any],
    actual: Mapping[str, Any],
    tolerances: Mapping[str, float] | None = None,
) -> list[str]:
    """Every difference between two command sequences (empty: the same).

    Discrete fields (phase, status, flags, fallback, iterations) must be equal. Float fields
    and plan arrays must be equal bit for bit, or within ``tolerances[field]`` (absolute, in
    the field's unit) where given; ``nan`` only where the other is ``nan``.
    """
    tol = dict(tolerances or {})
    out: list[str] = []
    n_e, n_a = len(expected["phase"]), len(actual["phase"])
    if n_e != n_a:
        return [f"length: {n_e} steps recorded, {n_a} replayed"]
    for k in COMMAND_FIELDS:
        e, a = np.asarray(expected[k]), np.asarray(actual[k])
        bad = _mismatch(e, a, tol.get(k, 0.0))
        if bad.size:
            i = int(bad[0])
            out.append(f"{k}: {bad.size} steps differ, first at step {i}: {e[i]!r} vs {a[i]!r}")
    for k in PLAN_FIELDS:
        t = tol.get(k, 0.0)
        for i, (e, a) in enumerate(zip(expected[k], actual[k], strict=True)):
            if e.shape != a.shape or _mismatch(e, a, t).size:
                out.append(f"{k}: differs first at step {i}")
                break
    return out


def _mismatch(e: np.ndarray, a: np.ndarray, tol: float) -> np.ndarray:
    if e.dtype.kind != "f":
        return np.flatnonzero(e != a)
    nan_e, nan_a = np.isnan(e), np.isnan(a)
    if tol == 0.0:
        same = (e == a) | (nan_e & nan_a)
    else:
        with np.errstate(invalid="ignore"):
            same = (np.abs(e - a) <= tol) | (nan_e & nan_a)
    return np.flatnonzero(~same)


def save_trace(trace: Trace, path: str | os.PathLike[str]) -> None:
    """Write ``trace`` as a compressed ``.npz`` (see the module docstring)."""
    n = trace.n_steps
    meas = np.zeros((n, len(MEASUREMENT_FIELDS)))
    none = np.zeros((n, len(MEASUREMENT_FIELDS)), dtype=bool)
    for i, m in enumerate(trace.measurements):
        if m.scan_y_m is not None or m.scan_z_m is not None:
            raise ValueError(
                f"measurements[{i}].scan_y_m: trace schema {SCHEMA} holds no deck scan; record "
                "with [deck_scanner] enabled = false"
            )
        for j, f in enumerate(MEASUREMENT_FIELDS):
            v = getattr(m, f)
            if v is None:
                none[i, j] = True
                meas[i, j] = math.nan
            else:
                meas[i, j] = float(v)
    c = trace.commands
    arrays: dict[str, np.ndarray] = {k: np.asarray(c[k]) for k in COMMAND_FIELDS}
    arrays["plan_len"] = np.array([p.shape[0] for p in c[PLAN_FIELDS[0]]], dtype=np.int32)
    for k in PLAN_FIELDS:
        arrays[k] = np.concatenate(c[k]) if n else np.zeros(0)
    meta = {
        "schema": SCHEMA,
        "name": trace.name,
        "document": trace.document,
        "versions": dict(trace.versions),
    }
    np.savez_compressed(
        path,
        meta=np.array(json.dumps(meta, sort_keys=True)),
        meas=meas,
        meas_none=none,
        solver_fault=trace.solver_fault,
        **arrays,
    )


def load_trace(path: str | os.PathLike[str]) -> Trace:
    """Read a trace written by `save_trace`."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        meas, none = z["meas"], z["meas_none"]
        measurements = tuple(
            Measurement(
                **{
                    f: (None if none[i, j] else float(meas[i, j]))
                    for j, f in enumerate(MEASUREMENT_FIELDS)
                }
            )
            for i in range(meas.shape[0])
        )
        commands: dict[str, Any] = {k: z[k] for k in COMMAND_FIELDS}
        bounds = np.concatenate([[0], np.cumsum(z["plan_len"])])
        for k in PLAN_FIELDS:
            flat = z[k]
            commands[k] = [flat[bounds[i] : bounds[i + 1]] for i in range(meas.shape[0])]
        return Trace(
            name=meta["name"],
            document=meta["document"],
            measurements=measurements,
            commands=commands,
            solver_fault=z["solver_fault"],
            versions=meta["versions"],
        )


if __name__ == "__main__":
    raise SystemExit(main())
