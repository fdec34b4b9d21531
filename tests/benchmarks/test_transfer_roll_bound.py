"""The least free roll a load transfer can leave (`benchmarks.landing._best_transfer_roll_deg`).

Two checks: the function reads the plant's state at the start of the transfer as its docstring
says (a result built by hand), and the physics it rests on holds against an independent
integration of the linear roll: no monotone transfer of a heel change ``D`` over up to one
period leaves less than ``max(0, a - |D|)`` of a free roll of amplitude ``a``, and the best
timed ramp comes close to that.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks import landing  # noqa: E402
from controller.interface import Phase  # noqa: E402

_DEG = math.pi / 180.0


def _result(
    heel_deg: float,
    rate_deg_s: float,
    rope_fraction: float,
    hanging_deg: float,
    loaded_deg: float,
    period_s: float,
    weight_n: float = 3.0e5,
) -> SimpleNamespace:
    """A closed-loop result whose transfer starts at plant step 2 with the given state."""
    n = 5
    heel = np.full(n, 9.0)  # other steps: nonsense, must not be read
    rate = np.full(n, 9.0)
    rope = np.full(n, weight_n)
    heel[2], rate[2], rope[2] = heel_deg * _DEG, rate_deg_s * _DEG, rope_fraction * weight_n
    phases = [int(Phase.APPROACH), int(Phase.TOUCHDOWN), int(Phase.LOAD_TRANSFER)]
    return SimpleNamespace(
        series={"heel_rad": heel, "roll_rate_rad_s": rate, "rope_force_n": rope},
        ticks={"phase": np.array(phases), "step": np.array([0, 1, 2])},
        info={"roll_period_s": period_s, "hanging_static_heel_final_deg": hanging_deg},
        metrics=SimpleNamespace(static_heel_final_deg=loaded_deg),
    )


def test_the_bound_reads_the_state_at_the_start_of_the_transfer() -> None:
    # container hanging at 0.2 deg, on deck 1.2 deg (D = 1 deg); 10 % already on deck at the
    # transfer start: equilibrium then 0.3 deg, 0.9 deg still to come
    period = 15.0
    w = 2.0 * math.pi / period
    heel, rate = 1.1, 0.6 * w  # 0.8 deg from the equilibrium; rate/w 0.6 deg
    res = _result(heel, rate, 0.9, 0.2, 1.2, period)
    out = landing._best_transfer_roll_deg(res, weight_n=3.0e5)
    assert out is not None
    assert out["transfer_heel_change_deg"] == pytest.approx(0.9, rel=1e-9)
    assert out["free_roll_at_transfer_deg"] == pytest.approx(math.hypot(0.8, 0.6), rel=1e-9)
    assert out["best_transfer_roll_deg"] == pytest.approx(0.1, abs=1e-9)
    # a smaller load cannot take out a roll larger than its heel change
    res = _result(3.0, 0.0, 1.0, 0.0, -0.5, period)
    out = landing._best_transfer_roll_deg(res, weight_n=3.0e5)
    assert out is not None
    assert out["best_transfer_roll_deg"] == pytest.approx(3.0 - 0.5, rel=1e-9)
    # no transfer phase, or no hanging heel in the result: nothing to say
    res.ticks["phase"] = np.array([int(Phase.APPROACH)] * 3)
    assert landing._best_transfer_roll_deg(res, weight_n=3.0e5) is None
    res = _result(1.0, 0.0, 1.0, 0.0, 1.0, period)
    del res.info["hanging_static_heel_final_deg"]
    assert landing._best_transfer_roll_deg(res, weight_n=3.0e5) is None


def _residual_after_ramp(
    a: float, phase: float, change: float, start_s: float, length_s: float, w: float
) -> float:
    """Free-roll amplitude about the new equilibrium after a linear ramp (integrated).

    ``x'' = -w^2 (x - change*f(t))`` with ``f`` 0 before ``start_s``, rising linearly to 1 over
    ``length_s`` (a step if 0), integrated piecewise (no kink inside a piece).
    """
    y = np.array([a * math.cos(phase), -a * w * math.sin(phase)])

    def piece(y0: np.ndarray, t0: float, t1: float, f: Callable[[float], float]) -> np.ndarray:
        if t1 <= t0:
            return y0
        sol = solve_ivp(
            lambda t, y: [y[1], -(w**2) * (y[0] - change * f(t))],
            (t0, t1),
            y0,
            method="DOP853",
            rtol=1e-9,
            atol=1e-11,
        )
        return sol.y[:, -1]

    y = piece(y, 0.0, start_s, lambda t: 0.0)
    y = piece(y, start_s, start_s + length_s, lambda t: (t - start_s) / length_s)
    return math.hypot(y[0] - change, y[1] / w)


@pytest.mark.parametrize(("a", "change"), [(1.0, 0.4), (0.3, 1.0), (0.8, -0.5), (0.5, 0.5)])
def test_no_ramp_leaves_less_than_the_bound_and_the_best_comes_close(
    a: float, change: float
) -> None:
    w = 2.0 * math.pi / 12.0
    period = 2.0 * math.pi / w
    bound = max(0.0, a - abs(change))
    rng = np.random.default_rng(1)
    for _ in range(30):
        phase = rng.uniform(0.0, 2.0 * math.pi)
        start = rng.uniform(0.0, period)
        length = rng.uniform(0.0, period)
        r = _residual_after_ramp(a, phase, change, start, length, w)
        assert r >= bound - 1e-7  # no ramp beats the bound
    # the best ramp for one phase (a coarse grid of starts and lengths, then a local search)
    # approaches it
    phase = 0.7
    grid = [(s, ln) for s in np.linspace(0.0, period, 9) for ln in np.linspace(0.0, period, 5)]
    x0 = min(grid, key=lambda g: _residual_after_ramp(a, phase, change, g[0], g[1], w))
    opt = minimize(
        lambda g: _residual_after_ramp(a, phase, change, g[0] % period, abs(g[1]), w),
        x0,
        method="Nelder-Mead",
        options={"xatol": 1e-3, "fatol": 1e-5, "maxfev": 150},
    )
    best = float(opt.fun)
    assert best >= bound - 1e-7
    assert best <= bound + 1e-3
