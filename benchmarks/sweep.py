"""The designer's sweep: the landing Monte-Carlo of `benchmarks.landing` at every point of a grid
of MPC configurations, with a table and a Pareto plot.

``python -m benchmarks.sweep --grid horizon_steps=50,100 --grid weights.gap_weight_1_m2=3,10,30
[--config mpc.toml] [--set KEY=VALUE ...] [--n 60] [--seed 0] [--workers 2]
[--scheduler tcp://HOST:PORT|local] [--out out/sweep]`` (also ``gantry-mpc sweep ...``)

* **Configuration**: ``--config`` and ``--set`` give the base ``[controller]`` table, as for
  `benchmarks.landing` (`benchmarks.landing.controller_table`); each ``--grid KEY=V1,V2,...``
  is one axis, a dotted key into it with its values (read as TOML, as ``--set``). The points
  are the cartesian product of the axes, the first axis varying slowest. Every key and every
  point is checked (`controller.MPCConfig.from_dict`: the key, its allowed values or range)
  before anything runs.
* **Cases**: the same ``--n`` cases of `benchmarks.landing.sample_cases` (``--seed``) at every
  point: the same ships, containers, swell and sensor noise (common random numbers), so that
  two points differ by their configuration alone. Each case runs the MPC only (run ``mpc`` of
  `benchmarks.landing`: its scenario length, and 2.5 roll periods + 8 s after the first
  contact); the baselines do not depend on the grid (``python -m benchmarks.landing``).
* **Execution**: every (point, case) is one task, on local processes (``--workers``,
  `concurrent.futures.ProcessPoolExecutor`, each worker's BLAS/OpenMP capped at one thread) or
  on a Dask cluster (``--scheduler ADDRESS``, ``dask.distributed``, the optional extra
  ``dask``; ``--scheduler local`` starts a local Dask cluster of ``--workers`` processes).
* **Per point** (`summarize_point`): p50/p95/max of ``|touchdown rel. velocity|``, early
  contacts, dropped loads, not landed (and failed runs), median landing time and its ratio to
  the time-optimal descent, median cycle time (descent start to the spreader's release), the
  step time of ``step()`` (the median over the cases of each run's median and p99; wall time,
  so it depends on the machine and its load).
* **Pareto front** (`pareto_front`): the points no other point beats in both p95
  ``|touchdown rel. velocity|`` and median landing time (or cycle time), among the points
  whose every case landed without early contact or dropped load; a point with such a failure
  is drawn but is not on a front.

Output in ``--out`` (a folder): ``sweep.json`` (seed, package version, git commit, every
point's overrides, ``[controller]`` table, resolved configuration, summary and cases),
``sweep.md`` and ``sweep.csv`` (one row per point) and ``sweep_pareto.png``: p95
``|touchdown rel. velocity|`` against median landing time and against median cycle time, the
step time as the colour, the front's points ringed and labelled.
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import csv  # noqa: E402
import io  # noqa: E402
import itertools  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks import landing  # noqa: E402
from benchmarks.common import note_commit_change, run_metadata, write_json  # noqa: E402
from controller.config import BACKENDS, DEFAULT_BACKEND  # noqa: E402

__all__ = [
    "BENCHMARK",
    "RUN",
    "format_table",
    "grid_points",
    "main",
    "pareto_figure",
    "pareto_front",
    "parse_grid",
    "point_label",
    "point_tables",
    "run_sweep",
    "summarize_point",
    "write_csv",
    "write_pareto_plot",
]

logger = logging.getLogger(__name__)

#: Name written into the JSON.
BENCHMARK = "sweep"
#: The run of `benchmarks.landing` each case gets at every point.
RUN = "mpc"


# ---------------------------------------------------------------------------- the grid
def parse_grid(specs: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """The axes of ``--grid KEY=V1,V2,...`` options, in order: ``[(key, [values]), ...]``.

    Raises
    ------
    ConfigError
        Without ``=``, with an empty value, for an unknown key (naming the allowed keys), or
        for a key given twice.
    """
    from ship_model.errors import ConfigError

    axes: list[tuple[str, list[Any]]] = []
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid {spec!r}: expected KEY=V1,V2,..., e.g. horizon_steps=50,100")
        landing.check_key(key)
        texts = [v.strip() for v in values.split(",")]
        if not values.strip() or any(not t for t in texts):
            raise ConfigError(f"--grid {key}: empty value in {values!r}; expected V1,V2,...")
        if any(k == key for k, _ in axes):
            raise ConfigError(f"--grid {key}: given twice; give all its values in one --grid")
        axes.append((key, [landing.parse_value(t) for t in texts]))
    return axes


def grid_points(axes: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """The cartesian product of the axes: one ``{key: value}`` per point, the first axis
    varying slowest. No axes give one point (no override)."""
    keys = [k for k, _ in axes]
    return [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in axes))
    ]


def point_tables(
    base: Mapping[str, Any], points: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """The ``[controller]`` table of each point: ``base`` with the point's keys over it.

    Raises
    ------
    ConfigError
        For a point whose table `controller.MPCConfig.from_dict` rejects, naming the point
        and the key with its allowed values or range.
    """
    from controller import MPCConfig
    from ship_model.errors import ConfigError

    tables = []
    for point in points:
        table = dict(base)
        for key, value in point.items():
            table = landing.apply_override(table, key, value)
        try:
            MPCConfig.from_dict(table)
        except ConfigError as exc:
            raise ConfigError(f"grid point {point_label(point)}: {exc}") from exc
        tables.append(table)
    return tables


def point_label(point: Mapping[str, Any]) -> str:
    """A short label: the last part of each key with its value (``horizon_steps=50
    gap_weight_1_m2=3``); ``base`` for a point without overrides."""
    return " ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in point.items()) or "base"


# ---------------------------------------------------------------------------- execution
def _init_worker(n_threads: int) -> None:
    """Cap a worker process's BLAS/OpenMP threads (the workers share the machine's cores)."""
    cap_threads(n_threads, None)


def _task(
    index: int,
    case: dict[str, Any],
    table: dict[str, Any],
    backend: str,
    duration_s: float | None,
    threads: int | None = None,
) -> tuple[int, dict[str, Any]]:
    """One case at one point: ``(point index, benchmarks.landing.run_case result)``."""
    if threads is not None:  # a Dask worker: cap in the task
        cap_threads(threads, None)
    res = landing.run_case(
        case, runs=(RUN,), backend=backend, duration_s=duration_s, controller=table
    )
    return index, res


def run_sweep(
    points: Sequence[Mapping[str, Any]],
    *,
    base: Mapping[str, Any] | None = None,
    n: int = 60,
    seed: int = 0,
    backend: str | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    duration_s: float | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Run the landing Monte-Carlo at every point; returns the payload (as ``sweep.json``).

    Parameters
    ----------
    points : sequence of mappings
        Dotted key -> value (`grid_points`).
    base : mapping, optional
        The ``[controller]`` table under every point (`benchmarks.landing.controller_table`).
    n, seed : int
        The cases (`benchmarks.landing.sample_cases`), the same at every point.
    backend : str, optional
        The QP backend; default: the table's ``backend``, else `DEFAULT_BACKEND`.
    workers : int
        Local processes (1: in this process); ignored with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:port``), or ``"local"``: a local Dask
        cluster of ``workers`` processes with one thread each, for this sweep.
    duration_s : float, optional
        A fixed scenario length (s) for every case (tests); default: the case's own.
    progress : bool
        A progress bar on stderr.

    Raises
    ------
    ConfigError
        For a point whose configuration is invalid (before anything runs).
    """
    from ship_model.errors import ConfigError

    t0 = time.perf_counter()
    meta = run_metadata(["dask", "distributed", "matplotlib"])
    base = dict(base or {})
    tables = point_tables(base, points)
    backends = [backend or str(t.get("backend", DEFAULT_BACKEND)) for t in tables]
    cases = landing.sample_cases(n, seed)
    for point, table in zip(points, tables[: len(tables) if cases else 0], strict=False):
        # a control period the plant cannot run at fails here, not in every run
        try:
            landing.build_case_scenario(cases[0], controller=table)
        except ConfigError as exc:
            raise ConfigError(f"grid point {point_label(point)}: {exc}") from exc
    tasks = [
        (i, case, tables[i], backends[i], duration_s) for i in range(len(tables)) for case in cases
    ]
    results, info = _execute(tasks, workers=workers, scheduler=scheduler, progress=progress)
    rows = []
    for i, (point, table) in enumerate(zip(points, tables, strict=True)):
        res = sorted(results[i], key=lambda r: int(r["case"]["index"]))
        configs = landing.pop_mpc_configs(res).get(RUN)
        rows.append(
            {
                "index": i,
                "label": point_label(point),
                "overrides": dict(point),
                "controller": table,
                "backend": backends[i],
                "mpc_config": configs,
                "summary": summarize_point(res),
                "cases": [
                    {"index": int(r["case"]["index"]), "seed": r["case"]["seed"], **r["runs"][RUN]}
                    for r in res
                ],
            }
        )
    _mark_fronts(rows)
    return {
        "benchmark": BENCHMARK,
        "metadata": {**note_commit_change(meta), "caps": _CAPS},
        "config": {
            "n": int(n),
            "seed": int(seed),
            "base_scenario": "paper",
            "run": RUN,
            "duration_s": duration_s,
            "controller": base,
            "grid": _axes_of(points),
            "cases": cases,
        },
        "executor": info,
        "points": rows,
        "wall_time_s": time.perf_counter() - t0,
    }


def _axes_of(points: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    axes: dict[str, list[Any]] = {}
    for p in points:
        for k, v in p.items():
            if v not in axes.setdefault(k, []):
                axes[k].append(v)
    return axes


def _execute(
    tasks: Sequence[tuple[Any, ...]],
    *,
    workers: int,
    scheduler: str | None,
    progress: bool,
) -> tuple[dict[int, list[dict[str, Any]]], dict[str, Any]]:
    """Run the tasks; returns the results per point index and a description of the executor."""
    from sim.progress import progress as progress_bar

    out: dict[int, list[dict[str, Any]]] = {}
    with progress_bar(
        total=len(tasks), desc="sweep", unit="run", enabled=None if progress else False
    ) as tq:
        bar = landing._Progress(tq)

        def done(item: tuple[int, dict[str, Any]]) -> None:
            index, res = item
            out.setdefault(index, []).append(res)
            bar.update(landing._failed(res))

        if scheduler == "local":
            _dask()
            from distributed import LocalCluster

            with LocalCluster(
                n_workers=max(1, workers), threads_per_worker=1, dashboard_address=None
            ) as cluster:
                info = {**_run_dask(tasks, cluster.scheduler_address, done), "cluster": "local"}
        elif scheduler:
            info = _run_dask(tasks, scheduler, done)
        elif workers <= 1:
            for t in tasks:
                done(_task(*t))
            info = {"executor": "serial", "workers": 1, "caps": _CAPS}
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(1,)
            ) as pool:
                futs = [pool.submit(_task, *t) for t in tasks]
                for fut in as_completed(futs):
                    done(fut.result())
            info = {
                "executor": "processes",
                "workers": int(workers),
                "start_method": "spawn",
                "threads_per_worker": 1,
            }
    return out, info


def _run_dask(
    tasks: Sequence[tuple[Any, ...]],
    address: str,
    done: Callable[[tuple[int, dict[str, Any]]], None],
) -> dict[str, Any]:
    Client, as_completed = _dask()
    with Client(address, timeout=30) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        futs = [
            client.submit(_task, *t, threads=1, pure=False, key=f"sweep-{t[0]}-{t[1]['index']}")
            for t in tasks
        ]
        for fut in as_completed(futs):
            done(fut.result())
    return {"executor": "dask", "scheduler": address, "workers": n_workers, "threads_per_task": 1}


def _dask() -> tuple[Any, Any]:
    """``distributed.Client`` and ``as_completed`` (the optional extra ``dask``)."""
    from ship_model.errors import ConfigError

    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ConfigError(
            f"--scheduler needs dask.distributed (pip install 'gantry-mpc[dask]'): {exc}"
        ) from exc
    return Client, as_completed


# ---------------------------------------------------------------------------- statistics
_pct = landing._pct  # n, p50, p95, max over the finite values


def summarize_point(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The statistics of one point over its cases (`benchmarks.landing.run_case` results).

    Touchdown, landing and cycle times over the cases that landed; the step times are each
    run's median and p99 of ``step()`` over the steps that solved a QP (``qp_step_time_us``
    of `benchmarks.landing`), summarised over the runs; ``qp_steps`` counts those steps.
    """
    rs = [r["runs"][RUN] for r in results]
    ok = [r for r in rs if "error" not in r]
    landed = [r for r in ok if r["landed"]]
    step = [r.get("qp_step_time_us") or {} for r in ok]
    early = int(sum(bool(r["early_contact"]) for r in ok))
    dropped = int(sum(bool(r["dropped_load"]) for r in ok))
    not_landed = len(ok) - len(landed)
    errors = len(rs) - len(ok)
    return {
        "runs": len(rs),
        "errors": errors,
        "not_landed": not_landed,
        "early_contacts": early,
        "dropped_loads": dropped,
        "not_released": int(sum(not r.get("released") for r in landed)),
        "feasible": errors == not_landed == early == dropped == 0 and len(rs) > 0,
        "abs_touchdown_rel_velocity_m_s": _pct(
            [abs(r["touchdown_rel_velocity_m_s"]) for r in landed]
        ),
        "landing_time_s": _pct([r["landing_time_s"] for r in landed]),
        "landing_time_ratio": _pct([r["landing_time_ratio"] for r in landed]),
        "cycle_time_s": _pct([r.get("cycle_time_s") for r in landed]),
        "step_median_us": _pct([s.get("median_us") for s in step]),
        "step_p99_us": _pct([s.get("p99_us") for s in step]),
        "qp_steps": int(sum(int(s.get("n", 0)) for s in step)),
    }


def pareto_front(objectives: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Which rows of ``objectives`` (shape ``(n, k)``, every column minimised) are on the
    Pareto front: no other row is <= in every column and < in one. Rows with a non-finite
    entry are not on it (nor do they beat any). Equal rows are all on it.

    Sorted once by the first column, then by the others: a row can only be beaten by one
    before it; each row is compared with the front found so far.
    """
    a = np.asarray(objectives, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"objectives: expected shape (n, k), got {a.shape}")
    on = np.zeros(a.shape[0], dtype=bool)
    finite = np.flatnonzero(np.all(np.isfinite(a), axis=1))
    order = finite[np.lexsort(a[finite].T[::-1])] if finite.size else finite
    front: list[int] = []
    for i in order:
        beaten = any(np.all(a[j] <= a[i]) and np.any(a[j] < a[i]) for j in front)
        if not beaten:
            front.append(int(i))
    on[front] = True
    return on


#: The fronts drawn: name -> the summary's x quantity (the y is p95 |v_td|).
FRONTS: dict[str, tuple[str, str]] = {
    "landing_time": ("landing_time_s", "median landing time (scenario start to first contact), s"),
    "cycle_time": ("cycle_time_s", "median cycle time (descent start to release), s"),
}


def _objectives(rows: Sequence[dict[str, Any]], x_key: str) -> np.ndarray:
    """``(p95 |v_td|, median x)`` per row; nan for a row not feasible (not on a front)."""
    out = np.full((len(rows), 2), math.nan)
    for i, r in enumerate(rows):
        s = r["summary"]
        v, x = s["abs_touchdown_rel_velocity_m_s"]["p95"], s[x_key]["p50"]
        if s["feasible"] and v is not None and x is not None:
            out[i] = (v, x)
    return out


def _mark_fronts(rows: list[dict[str, Any]]) -> None:
    for name, (key, _) in FRONTS.items():
        on = pareto_front(_objectives(rows, key))
        for r, flag in zip(rows, on, strict=True):
            r.setdefault("pareto", {})[name] = bool(flag)


# ---------------------------------------------------------------------------- report
_COLUMNS: tuple[tuple[str, Callable[[dict[str, Any]], Any], int], ...] = (
    ("abs v_td p50 m/s", lambda s: s["abs_touchdown_rel_velocity_m_s"]["p50"], 4),
    ("p95", lambda s: s["abs_touchdown_rel_velocity_m_s"]["p95"], 4),
    ("max", lambda s: s["abs_touchdown_rel_velocity_m_s"]["max"], 4),
    ("early contacts", lambda s: s["early_contacts"], 0),
    ("dropped loads", lambda s: s["dropped_loads"], 0),
    ("not landed", lambda s: s["not_landed"] + s["errors"], 0),
    ("landing time p50 s", lambda s: s["landing_time_s"]["p50"], 2),
    ("landing/optimal p50", lambda s: s["landing_time_ratio"]["p50"], 3),
    ("cycle time p50 s", lambda s: s["cycle_time_s"]["p50"], 2),
    ("step p50 us", lambda s: s["step_median_us"]["p50"], 0),
    ("step p99 us", lambda s: s["step_p99_us"]["p50"], 0),
)


def _cell(v: Any, nd: int) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _keys(payload: dict[str, Any]) -> list[str]:
    return list(payload["config"]["grid"])


def _front_mark(row: dict[str, Any]) -> str:
    marks = [n for n, on in row.get("pareto", {}).items() if on]
    return ", ".join(m.replace("_", " ") for m in marks) or "-"


def format_table(payload: dict[str, Any]) -> str:
    """The Markdown table: one row per point (its overrides, the statistics, its fronts)."""
    cfg, meta = payload["config"], payload["metadata"]
    keys = _keys(payload)
    head = ["#", *keys, *(c[0] for c in _COLUMNS), "Pareto front"]
    lines = [
        f"# Sweep: {len(payload['points'])} points x {cfg['n']} cases (seed {cfg['seed']}, the"
        f" same cases at every point; {payload['executor']['executor']},"
        f" {payload['executor'].get('workers')} workers; commit {meta.get('git_commit')})",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in payload["points"]:
        s = r["summary"]
        cells = [str(r["index"]), *(str(r["overrides"].get(k, "-")) for k in keys)]
        cells += [_cell(fn(s), nd) for _, fn, nd in _COLUMNS]
        cells.append(_front_mark(r))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "abs v_td: |touchdown relative velocity| over the cases that landed; step: each run's"
        " median / p99 of step() wall time over the steps that solved a QP, median over the"
        " runs (depends on the machine's load). Pareto front: not beaten in both p95 abs v_td"
        " and median landing (cycle) time by another point whose every case landed without"
        " early contact or dropped load.",
    ]
    return "\n".join(lines)


def write_csv(payload: dict[str, Any], path: Path) -> None:
    """The table as CSV (full precision; empty cells for missing values)."""
    keys = _keys(payload)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        ["index", *keys, *(c[0] for c in _COLUMNS), "pareto_landing_time", "pareto_cycle_time"]
    )
    for r in payload["points"]:
        s = r["summary"]
        vals = [fn(s) for _, fn, _ in _COLUMNS]
        w.writerow(
            [r["index"], *(r["overrides"].get(k, "") for k in keys)]
            + ["" if v is None else v for v in vals]
            + [int(r["pareto"]["landing_time"]), int(r["pareto"]["cycle_time"])]
        )
    path.write_text(buf.getvalue())


def write_pareto_plot(payload: dict[str, Any], path: Path) -> None:
    """`pareto_figure` saved as a PNG (off-screen)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = pareto_figure(payload)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def pareto_figure(payload: dict[str, Any]) -> Any:
    """The Pareto plot of a sweep (a matplotlib figure): p95 |touchdown rel. velocity| against
    median landing time and median cycle time (two panels), step time as the colour; each
    front's points ringed, joined and labelled, the others numbered; points with a failed
    case drawn as crosses."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    rows = payload["points"]
    step = np.array([r["summary"]["step_median_us"]["p50"] or math.nan for r in rows], dtype=float)
    finite = step[np.isfinite(step)]
    norm = Normalize(
        vmin=float(finite.min()) if finite.size else 0.0,
        vmax=float(finite.max()) if finite.size else 1.0,
    )
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2), sharey=True)
    sc = None
    for ax, (name, (key, xlabel)) in zip(axes, FRONTS.items(), strict=True):
        xs, ys, feas = [], [], []
        for r in rows:
            s = r["summary"]
            xs.append(s[key]["p50"] if s[key]["p50"] is not None else math.nan)
            ys.append(
                s["abs_touchdown_rel_velocity_m_s"]["p95"]
                if s["abs_touchdown_rel_velocity_m_s"]["p95"] is not None
                else math.nan
            )
            feas.append(s["feasible"])
        x, y, ok = np.array(xs, float), np.array(ys, float), np.array(feas, bool)
        sc = ax.scatter(
            x[ok], y[ok], c=step[ok], cmap="viridis", norm=norm, s=70, zorder=3, edgecolors="none"
        )
        if (~ok).any():
            ax.scatter(
                x[~ok], y[~ok], c=step[~ok], cmap="viridis", norm=norm, marker="X", s=80,
                zorder=3, label="a case failed (early contact, dropped or not landed)",
            )  # fmt: skip
        on = np.array([r["pareto"][name] for r in rows], bool)
        if on.any():
            idx = np.flatnonzero(on)[np.argsort(x[on])]
            ax.plot(x[idx], y[idx], "k--", lw=0.8, zorder=2)
            ax.scatter(
                x[on], y[on], s=190, facecolors="none", edgecolors="crimson", lw=1.6, zorder=4,
                label="Pareto front",
            )  # fmt: skip
        drawn = np.isfinite(x) & np.isfinite(y)
        mid = 0.5 * (np.min(x[drawn]) + np.max(x[drawn])) if drawn.any() else 0.0
        for i, r in enumerate(rows):
            if not drawn[i]:
                continue
            text = f"{r['index']}: {r['label']}" if on[i] else str(r["index"])
            right = bool(x[i] > mid)  # labels of the right half to the left of their point
            ax.annotate(
                text, (x[i], y[i]), xytext=(-8 if right else 8, 7), textcoords="offset points",
                ha="right" if right else "left", fontsize=8 if on[i] else 7,
                color="crimson" if on[i] else "0.3",
            )  # fmt: skip
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
        ax.margins(x=0.15, y=0.12)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
    axes[0].set_ylabel("p95 |touchdown relative velocity| (container minus deck), m/s")
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes, shrink=0.9, pad=0.02)
        cb.set_label("step() median over the QP steps, us (median over the runs)")
    cfg = payload["config"]
    fig.suptitle(
        f"MPC sweep: {len(rows)} points x {cfg['n']} Monte-Carlo cases (seed {cfg['seed']},"
        " the same cases at every point)\ndown and to the left is better"
    )
    return fig


def write_outputs(payload: dict[str, Any], out_dir: Path, plot: bool = True) -> list[Path]:
    """``sweep.json``, ``sweep.md``, ``sweep.csv`` and (``plot``) ``sweep_pareto.png`` in
    ``out_dir``; returns their paths."""
    from sim.serialize import json_safe

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "sweep.json", out_dir / "sweep.md", out_dir / "sweep.csv"]
    write_json(paths[0], json_safe(payload))
    text = format_table(payload)
    write_csv(payload, paths[2])
    if plot:
        paths.append(out_dir / "sweep_pareto.png")
        write_pareto_plot(payload, paths[3])
        text += f"\n\n![Pareto plot]({paths[3].name})\n"
    paths[1].write_text(text + "\n")
    return paths


# ---------------------------------------------------------------------------- CLI
def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog or "python -m benchmarks.sweep",
        description="The landing Monte-Carlo of benchmarks.landing at every point of a grid of "
        "MPC configurations (the same cases at every point); a table and a Pareto plot.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        required=True,
        metavar="KEY=V1,V2,...",
        help="one axis of the grid: a dotted key of the MPC's configuration and its values, "
        "e.g. weights.gap_weight_1_m2=3,10,30 (repeatable; the points are the product)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="the base configuration: a TOML file with a [controller] table, or an MPCConfig "
        "file (default: the scenario's controller)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="overrides",
        metavar="KEY=VALUE",
        help="a dotted key over --config at every point (repeatable)",
    )
    p.add_argument("--n", type=int, default=60, help="Monte-Carlo cases per point")
    p.add_argument("--seed", type=int, default=0, help="seed of the cases")
    p.add_argument(
        "--backend",
        default=None,
        choices=list(BACKENDS),
        help=f"QP backend (default: the configuration's, else {DEFAULT_BACKEND})",
    )
    p.add_argument("--workers", type=int, default=2, help="local processes (1: in this process)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="run on Dask: a scheduler's address (tcp://host:port), or 'local' for a local "
        "Dask cluster of --workers processes (default: local processes without Dask)",
    )
    p.add_argument("--out", type=Path, default=Path("out/sweep"), help="output folder")
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="fixed scenario length, s (smoke tests; default: each case's own)",
    )
    p.add_argument("--no-plot", action="store_true", help="no Pareto plot (no matplotlib needed)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _check_output(out: Path) -> None:
    """The output folder can be created and written to (before the run)."""
    out.mkdir(parents=True, exist_ok=True)
    probe = out / ".sweep-write-test"
    probe.write_text("")
    probe.unlink()


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Run the sweep; returns the exit code (2 for a bad grid, configuration or output)."""
    from ship_model.errors import ConfigError

    parser = build_parser(prog)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if args.n < 1:
        parser.error(f"--n: {args.n} cases; allowed: >= 1")
    if args.workers < 1:
        parser.error(f"--workers: {args.workers}; allowed: >= 1")
    scheduler = args.scheduler
    try:
        base = landing.controller_table(args.config, args.overrides)
        points = grid_points(parse_grid(args.grid))
        point_tables(base, points)
        if scheduler:
            _dask()
        if not args.no_plot:
            import matplotlib  # noqa: F401
    except ConfigError as exc:
        parser.error(str(exc))
    except ImportError as exc:
        parser.error(f"the Pareto plot needs matplotlib (pip install 'gantry-mpc[plot]', or "
                     f"--no-plot): {exc}")  # fmt: skip
    try:
        _check_output(args.out)
    except OSError as exc:
        parser.error(f"--out {os.fspath(args.out)!r}: cannot write there: {exc}")
    try:
        payload = run_sweep(
            points,
            base=base,
            n=args.n,
            seed=args.seed,
            backend=args.backend,
            workers=args.workers,
            scheduler=scheduler,
            duration_s=args.duration_s,
            progress=not args.quiet and sys.stderr.isatty(),
        )
    except ConfigError as exc:
        parser.error(str(exc))
    paths = write_outputs(payload, args.out, plot=not args.no_plot)
    print(format_table(payload))
    print(f"\nwrote {', '.join(os.fspath(p) for p in paths)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
