"""The landing MPC in closed loop with its own linear model: B-354, 36 t, 2 deg of heel.

``python -m benchmarks.linear_landing [--landings 3] [--horizon 50] [--out results.json]``

B-354 (the bundled ship), a 36 t container landed at 40 % of the breadth from the centreline
(y = +8.8 m, to port, on the hatch covers 13.5 m above the keel), starting 10 m above the landing
surface, the ship released from an initial heel of 2 deg. The plant is the controller's own
linearisation of the ship (``ship_model`` via `controller.LandingMPC`, both operating points) in
continuous time (exact ZOH on 10 sub-steps per control period), plus what the controller does
not model: the deck contact, elastic ropes that hand the container's weight to the deck, the
moment and the sinkage of that weight, and sensor noise (laser 3 mm, encoder 1 mm and 5 mm/s,
load cell 500 N; seeded).

Printed per backend: touchdown relative velocity (container minus deck at first contact), the
landing time (first contact) against the time-optimal descent of the same height under the
hoist's speed and acceleration limits, the minimum true gap while the controller was in its
approach phase, and the wall time of ``step()`` (median / p99 / max, after the first step) over
all ticks and over the approach, with the thread's own CPU time (its max shows what the
controller costs when the OS preempts the process on a shared machine).
"""

from __future__ import annotations

from benchmarks.common import cap_threads  # first: the thread caps apply before numpy loads

_CAPS = cap_threads(2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.common import run_metadata, summarize, write_json  # noqa: E402
from controller import LandingMPC, LandingPoint, Measurement, MPCConfig, Phase  # noqa: E402
from controller.mpc import LandingModel  # noqa: E402
from controller.prediction import zoh  # noqa: E402
from ship_model import load_ship  # noqa: E402

__all__ = ["LinearPlant", "land", "main", "time_optimal_descent_s"]

SHIP = "b354"
MASS_KG = 36000.0
BREADTH_FRACTION = 0.4
X_M, Z_M = 70.0, 13.5  # amidships-ish, hatch-cover top above the keel
WATER_LEVEL_M = -2.5
START_HEIGHT_M = 10.0
INITIAL_HEEL_DEG = 2.0
ROPE_STIFFNESS_N_M = 1.0e7


class LinearPlant:
    """The controller's linear model as the plant, with contact, ropes and noise (docstring)."""

    def __init__(self, model: LandingModel, cfg: MPCConfig, *, seed: int, substeps: int = 10):
        self.model = model
        op = model.before
        self.c = op.deck_slope_m_rad
        self.y_m = op.moment_arm_m
        self.deck0 = op.deck_height_m
        self.heel0 = op.heel_rad
        self.sink = model.deck_sinkage_m_n
        self.weight = model.weight_n
        h = cfg.dt_s / substeps
        self.h, self.substeps = h, substeps
        self.Ar, self.Br = zoh(np.asarray(op.roll.A), np.asarray(op.roll.B), h)
        tau = cfg.hoist.drive_lag_s
        self.Ah, self.Bh = zoh(np.array([[0.0, 1.0], [0.0, -1.0 / tau]]), [[0.0], [1.0 / tau]], h)
        self.roll = np.array([math.radians(INITIAL_HEEL_DEG) - self.heel0, 0.0])
        self.w_deck = 0.0
        self.hoist = np.array([self.deck_m() + START_HEIGHT_M, 0.0])
        self.t_s = 0.0
        self.contact_time_s = math.nan
        self.contact_vrel_m_s = math.nan
        self.rng = np.random.default_rng(seed)

    def deck_m(self) -> float:
        return self.deck0 + self.c * self.roll[0] - self.sink * self.w_deck

    def advance(self, speed_ref_m_s: float) -> float:
        """One control period; returns the smallest rope-end-minus-deck gap within it."""
        g_min = math.inf
        for _ in range(self.substeps):
            self.roll = self.Ar @ self.roll + self.Br[:, 0] * (-self.w_deck * self.y_m)
            self.hoist = self.Ah @ self.hoist + self.Bh[:, 0] * speed_ref_m_s
            self.t_s += self.h
            gap = self.hoist[0] - self.deck_m()
            if math.isnan(self.contact_time_s) and gap <= 0.0:
                self.contact_time_s = self.t_s
                self.contact_vrel_m_s = self.hoist[1] - self.c * self.roll[1]
            w = ROPE_STIFFNESS_N_M * (self.deck_m() - self.hoist[0])
            self.w_deck = min(max(w, 0.0), self.weight)
            g_min = min(g_min, gap)
        return g_min

    def measure(self) -> Measurement:
        n = self.rng.normal(size=4)
        deck = self.deck_m()
        container = max(self.hoist[0], deck) if self.w_deck > 0.0 else self.hoist[0]
        return Measurement(
            time_s=self.t_s,
            gap_m=container - deck + 0.003 * n[0],
            hoist_position_m=self.hoist[0] + 0.001 * n[1],
            hoist_speed_m_s=self.hoist[1] + 0.005 * n[2],
            rope_force_n=self.weight - self.w_deck + 500.0 * n[3],
        )


def time_optimal_descent_s(height_m: float, cfg: MPCConfig) -> float:
    """Rest-to-rest descent of ``height_m`` at the speed and acceleration limits (s)."""
    v, a = cfg.hoist.max_lowering_speed_m_s, cfg.hoist.max_acceleration_m_s2
    return height_m / v + v / a if height_m > v * v / a else 2.0 * math.sqrt(height_m / a)


def land(mpc: LandingMPC, seed: int, after_release_s: float = 10.0) -> dict[str, Any]:
    """One closed-loop landing; the per-step timings and the landing metrics."""
    cfg = mpc.config
    plant = LinearPlant(mpc.model, cfg, seed=seed)
    mpc.reset()
    wall, cpu, phase = [], [], []
    min_gap_approach = math.inf
    t_release = math.nan
    for _ in range(int(120.0 / cfg.dt_s)):
        m = plant.measure()
        c0 = time.thread_time()
        w0 = time.perf_counter()
        cmd = mpc.step(m)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.thread_time() - c0)
        phase.append(int(cmd.phase))
        g = plant.advance(cmd.hoist_speed_ref_m_s)
        if cmd.phase == Phase.APPROACH:
            min_gap_approach = min(min_gap_approach, g)
        if cmd.phase == Phase.RELEASED and math.isnan(t_release):
            t_release = plant.t_s
        if plant.t_s > t_release + after_release_s:
            break
    t_opt = time_optimal_descent_s(START_HEIGHT_M, cfg)
    ph = np.asarray(phase[1:])
    return {
        "seed": seed,
        "touchdown_rel_velocity_m_s": plant.contact_vrel_m_s,
        "landing_time_s": plant.contact_time_s,
        "time_optimal_s": t_opt,
        "landing_time_ratio": plant.contact_time_s / t_opt,
        "min_gap_approach_m": min_gap_approach,
        "released_s": t_release,
        "wall_s": np.asarray(wall[1:]),
        "cpu_s": np.asarray(cpu[1:]),
        "approach": ph == int(Phase.APPROACH),
    }


#: The QP backends compared.
BACKENDS = ("daqp", "osqp")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from controller.config import HORIZON_STEPS_RANGE
    from sim.cli import BENCH_EXIT_CODES, HelpFormatter, check_output_path, int_in

    lo, hi = HORIZON_STEPS_RANGE
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.linear_landing",
        description=__doc__.split("\n\n")[0].rstrip(".")
        + ". Prints a table per backend; --out also writes the results as JSON.",
        formatter_class=HelpFormatter,
        epilog=BENCH_EXIT_CODES,
    )
    p.add_argument(
        "--landings", type=int_in(1, 1000), default=3, help="landings per backend (seeds 0..)"
    )
    p.add_argument(
        "--horizon",
        type=int_in(lo, hi, unit="steps"),
        default=50,
        help=f"horizon N (steps of dt = 0.1 s), in [{lo}, {hi}]",
    )
    p.add_argument(
        "--out", metavar="OUT.json", help="write the results as JSON to this file (default: none)"
    )
    args = p.parse_args(argv)
    if args.out:
        check_output_path(args.out, "--out", make_parents=True)

    ship = load_ship(SHIP)
    y_m = BREADTH_FRACTION * float(ship.breadth_m)
    point = LandingPoint(x_m=X_M, y_m=y_m, z_m=Z_M, mass_kg=MASS_KG, water_level_m=WATER_LEVEL_M)
    print(
        f"Linear closed loop: {SHIP}, {MASS_KG / 1000:.0f} t at y = {y_m:.1f} m "
        f"({BREADTH_FRACTION:.0%} of B), {START_HEIGHT_M:.0f} m above the landing surface, "
        f"initial heel {INITIAL_HEEL_DEG:.0f} deg, N = {args.horizon}"
    )
    config = {
        "args": vars(args),
        "ship": SHIP,
        "landing_point": dataclasses.asdict(point),
        "mpc": {b: MPCConfig(backend=b, horizon_steps=args.horizon).to_dict() for b in BACKENDS},
    }
    meta = run_metadata(seed=0, config=config)  # the landings' seeds are 0 .. landings - 1
    results: dict[str, Any] = {"metadata": meta, "thread_caps": _CAPS, "backends": {}}
    for backend in BACKENDS:
        cfg = MPCConfig(backend=backend, horizon_steps=args.horizon)
        mpc = LandingMPC(ship, point, cfg)
        runs = [land(mpc, seed) for seed in range(args.landings)]
        wall = np.concatenate([r["wall_s"] for r in runs])
        cpu = np.concatenate([r["cpu_s"] for r in runs])
        app = np.concatenate([r["approach"] for r in runs])
        landing = [{k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in runs]
        timing = {
            "step_wall_all": summarize(wall),
            "step_wall_approach": summarize(wall[app]),
            "step_cpu_all": summarize(cpu),
        }
        results["backends"][backend] = {"landings": landing, "timing": timing}
        print(f"\n[{backend}] (dt = {cfg.dt_s:g} s, horizon {cfg.horizon_s:g} s)")
        print("  seed  touchdown v_rel  landing time  time-optimal  ratio  min gap (approach)")
        for r in landing:
            print(
                f"  {r['seed']:4d}  {r['touchdown_rel_velocity_m_s']:+13.4f} m/s"
                f"  {r['landing_time_s']:9.2f} s  {r['time_optimal_s']:9.2f} s"
                f"  {r['landing_time_ratio']:5.2f}  {r['min_gap_approach_m']:+.4f} m"
            )
        for name, key in (
            ("step() wall, all ticks", "step_wall_all"),
            ("step() wall, approach ", "step_wall_approach"),
            ("step() thread CPU, all", "step_cpu_all"),
        ):
            s = timing[key]
            print(
                f"  {name}: median {s['median_us']:7.1f} us  p99 {s['p99_us']:7.1f} us"
                f"  max {s['max_us']:8.1f} us  (n = {s['n']})"
            )
    if args.out:
        write_json(args.out, results)
        print(f"\nwrote {args.out}")
    return results


if __name__ == "__main__":
    from sim.cli import run_guarded

    sys.exit(run_guarded(main, prog="python -m benchmarks.linear_landing"))
