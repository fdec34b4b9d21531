"""Record the replay traces of ``tests/data/replay/`` (see `sim.replay`).

The cases: the four bundled scenarios with each QP backend (the scenario's duration); every
single fault of the fault campaign (`benchmarks.faults.FAULTS`, not the combinations nor the
deck scanner's) on the paper scenario with the default backend (the campaign's 50 s); and the
wave filter (``estimator.wave_period_s`` at the swell's peak period) on the swell scenario
and on the laser drift seen with the inclinometer. Each trace holds the
measurements that reached the MPC and its commands; ``tests/controller/test_replay.py`` feeds
the measurements to a fresh controller and compares.

The script re-runs itself with `sim.replay.BLAS_ENV` set before numpy loads, so that the traces
are recorded with the kernels the replay pins. Run it when the controller's behaviour is meant
to change (and say so in the commit), or when the pinned package versions change; never to make
a refactor's replay pass::

    python tools/make_replay_traces.py [--out tests/data/replay] [--cases NAME ...]
"""

from __future__ import annotations

import argparse
import copy
import importlib.resources
import os
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

#: `sim.replay.BLAS_ENV` (checked against it in `main`), set before numpy is imported.
_BLAS_ENV = {"OPENBLAS_CORETYPE": "Haswell"}
if __name__ == "__main__" and any(os.environ.get(k) != v for k, v in _BLAS_ENV.items()):
    os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **_BLAS_ENV})

from benchmarks.faults import FAULTS, apply_patch  # noqa: E402
from controller.config import BACKENDS  # noqa: E402
from sim.replay import BLAS_ENV, blas_pinned, record, save_trace  # noqa: E402
from sim.scenario import list_scenarios  # noqa: E402

#: Length of the fault cases (s): the fault campaign's default run.
FAULT_DURATION_S = 50.0
#: Scenario the single faults are recorded on.
FAULT_SCENARIO = "paper"


def _bundled(name: str) -> dict[str, Any]:
    text = importlib.resources.files("sim.scenarios").joinpath(f"{name}.toml").read_text()
    return tomllib.loads(text)


def cases() -> dict[str, dict[str, Any]]:
    """Trace name -> scenario document."""
    out: dict[str, dict[str, Any]] = {}
    for sc in list_scenarios():
        for backend in BACKENDS:
            doc = copy.deepcopy(_bundled(sc))
            doc.setdefault("controller", {})["backend"] = backend
            out[f"{sc}_{backend}"] = doc
    for fault in FAULTS:
        # the deck scanner's faults: the controller does not read the scan yet, so their
        # traces would record the fault-free run again
        if fault.combined or fault.name == "none" or fault.scanner:
            continue
        doc = apply_patch(_bundled(FAULT_SCENARIO), fault.patch)
        doc.setdefault("sim", {})["duration_s"] = FAULT_DURATION_S
        out[f"fault_{fault.name}"] = doc
    # the wave filter (off by default): the swell at its peak period, and the drift monitor's
    # laser-free reference filter of the wave filter's kind
    swell = _bundled("swell")
    wave = {"estimator": {"wave_period_s": float(swell["swell"]["peak_period_s"])}}
    doc = copy.deepcopy(swell)
    doc.setdefault("controller", {}).update(copy.deepcopy(wave))
    out["swell_wave"] = doc
    drift = next(f for f in FAULTS if f.name == "gap_bias_drift_incl")
    doc = apply_patch(_bundled("swell"), drift.patch)
    doc.setdefault("sim", {})["duration_s"] = FAULT_DURATION_S
    doc.setdefault("controller", {}).update(copy.deepcopy(wave))
    out["fault_gap_bias_drift_incl_wave"] = doc
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "tests" / "data" / "replay"))
    parser.add_argument("--cases", nargs="*", help="only these trace names")
    args = parser.parse_args(argv)
    assert BLAS_ENV == _BLAS_ENV, "keep _BLAS_ENV equal to sim.replay.BLAS_ENV"
    why = blas_pinned()
    if why is not None:
        parser.error(f"cannot record bitwise-replayable traces here: {why}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = cases()
    if args.cases:
        unknown = sorted(set(args.cases) - set(todo))
        if unknown:
            parser.error(f"unknown case(s) {unknown}; known: {sorted(todo)}")
        todo = {k: v for k, v in todo.items() if k in args.cases}
    for name, doc in todo.items():
        t0 = time.perf_counter()
        trace = record(doc, name)
        path = out / f"{name}.npz"
        save_trace(trace, path)
        print(
            f"{name}: {trace.n_steps} steps, {path.stat().st_size / 1024:.0f} KiB, "
            f"{time.perf_counter() - t0:.1f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
