"""Write notebooks/02_mpc_tuning.ipynb (unexecuted; CI executes it with nbmake).

Usage::

    python tools/make_notebook_02.py [--out notebooks/02_mpc_tuning.ipynb]

The notebook sweeps the MPC's horizon, sample time and weights on one closed-loop landing and
plots landing quality against solve time. It holds no logic: the runs are
`benchmarks.landing.tuning_sweep` (closed loop of `sim`, metrics of `sim.metrics`).
"""

from __future__ import annotations

import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:  # also under ``python -m tools.make_notebook_02``
    sys.path.insert(0, str(TOOLS))

import _notebook  # noqa: E402

CELLS: list[tuple[str, str]] = [
    (
        "md",
        """# 02 - Tuning the landing MPC: horizon, sample time and weights

What a control designer looks at before choosing `horizon_steps`, `dt_s` and the weights of
`controller.MPCConfig`: the quality of the landing (touchdown relative velocity, landing time
against the time-optimal descent, steps that needed slack) against the compute it costs (the
wall time of `step()` and of the QP alone, median and p99, on this machine).

Every point is one closed-loop landing of `sim` (nonlinear roll and heave plant, drive lag and
dead time, elastic ropes, noisy sensors with dropouts) with the DAQP backend, run by
`benchmarks.landing.tuning_sweep`. **CI runs it small** (a 6 m descent on the paper's ship,
12 s per run); set `START_HEIGHT_M = 15.0`, `DURATION_S = 30.0` for the paper's full landing,
and use `python -m benchmarks.landing` for distributions over many cases and
`python -m benchmarks.solve_time` for timing statistics worth quoting (one run's timings on a
shared 2-core machine are noisy).""",
    ),
    (
        "code",
        """%matplotlib inline
import dataclasses
import sys
from pathlib import Path

import matplotlib.pyplot as plt

try:
    from benchmarks.landing import tuning_sweep
except ImportError:  # benchmarks/ is a folder of the repository, not an installed package
    sys.path.insert(0, str(Path.cwd().parent))
    from benchmarks.landing import tuning_sweep
from sim import load_scenario

START_HEIGHT_M = 6.0
DURATION_S = 12.0
base = load_scenario("paper")
scenario = base.replace(
    container=dataclasses.replace(base.container, start_height_m=START_HEIGHT_M),
    sim=dataclasses.replace(base.sim, duration_s=DURATION_S),
)


def show(rows, title):
    print(title)
    print(f"{'run':<28s} {'|v_td| m/s':>10s} {'t/t_opt':>8s} {'slack':>6s} "
          f"{'step med us':>12s} {'step p99 us':>12s} {'solve med us':>13s}")
    for r in rows:
        if not r["landed"]:
            print(f"{r['label']:<28s} did not land within {DURATION_S:g} s")
            continue
        print(f"{r['label']:<28s} {r['abs_touchdown_rel_velocity_m_s']:10.4f} "
              f"{r['landing_time_ratio']:8.3f} {r['slack_steps']:6d} {r['step_median_us']:12.0f} "
              f"{r['step_p99_us']:12.0f} {r['solve_median_us']:13.0f}")""",
    ),
    (
        "md",
        """## Horizon

The control period stays at the scenario's 0.05 s; the horizon grows from 0.5 s to 4 s. A
horizon shorter than the braking distance leaves the planning to the DARE terminal cost (the
unconstrained infinite-horizon cost), which knows neither the speed limit nor the envelope: the
plan then needs slack near the deck.""",
    ),
    (
        "code",
        """horizon_rows = tuning_sweep(
    scenario, [{"horizon_steps": n, "label": f"N={n} ({0.05 * n:.1f} s)"} for n in (10, 20, 40, 80)]
)
show(horizon_rows, "horizon sweep, dt = 0.05 s")""",
    ),
    (
        "md",
        """## Sample time

The horizon stays at 3 s; the sample time (the controller's period, so also the plant's
control period in `sim`) goes from 0.05 s to 0.2 s, so `N` falls from 60 to 15. Longer samples
make the QP smaller and the steps rarer, at the price of a coarser plan and a later reaction to
the measured gap.""",
    ),
    (
        "code",
        """dt_rows = tuning_sweep(
    scenario,
    [{"dt_s": dt, "horizon_steps": round(3.0 / dt), "label": f"dt={dt:g} s, N={round(3.0 / dt)}"}
     for dt in (0.05, 0.1, 0.2)],
)
show(dt_rows, "sample-time sweep, horizon 3 s")""",
    ),
    (
        "md",
        """## Weights

At `N = 40`, `dt = 0.05 s`: the relative-velocity weight `w_v` and the jerk weight `w_j`
(`[weights]`). The approach envelope (`[landing] touchdown_speed_m_s`, `envelope_gain_1_s`)
bounds the closing speed whatever the weights, so they shape the approach more than the contact
itself.""",
    ),
    (
        "code",
        """weight_variants = [
    {"horizon_steps": 40, "label": "default", "controller": {}},
    {"horizon_steps": 40, "label": "w_v = 0.1",
     "controller": {"weights": {"relative_velocity_weight_s2_m2": 0.1}}},
    {"horizon_steps": 40, "label": "w_v = 10",
     "controller": {"weights": {"relative_velocity_weight_s2_m2": 10.0}}},
    {"horizon_steps": 40, "label": "w_j = 0.5",
     "controller": {"weights": {"jerk_weight_s6_m2": 0.5}}},
    {"horizon_steps": 40, "label": "v_touch = 0.04 m/s",
     "controller": {"landing": {"touchdown_speed_m_s": 0.04}}},
]
weight_rows = tuning_sweep(scenario, weight_variants)
show(weight_rows, "weight sweep, N = 40, dt = 0.05 s")""",
    ),
    (
        "md",
        """## The trade-off

Landing quality against the median wall time of `step()`: each point is one configuration
above. Down and to the left is better; the horizontal line is the issue's target for the
touchdown velocity (p95 <= 0.03 m/s over the Monte-Carlo).""",
    ),
    (
        "code",
        """groups = {"horizon": horizon_rows, "sample time": dt_rows, "weights": weight_rows}
fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
for (name, rows), marker in zip(groups.items(), "osD", strict=True):
    x = [r["step_median_us"] for r in rows]
    v = [r["abs_touchdown_rel_velocity_m_s"] for r in rows]
    axs[0].scatter(x, v, marker=marker, label=name)
    axs[1].scatter(x, [r["landing_time_ratio"] for r in rows], marker=marker, label=name)
    for r in rows:
        axs[0].annotate(r["label"], (r["step_median_us"], r["abs_touchdown_rel_velocity_m_s"]),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
        axs[1].annotate(r["label"], (r["step_median_us"], r["landing_time_ratio"]),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
axs[0].axhline(0.03, ls="--", c="k", lw=0.8)
axs[0].set(xscale="log", xlabel="step() median, us", ylabel="|touchdown rel. velocity|, m/s")
axs[1].set(xscale="log", xlabel="step() median, us", ylabel="landing time / time-optimal")
n = [r["horizon_steps"] for r in horizon_rows]
axs[2].plot(n, [r["step_median_us"] for r in horizon_rows], "o-", label="step() median")
axs[2].plot(n, [r["step_p99_us"] for r in horizon_rows], "s--", label="step() p99")
axs[2].plot(n, [r["solve_median_us"] for r in horizon_rows], "^-", label="QP solve median")
axs[2].set(xscale="log", yscale="log", xlabel="horizon N (steps of 0.05 s)", ylabel="us")
axs[2].set_xticks(n, [str(v) for v in n])
axs[2].minorticks_off()
for ax in axs:
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
fig.suptitle(f"MPC tuning on a {START_HEIGHT_M:g} m descent (paper scenario, DAQP backend)")
fig.tight_layout()""",
    ),
    (
        "md",
        """**Reading it.** Printed above, on this small case: short horizons (0.5-1 s, shorter
than the 2.5 s braking from full speed) still land softly, because the envelope is re-planned
every step, but their plans need slack on many steps (the `slack` column) and the descent is
no faster; from about 2 s on the slack is rare and a longer horizon buys nothing more on the
landing, while the step time grows with `N` (the condensed QP is dense, `3N` variables). A
longer sample time at a fixed horizon makes the QP smaller and cheaper. A large `w_v` fights
the pull of the gap target: the container hovers above the rolling deck and may not land
within the run (a `nan` row); `v_touch` trades touchdown speed for landing time. The timings of
single runs on a shared machine are noisy (see the p99 column); quote
`python -m benchmarks.solve_time`.""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/02_mpc_tuning.ipynb``)."""
    _notebook.main(CELLS, "02_mpc_tuning.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
