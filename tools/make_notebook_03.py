"""Write notebooks/03_closed_loop.ipynb (unexecuted; CI executes it with nbmake).

Usage::

    python tools/make_notebook_03.py [--out notebooks/03_closed_loop.ipynb]

One landing end to end: the paper's scenario in `sim` with the landing MPC, the run's metrics,
`sim.plot.plot_result`, the touchdown and the load transfer up close, the step times, and the
static-method baseline on the same scenario. Only imports from the packages and plots.
"""

from __future__ import annotations

import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:  # also under ``python -m tools.make_notebook_03``
    sys.path.insert(0, str(TOOLS))

import _notebook  # noqa: E402

CELLS: list[tuple[str, str]] = [
    (
        "md",
        """# 03 - One landing, end to end

The paper's case (Krata, Szpytko & Weintrit 2012) in the closed-loop simulator: B-354, a 36 t
40 ft container landed 8.8 m to port (40 % of the breadth) on the hatch covers, the ship still
rolling 1.5 deg from the previous lift. The plant is of higher fidelity than the controller's
model (nonlinear GZ roll and heave, drive lag and dead time, elastic ropes, deck contact), the
sensors are noisy, late and drop out. The controller is `controller.LandingMPC`, built by
`sim.make_controller("mpc", scenario)` from what the scenario tells it (the booked ship, the
landing point, the hoist limits); the DAQP backend keeps the run short.

Phases: **approach** (the QP plans the hoist speed against the predicted deck), **touchdown**
(follow the deck until the ropes unload), **load transfer** (the rope force ramps down over one
roll period so that the ship is not set rolling), **released**.""",
    ),
    (
        "code",
        """%matplotlib inline
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from controller import Phase
from sim import load_scenario, make_controller, run
from sim.plot import plot_result

DURATION_S = 60.0
base = load_scenario("paper")
scenario = base.replace(
    controller={**base.controller, "backend": "daqp"},
    sim=dataclasses.replace(base.sim, duration_s=DURATION_S),
)
mpc = make_controller("mpc", scenario)
result = run(scenario, mpc, controller_name="mpc")
m = result.metrics
print(f"horizon {mpc.config.horizon_steps} steps of {mpc.config.dt_s:g} s, "
      f"backend {mpc.config.backend}")
for key in ("touchdown_rel_velocity_m_s", "landing_time_s", "time_optimal_s",
            "landing_time_ratio", "min_gap_m", "early_contact", "dropped_load",
            "transferred", "transfer_time_s", "residual_roll_deg", "static_heel_final_deg",
            "command_violations", "fallback_steps"):
    print(f"{key:<30s} {getattr(m, key)}")
print("statuses:", m.status_counts)""",
    ),
    (
        "md",
        """## The whole run

`sim.plot.plot_result`: heights, gap (symmetric-log scale: the last decimetres are visible),
relative velocity with the touchdown marked, the speed command against the drum speed, heel
against the final static heel, and the rope and contact forces. The shading is the controller's
phase.""",
    ),
    ("code", """fig = plot_result(result)"""),
    (
        "md",
        """## Touchdown up close

Two seconds either side of the first contact: the true gap, what the laser reported, and the
relative velocity (container minus deck). The approach envelope lets the closing speed fall
towards `v_touch` (0.02 m/s) as the gap closes.""",
    ),
    (
        "code",
        """s, tk = result.series, result.ticks
t = s["t_s"]
t_c = m.landing_time_s
win = (t > t_c - 2.0) & (t < t_c + 2.0)
twin = (tk["t_s"] > t_c - 2.0) & (tk["t_s"] < t_c + 2.0)
fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
axs[0].plot(t[win], 100 * s["gap_m"][win], label="true gap")
axs[0].plot(tk["t_s"][twin], 100 * tk["gap_meas_m"][twin], ".", ms=3, label="laser gap")
axs[0].axvline(t_c, c="k", lw=0.8)
axs[0].set(ylabel="gap, cm")
axs[0].legend()
axs[1].plot(t[win], s["rel_velocity_m_s"][win], label="relative velocity")
axs[1].plot(t[win], s["deck_v_m_s"][win], label="deck velocity")
axs[1].axvline(t_c, c="k", lw=0.8)
axs[1].axhline(-0.02, ls="--", c="grey", lw=0.8, label="-v_touch")
axs[1].set(xlabel="time, s", ylabel="m/s")
axs[1].legend()
for ax in axs:
    ax.grid(True, alpha=0.3)
fig.suptitle(f"touchdown at {t_c:.2f} s, relative velocity {m.touchdown_rel_velocity_m_s:+.4f} m/s")
fig.tight_layout()""",
    ),
    (
        "md",
        """## Load transfer and residual roll

The rope force from touchdown to release, and the heel about the static heel with the
container on board. The residual roll is the largest deviation over one roll period after the
load is on the deck (`sim.metrics`); with the 1.5 deg roll left from the previous lift part of
it is that roll, not the transfer.""",
    ),
    (
        "code",
        """phase = tk["phase"]
k0 = np.flatnonzero(phase >= int(Phase.TOUCHDOWN))
t_td = tk["t_s"][k0[0]] if k0.size else t_c
sel = t >= t_td - 2.0
fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
axs[0].plot(t[sel], s["rope_force_n"][sel] / 1e3, label="rope")
axs[0].plot(t[sel], s["contact_force_n"][sel] / 1e3, label="contact")
axs[0].set(ylabel="force, kN")
axs[0].legend()
axs[1].plot(t[sel], np.degrees(s["heel_rad"][sel]) - m.static_heel_final_deg)
axs[1].axhline(0.0, c="k", lw=0.8)
if m.transferred:
    axs[1].axvline(m.transfer_time_s, ls="--", c="C2", label="load on deck")
    axs[1].legend()
axs[1].set(xlabel="time, s", ylabel="heel - final static heel, deg")
for ax in axs:
    ax.grid(True, alpha=0.3)
fig.suptitle(f"residual roll {m.residual_roll_deg:.3f} deg over {m.residual_roll_window_s:.1f} s")
fig.tight_layout()""",
    ),
    (
        "md",
        """## Step times

The wall time of every `step()` as the simulator measured it, and of the QP solve alone, over
the approach (the steps that solved a QP). Times of one run on a shared machine; the benchmark
`python -m benchmarks.solve_time` gives the statistics.""",
    ),
    (
        "code",
        """qp = tk["solve_time_s"] > 0.0
qp[0] = False  # the first step initialises the estimator and solves cold
fig, ax = plt.subplots(figsize=(9, 3.5))
bins = np.logspace(0.5, 5, 60)
ax.hist(1e6 * tk["wall_time_s"][qp], bins=bins, alpha=0.6, label="step()")
ax.hist(1e6 * tk["solve_time_s"][qp], bins=bins, alpha=0.6, label="QP solve")
ax.set(xscale="log", xlabel="us", ylabel="steps")
ax.legend()
ax.grid(True, alpha=0.3)
print(f"step() median {1e6 * np.median(tk['wall_time_s'][qp]):.0f} us, "
      f"p99 {1e6 * np.percentile(tk['wall_time_s'][qp], 99):.0f} us over {qp.sum()} QP steps")""",
    ),
    (
        "md",
        """## Against the static method

The conventional method the paper criticises (`sim.StaticBaseline`): the landing height is
computed once from the static heel with the container on board, the hoist brakes to creep speed
above it and creeps until the load cell sees the rope unload. Same scenario, same seed.""",
    ),
    (
        "code",
        """static = run(scenario, make_controller("static", scenario), controller_name="static")
print(f"{'':<22s} {'MPC':>10s} {'static':>10s}")
for key in ("touchdown_rel_velocity_m_s", "landing_time_s", "landing_time_ratio",
            "residual_roll_deg", "peak_contact_force_n"):
    a, b = getattr(m, key), getattr(static.metrics, key)
    print(f"{key:<28s} {a:10.4g} {b:10.4g}")
fig, ax = plt.subplots(figsize=(9, 3.5))
for res in (result, static):
    ax.plot(res.series["t_s"], res.series["gap_m"], label=res.controller)
ax.set(yscale="symlog", xlabel="time, s", ylabel="gap, m", xlim=(0, DURATION_S))
ax.legend()
ax.grid(True, alpha=0.3)""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/03_closed_loop.ipynb``)."""
    _notebook.main(CELLS, "03_closed_loop.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
