"""Speed of the plant alone: the reference Python kernel against the compiled one.

``python -m benchmarks.plant_speed [--scenario paper] [--out results.json]`` steps the plant of
a scenario over its whole duration (descent at 1 m/s for 12 s, then hold; contact and the
scenario's other gantries and swell included) in control periods, as the closed loop does,
and prints the wall time and the real-time factor (simulated seconds per wall second) of each
kernel. The compiled kernel is warmed up first (numba's cache loaded).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sim.plant import build_plant, initial_state, kernel
from sim.plant_jit import RECORD_ROWS, compiled_kernel
from sim.scenario import load_scenario


def _refs(n: int, dt_s: float) -> np.ndarray:
    return np.where(np.arange(n) * dt_s < 12.0, -1.0, 0.0)


def measure(name: str) -> dict[str, float]:
    """Wall time (s) and real-time factor of each kernel over the scenario's duration."""
    sc = load_scenario(name)
    P = build_plant(sc)
    spc = sc.sim.steps_per_control
    n = (P.n_steps // spc) * spc
    refs = _refs(n, P.dt_s)
    x0 = initial_state(sc, P).vector()
    out: dict[str, float] = {"simulated_s": n * P.dt_s}

    rk4 = kernel(P).rk4
    t0 = time.perf_counter()
    x = list(x0)
    for k in range(n):
        x = rk4(x, k, float(refs[k]))
    out["python_wall_s"] = time.perf_counter() - t0

    kern = compiled_kernel(P)
    rec = np.zeros((len(RECORD_ROWS), n + 1))
    kern.advance(np.array(x0), 0, refs[:spc], rec, n + 1)  # warm-up
    t0 = time.perf_counter()
    xa = np.array(x0)
    k = 0
    for j in range(0, n, spc):
        k, _ = kern.advance(xa, k, refs[j : j + spc], rec, n + 1)
    out["compiled_wall_s"] = time.perf_counter() - t0
    for key in ("python", "compiled"):
        out[f"{key}_real_time_factor"] = out["simulated_s"] / out[f"{key}_wall_s"]
    out["max_state_difference"] = float(np.max(np.abs(np.array(x) - xa)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--out", default=None, help="write the figures as JSON")
    args = ap.parse_args(argv)
    r = measure(args.scenario)
    print(
        f"{args.scenario}: {r['simulated_s']:.0f} s simulated; python {r['python_wall_s']:.2f} s "
        f"({r['python_real_time_factor']:.0f}x real time), compiled {r['compiled_wall_s']:.3f} s "
        f"({r['compiled_real_time_factor']:.0f}x); max state difference "
        f"{r['max_state_difference']:.3g}"
    )
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump({"schema": 1, "scenario": args.scenario, **r}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
