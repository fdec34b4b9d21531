"""Write the bundled bay plans of ``sim/plans/`` (`sim.bayplan`): deterministic, seeded.

``python tools/make_bay_plans.py`` writes

* ``b354_40m_2c.toml``: 40 moves on B-354 with 2 cranes;
* ``b354_200m_3c.toml``: 200 moves on B-354 with 3 cranes.

How a plan is made (so that the ship's heel stays plausible):

* nine 40 ft bays along the hatch covers, 13 m apart from x = 20 m to 124 m, and eight rows
  2.5 m apart across the breadth (|y| <= 8.75 m, a box's side 1.22 m further out, inside the
  22 m breadth); each crane works a contiguous group of bays (5 and 4, or 3, 3 and 3);
* the first third of a crane's bays (at least one) hold boxes at the start, ``PRESTOW_TIERS``
  tiers on the hatch covers, that it discharges top tier first; it loads the others tier by
  tier (every load bay's tier 1, then tier 2...), up to ``MAX_TIERS``;
* a crane alternates: two of every five of its moves are discharges while it has boxes left;
* the cranes' moves are drawn in turn, and each move takes, among the free slots of its tier
  (a load) or the boxes of its top tier (a discharge), the row that brings the ship's running
  transverse moment ``sum(m*y)`` closest to zero, as a stowage planner balances the list;
* masses: loads uniform in [8, 32] t, the boxes on board at the start uniform in [8, 30] t,
  rounded to 0.1 t (``numpy.random.default_rng(seed)``);
* crane ``k`` may start its first move at ``30*k`` s (``earliest_s``), the rest at 0 (as soon
  as the crane is ready).

The boxes on board at the start are part of the ship's initial condition (her displacement,
KG and TCG as booked); a discharge takes its box's mass off at its slot.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

BAYS_X_M: tuple[float, ...] = tuple(20.0 + 13.0 * i for i in range(9))
ROWS_Y_M: tuple[float, ...] = (-8.75, -6.25, -3.75, -1.25, 1.25, 3.75, 6.25, 8.75)
PRESTOW_TIERS = 4
MAX_TIERS = 6
#: name -> (moves, cranes, seed)
PLANS: dict[str, tuple[int, int, int]] = {
    "b354_40m_2c": (40, 2, 40),
    "b354_200m_3c": (200, 3, 200),
}
CRANE_NAMES = ("QC1", "QC2", "QC3", "QC4", "QC5")


def _groups(n_bays: int, n_cranes: int) -> list[list[int]]:
    """Contiguous bay groups, the larger first."""
    sizes = [n_bays // n_cranes + (1 if k < n_bays % n_cranes else 0) for k in range(n_cranes)]
    out, i = [], 0
    for s in sizes:
        out.append(list(range(i, i + s)))
        i += s
    return out


class _CraneWork:
    """One crane's bays, its boxes to discharge and its next load slots."""

    def __init__(self, bays: list[int], rng: np.random.Generator) -> None:
        n_dis = max(1, len(bays) // 3)
        self.dis_bays, self.load_bays = bays[:n_dis], bays[n_dis:]
        #: (bay, tier) -> {row: mass_t} of the boxes on board at the start
        self.stacks = {
            (b, t): {r: round(float(rng.uniform(8.0, 30.0)), 1) for r in range(len(ROWS_Y_M))}
            for b in self.dis_bays
            for t in range(1, PRESTOW_TIERS + 1)
        }
        self.load_tier = 1
        self.free = {b: set(range(len(ROWS_Y_M))) for b in self.load_bays}

    def discharge_left(self) -> bool:
        return any(self.stacks.values())

    def next_discharge(self, moment_t_m: float) -> tuple[int, int, int, float]:
        """(bay, tier, row, mass) of the best box of the highest tier still on board."""
        t_top = max(t for (_, t), rows in self.stacks.items() if rows)
        cands = [
            (b, r, m) for (b, t), rows in self.stacks.items() if t == t_top for r, m in rows.items()
        ]
        b, r, m = min(cands, key=lambda c: (abs(moment_t_m - c[2] * ROWS_Y_M[c[1]]), c[0], c[1]))
        del self.stacks[(b, t_top)][r]
        return b, t_top, r, m

    def next_load(self, moment_t_m: float, mass_t: float) -> tuple[int, int, int] | None:
        """(bay, tier, row) of the best free slot in the current tier (None: the bays are full)."""
        if not any(self.free.values()):
            if self.load_tier >= MAX_TIERS:
                return None
            self.load_tier += 1
            self.free = {b: set(range(len(ROWS_Y_M))) for b in self.load_bays}
        cands = [(b, r) for b, rows in self.free.items() for r in rows]
        b, r = min(cands, key=lambda c: (abs(moment_t_m + mass_t * ROWS_Y_M[c[1]]), c[0], c[1]))
        self.free[b].discard(r)
        return b, self.load_tier, r


def make_plan(n_moves: int, n_cranes: int, seed: int) -> list[dict[str, object]]:
    """The moves of a plan, in plan order (module docstring)."""
    rng = np.random.default_rng(seed)
    works = [_CraneWork(g, rng) for g in _groups(len(BAYS_X_M), n_cranes)]
    per_crane = [
        n_moves // n_cranes + (1 if k < n_moves % n_cranes else 0) for k in range(n_cranes)
    ]
    done = [0] * n_cranes
    moment = 0.0
    moves: list[dict[str, object]] = []
    while len(moves) < n_moves:
        for k, w in enumerate(works):
            if done[k] >= per_crane[k]:
                continue
            discharge = done[k] % 5 in (1, 3) and w.discharge_left()
            if discharge:
                b, t, r, m = w.next_discharge(moment)
                moment -= m * ROWS_Y_M[r]
                kind = "discharge"
            else:
                m = round(float(rng.uniform(8.0, 32.0)), 1)
                slot = w.next_load(moment, m)
                if slot is None:
                    raise ValueError(f"crane {k}: its load bays are full")
                b, t, r = slot
                moment += m * ROWS_Y_M[r]
                kind = "load"
            moves.append(
                {
                    "crane": CRANE_NAMES[k],
                    "x_m": BAYS_X_M[b],
                    "y_m": ROWS_Y_M[r],
                    "tier": t,
                    "mass_t": m,
                    "kind": kind,
                    "earliest_s": 30.0 * k if done[k] == 0 else 0.0,
                }
            )
            done[k] += 1
    return moves


def _value(v: object) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return f"{v:g}" if math.isfinite(v) and v != int(v) else f"{v:.1f}"
    return str(v)


def plan_text(name: str, n_moves: int, n_cranes: int, seed: int) -> str:
    """The plan file's TOML text."""
    moves = make_plan(n_moves, n_cranes, seed)
    n_dis = sum(m["kind"] == "discharge" for m in moves)
    lines = [
        f"# {n_moves} moves on B-354 with {n_cranes} cranes ({n_moves - n_dis} loads, {n_dis} "
        "discharges).",
        f"# Written by tools/make_bay_plans.py (seed {seed}); the format is in sim/bayplan.py.",
        "",
        "[plan]",
        f'name = "{name}"',
        f'description = "B-354, {n_moves} moves ({n_moves - n_dis} loads, {n_dis} discharges), '
        f'{n_cranes} cranes"',
        'scenario = "paper"',
        "hatch_cover_height_m = 13.5",
        f"max_tiers = {MAX_TIERS}",
        "inclinometer = true",
        "settle_s = 25.0",
        "",
    ]
    for k in range(n_cranes):
        lines += [
            "[[crane]]",
            f'name = "{CRANE_NAMES[k]}"',
            "trolley_speed_m_s = 4.0",
            "outreach_m = 30.0",
            "hoist_speed_m_s = 1.5",
            "lift_height_m = 20.0",
            "quay_time_s = 20.0",
            "lock_time_s = 10.0",
            "gantry_speed_m_s = 0.75",
            "lift_ramp_s = 2.0",
            "",
        ]
    lines += ["[sequence]", "moves = ["]
    for m in moves:
        body = ", ".join(f"{k} = {_value(v)}" for k, v in m.items())
        lines.append(f"    {{ {body} }},")
    lines.append("]")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    parser.add_argument("--out-dir", type=Path, default=root / "sim" / "plans")
    args = parser.parse_args()
    for name, (n, c, seed) in PLANS.items():
        path = args.out_dir / f"{name}.toml"
        path.write_text(plan_text(name, n, c, seed), encoding="utf-8")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
