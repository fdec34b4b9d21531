"""Write notebooks/04_transfer_tradeoff.ipynb (unexecuted; CI executes it with nbmake).

Usage::

    python tools/make_notebook_04.py [--out notebooks/04_transfer_tradeoff.ipynb]

The notebook shows the load transfer's trade-off: its duration against the roll it causes,
per strategy of ``landing.transfer_strategy``, with the model's roll period off by -10 %, 0
and +10 %, on the linear roll (`benchmarks.transfer_shaping.tradeoff_curves`) and in a few
closed-loop landings on a calm ship and in swell (`benchmarks.transfer_shaping.land`). It
holds no logic: the curves, the runs and the plot are `benchmarks.transfer_shaping`'s.
"""

from __future__ import annotations

import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:  # also under ``python -m tools.make_notebook_04``
    sys.path.insert(0, str(TOOLS))

import _notebook  # noqa: E402

CELLS: list[tuple[str, str]] = [
    (
        "md",
        """# 04 - The load transfer: crane time against the roll it causes

After touchdown the hoist hands the container's weight to the ship. The weight moves the
ship's static heel by `D`; taken off at once it leaves a free roll of `|D|` about the new
heel, the roll the transfer *causes* (`sim.metrics`: the run's roll minus a free twin's that
never landed). Shaping the transfer cancels that roll at the cost of crane time:

* `instant`: the whole weight at once;
* `ramp`: a linear ramp of `k` roll periods (`|sin x / x|`, `x = pi k`);
* `zv`: two steps half a period apart (zero vibration); `zvd`: three over one period
  (zero vibration and derivative: robust to an error in the period);
* `bangbang`: the time-optimal transfer with no caused roll. While the box sits on the deck
  the rope may take weight back: with the deck's share `u` of the weight in `[0, 1]` the
  shortest profile is `u = 1` on `[0, T/6)`, `0` on `[T/6, T/3)`, `1` from `T/3`; no transfer
  with zero caused roll is shorter than `T/3` (in the controller the deck keeps at least
  `landing.transfer_deck_share_min`, 40 %, of the weight: 0.41 `T`);
* `auto` (the default): the shortest *monotone* two steps that leave a budget `f` of an
  instant transfer's roll (`landing.caused_roll_fraction_max`, 0.25): `t = (T/pi) acos(f)`
  (0.42 `T`), damping-corrected;
* `min_time`: the bang-bang shortened to the same budget (`controller.transfer.min_time_steps`:
  0.285 `T` with nothing kept on the deck, 0.339 `T` with 40 %);
* `timed`: a ramp timed against the roll already present, which it may cancel
  at the price of causing roll of its own.

The controller plans on its model's period; the curves show what each strategy causes when
that period is off by -10 % (dotted), 0 (solid) and +10 % (dashed). By superposition the
caused roll does not depend on the roll already present (swell, a free roll), so the same
curves hold in swell; the closed-loop runs below check it.""",
    ),
    (
        "code",
        """%matplotlib inline
from IPython.display import Markdown

from benchmarks import transfer_shaping as ts

curves = ts.tradeoff_curves()
rows = [
    (c["strategy"], c["period_error"], c["duration_periods"][0], c["caused_fraction"][0])
    for c in curves
    if len(c["duration_periods"]) == 1
]
Markdown(
    "| strategy | model period error | duration / T | caused / instant |\\n|---|---|---|---|\\n"
    + "\\n".join(f"| {s} | {e:+.0%} | {d:.3f} | {f:.3f} |" for s, e, d, f in rows)
)""",
    ),
    (
        "md",
        """The bang-bang profiles against ZV and the monotone two steps with the model's period off
(`benchmarks.transfer_shaping.robustness_table`; caused roll as a fraction of an instant
transfer's, the model's period `T_model/T_true - 1` off by each column's error):""",
    ),
    (
        "code",
        """Markdown(ts.robustness_markdown(ts.robustness_table()))""",
    ),
    (
        "md",
        """## Closed loop

A few landings of the MPC in the simulator (`sim.closed_loop.run`: nonlinear GZ, quadratic
damping, the hoist drive and the force loop), on the paper scenario's calm ship and in swell,
with the model's period right. **CI runs it small** (`RUNS`); `python -m
benchmarks.transfer_shaping` runs every strategy, case and period error.""",
    ),
    (
        "code",
        """RUNS = [
    ("paper_calm", "auto"),
    ("paper_calm", "bangbang"),
    ("swell", "auto"),
    ("paper_calm", "instant"),
]
runs = [ts.land((case, strategy, 0.0, 0), stop_after_contact_s=30.0) for case, strategy in RUNS]
Markdown(
    "| case | strategy | transfer s | caused roll deg | caused / heel change |\\n"
    + "|---|---|---|---|---|\\n"
    + "\\n".join(
        f"| {r['case']} | {r['strategy']} | {r['transfer_duration_s']:.2f} |"
        f" {r['caused_roll_deg']:.3f} | {r['caused_roll_fraction']:.2f} |"
        for r in runs
    )
)""",
    ),
    (
        "code",
        """fig = ts.tradeoff_figure(curves, runs)""",
    ),
    (
        "md",
        """**Reading it.** Down and to the left is better; the grey lines are the issue's targets
(caused roll at most 25 % of an instant transfer's, transfer at most half a period). On the
linear roll the bang-bang takes a third of a period where ZV takes half, and a model period
off by -10 %/+10 % makes it cause 0.176/0.187 of an instant transfer's roll (ZV 0.156 at
either). `min_time` at `f = 0.25` takes 0.285 of a period, against 0.42 for `auto`'s two
monotone steps at the same budget, which it matches off the period (0.385/0.105 against
0.375/0.121). ZVD takes a whole period and causes 0.024. In the closed loop the force loop
adds about a second after the last step, and the plant's damping takes a little off every
caused roll.""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/04_transfer_tradeoff.ipynb``)."""
    _notebook.main(CELLS, "04_transfer_tradeoff.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
