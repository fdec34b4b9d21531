"""What every benchmark shares: thread caps, CPU pinning, run metadata, statistics, JSON output.

Import this module **before** numpy/scipy in a benchmark script (``cap_threads`` sets the
BLAS/OpenMP environment variables, which only take effect before those libraries load; it then
also applies ``threadpoolctl`` limits to anything already loaded).
"""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

#: Bumped whenever a key of the JSON written by a benchmark changes meaning or disappears.
SCHEMA_VERSION = 1

_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def cap_threads(n_threads: int = 2, pin_cores: int | None = 2) -> dict[str, Any]:
    """Cap BLAS/OpenMP threads at ``n_threads`` and pin the process to ``pin_cores`` cores.

    Returns a dict describing what was applied (for the JSON metadata).
    """
    for var in _THREAD_VARS:
        os.environ[var] = str(n_threads)
    applied: dict[str, Any] = {"thread_env": {v: os.environ[v] for v in _THREAD_VARS}}
    if pin_cores is not None and hasattr(os, "sched_setaffinity"):
        available = sorted(os.sched_getaffinity(0))
        cores = available[:pin_cores]
        os.sched_setaffinity(0, cores)
        applied["affinity"] = cores
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=n_threads)
        applied["threadpoolctl_limit"] = n_threads
    except ImportError:  # pragma: no cover - optional
        applied["threadpoolctl_limit"] = None
    return applied


def _git_commit() -> str | None:
    """The checkout's commit, ``-dirty`` appended when tracked files differ (`sim.provenance`)."""
    from sim.provenance import git_commit

    commit, dirty = git_commit.__wrapped__()  # not cached: a run compares its start and end
    return None if commit is None else commit + ("-dirty" if dirty else "")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def package_versions(names: Iterable[str]) -> dict[str, str | None]:
    """Installed versions of the named distributions (None if absent)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def run_metadata(
    extra_packages: Sequence[str] = (),
    *,
    seed: int | Mapping[str, int] | None = None,
    config: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Commit, package versions, CPU, BLAS kernel and thread caps of this run; its base seed
    (None: the run has no random stream; per scenario: `scenarios_provenance`) and its full
    resolved configuration (``config``: the
    controller's complete ``MPCConfig.to_dict()`` and whatever else the benchmark fixes)."""
    from sim.serialize import json_safe  # (numpy: loaded once the caps are set)

    blas: list[dict[str, Any]] = []
    try:
        from threadpoolctl import threadpool_info

        blas = [
            {k: d.get(k) for k in ("internal_api", "version", "num_threads", "architecture")}
            for d in threadpool_info()
        ]
    except ImportError:  # pragma: no cover
        pass
    pkgs = ["gantry-mpc", "numpy", "scipy", "casadi", "osqp", "daqp", "control", *extra_packages]
    return {
        "schema_version": SCHEMA_VERSION,
        "git_commit": _git_commit(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "blas": blas,
        "thread_env": {v: os.environ.get(v) for v in _THREAD_VARS},
        "packages": package_versions(pkgs),
        "seed": seed,
        "config": json_safe(dict(config or {}), infinity_as_string=True),
    }


def scenarios_provenance(names: Iterable[str], args: Any = None, **fixed: Any) -> dict[str, Any]:
    """``seed`` and ``config`` for `run_metadata` of a run over bundled scenarios.

    ``seed``: each scenario's ``[sim] seed``; ``config``: the command line (``args``, an
    ``argparse.Namespace``), what the benchmark fixes (``fixed``), the controller's defaults
    (``MPCConfig().to_dict()``) and each scenario's resolved configuration
    (`sim.provenance.scenario_config`, with the complete MPC config it builds).
    """
    from controller.config import MPCConfig
    from sim.closed_loop import make_controller
    from sim.provenance import scenario_config
    from sim.scenario import load_scenario

    seeds: dict[str, int] = {}
    scen: dict[str, Any] = {}
    for name in names:
        sc = load_scenario(name)
        seeds[name] = sc.sim.seed
        scen[name] = scenario_config(sc, make_controller("mpc", sc))
    config: dict[str, Any] = {
        "args": dict(vars(args)) if args is not None else {},
        **fixed,
        "mpc_defaults": MPCConfig().to_dict(),
        "scenarios": scen,
    }
    return {"seed": seeds, "config": config}


def note_commit_change(meta: dict[str, Any]) -> dict[str, Any]:
    """``meta`` (taken at the start of a run) with ``git_commit_end`` added if the checkout
    changed while the run went on (the workers may have imported either version)."""
    end = _git_commit()
    return meta if end == meta.get("git_commit") else {**meta, "git_commit_end": end}


def summarize(samples_s: Sequence[float]) -> dict[str, float | int]:
    """Median, p99, max and mean of a list of durations, reported in microseconds."""
    import numpy as np

    a = np.asarray(samples_s, dtype=float) * 1e6
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
        "mean_us": float(a.mean()),
    }


def write_json(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> None:
    """Write ``payload`` as indented JSON (creating the parent folder)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(payload, indent=2, sort_keys=False, default=float) + "\n")


def map_tasks(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    *,
    done: Callable[[Any], None],
    workers: int = 2,
    scheduler: str | None = None,
    keys: Sequence[str] | None = None,
    name: str = "benchmark",
) -> dict[str, Any]:
    """Call ``fn(task)`` for every task and ``done(result)`` as each finishes: in this
    process (``workers <= 1``), on ``workers`` local processes (spawned: each imports the
    thread caps afresh), or on the Dask cluster at ``scheduler`` (``dask.distributed``, the
    optional extra ``dask``; ``keys`` name its tasks). ``fn`` and the tasks must pickle (a
    module-level function, or a `functools.partial` of one). Returns a description of the
    executor, for the JSON.

    Raises
    ------
    SystemExit
        With ``scheduler`` but no ``dask.distributed`` installed (naming ``name`` and the extra).
    """
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError as exc:
            raise SystemExit(
                f"{name}: --scheduler needs dask.distributed (pip install "
                f"'gantry-mpc[dask]'): {exc}"
            ) from exc
        with Client(scheduler, timeout=30) as client:
            n_workers = len(client.scheduler_info().get("workers", {}))
            futs = client.map(fn, list(tasks), pure=False, key=None if keys is None else list(keys))
            for fut in as_completed(futs):
                done(fut.result())
        return {"executor": "dask", "scheduler": scheduler, "workers": n_workers}
    if workers <= 1:
        for task in tasks:
            done(fn(task))
        return {"executor": "serial", "workers": 1}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import as_completed as futures_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending = [pool.submit(fn, task) for task in tasks]
        for fut in futures_completed(pending):
            done(fut.result())
    return {"executor": "processes", "workers": int(workers), "start_method": "spawn"}
