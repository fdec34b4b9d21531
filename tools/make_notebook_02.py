"""Write notebooks/02_mpc_tuning.ipynb (unexecuted; CI executes it with nbmake).

Usage::

    python tools/make_notebook_02.py [--out notebooks/02_mpc_tuning.ipynb]

The notebook runs the designer's sweep (`benchmarks.sweep`: the landing Monte-Carlo of
`benchmarks.landing` at every point of a grid of MPC configurations) at a small size and shows
its table and Pareto plot. It holds no logic: the grid, the runs, the statistics and the plot
are `benchmarks.sweep`'s.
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
        """# 02 - Tuning the landing MPC on the Monte-Carlo

A control designer chooses `horizon_steps`, `dt_s` and the weights of `controller.MPCConfig`
from a distribution of landings, not from one: the same seeded cases of
`benchmarks.landing` (ship loading and roll period, initial roll, container mass and position,
start height, swell, plant-versus-model mismatch, sensor noise) at every point of a grid, so
that two points differ by their configuration alone. Per point: the p95 of the touchdown
relative velocity, the early contacts and dropped loads, the median landing time (and its ratio
to the time-optimal descent), the median cycle time (descent start to the spreader's release)
and the step time of `step()`; then the points that no other beats in both touchdown speed and
time (the Pareto front).

This is `benchmarks.sweep`, the same as the command line

```bash
gantry-mpc sweep --grid horizon_steps=20,50 --grid weights.gap_weight_1_m2=3,30 --n 60
```

(or `python -m benchmarks.sweep ...`, with `--config mpc.toml` for a base configuration and
`--scheduler tcp://...` for a Dask cluster). **CI runs it small**: `N_CASES` cases per point;
a p95 over three cases is their maximum. Set `N_CASES = 60` or more for a choice worth making
(some ten minutes per point on two cores).""",
    ),
    (
        "code",
        """%matplotlib inline
from IPython.display import Markdown

from benchmarks import sweep

N_CASES = 3
GRID = ["horizon_steps=20,50", "weights.gap_weight_1_m2=3,30"]

points = sweep.grid_points(sweep.parse_grid(GRID))
points""",
    ),
    (
        "md",
        """## The runs

Every point's cases run the MPC with the scenario's control period (0.05 s, so `N = 20` is a
1 s horizon and `N = 50` 2.5 s) on the DAQP backend, each case for its own length: the
descent, the transfer of the load to the ship and the release.""",
    ),
    (
        "code",
        """payload = sweep.run_sweep(points, n=N_CASES, seed=0, workers=2)
Markdown(sweep.format_table(payload))""",
    ),
    (
        "md",
        """## The trade-off

Down and to the left is better: the p95 touchdown speed against the median landing time
(left) and the median cycle time (right), the step time as the colour; the front's points are
ringed and labelled. A point with a failed case (early contact, dropped load, not landed) is a
cross and stays off the front.""",
    ),
    (
        "code",
        """fig = sweep.pareto_figure(payload)""",
    ),
    (
        "md",
        """**Reading it.** The gap weight `w_g` pulls the container down: a light one
(`gap_weight_1_m2 = 3`) descends later and slower, a heavy one (30) sooner and harder; the
approach envelope (`[landing] touchdown_speed_m_s`, `envelope_gain_1_s`) bounds the closing
speed whatever the weights, so the weights shape the approach more than the contact itself.
A longer horizon costs step time (the condensed QP is dense, `N + 2` variables) and, past the
braking distance from full speed (about 2.5 s), buys little on the landing. The cycle time adds
the load transfer, one roll period long, to the landing: it spreads the points less than the
landing time does. The step times of runs on a shared machine are noisy; quote
`python -m benchmarks.solve_time` for timing. For long horizons, `[solver] daqp_move_blocks`
makes the QP smaller; on the 200-case Monte-Carlo it made the hardest touchdowns harder
(controller/README.md §2): sweep it (`--grid solver.daqp_move_blocks=0,20`) on your own cases
before using it.""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/02_mpc_tuning.ipynb``)."""
    _notebook.main(CELLS, "02_mpc_tuning.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
