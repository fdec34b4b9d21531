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
        """**Reading it.** Three cases say little; the 60-case sweep
`gantry-mpc sweep --grid horizon_steps=50,100 --grid weights.gap_weight_1_m2=3,10,30 --n 60`
(seed 0, 2 cores) gave, with no early contact and no dropped load at any point:

| N | w_g | p95 abs v_td m/s | max | landing p50 s | landing / optimal | cycle p50 s | step p50 us |
|---|---|---|---|---|---|---|---|
| 50 | 3 | 0.0320 | 0.0390 | 13.72 | 1.244 | 29.73 | 387 |
| 50 | 10 | 0.0297 | 0.0541 | 13.53 | 1.220 | 28.30 | 292 |
| 50 | 30 | 0.0340 | 0.0551 | 13.09 | 1.205 | 28.85 | 410 |
| 100 | 3 | 0.0291 | 0.0389 | 13.72 | 1.243 | 29.57 | 999 |
| 100 | 10 | 0.0281 | 0.0459 | 13.46 | 1.223 | 29.45 | 1292 |
| 100 | 30 | 0.0414 | 0.0559 | 13.06 | 1.194 | 28.00 | 1346 |

The gap weight `w_g` pulls the container down: from 3 to 30 the median landing comes 0.6 s
sooner (1.24 to 1.19-1.21 times the time-optimal descent) and the hardest touchdowns get harder
(max 0.039 to 0.055 m/s); the default 10 is on both fronts with `N = 100` and has the lowest
p95 (0.028 m/s). Doubling the horizon from 2.5 s to 5 s lowers the p95 by 1-3 mm/s at
`w_g` = 3 and 10, not at 30, and costs 2.6 to 4.4 times the step time (the condensed QP is
dense, `N + 2` variables). The cycle time adds the transfer of the load, timed to the roll,
to the landing: its medians (28.0-29.7 s) do not follow the landing times, and its front
differs. The step times were measured on a shared machine (the colour is a relative
measure); quote `python -m benchmarks.solve_time` for timing. For long horizons,
`[solver] daqp_move_blocks` makes the QP smaller; on the 200-case Monte-Carlo it made the
hardest touchdowns harder (controller/README.md §2): sweep it
(`--grid solver.daqp_move_blocks=0,20`) on your own cases before using it.""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/02_mpc_tuning.ipynb``)."""
    _notebook.main(CELLS, "02_mpc_tuning.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
