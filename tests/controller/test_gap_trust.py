"""The laser's trust in the estimate (`GapTrustMonitor`): the plan's cautious height shift."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from controller.config import MPCConfig
from controller.interface import StepFlag
from controller.monitors import (
    GAP_TRUST_CLIP_M,
    GAP_TRUST_LATENCY_TOLERANCE_S,
    GAP_TRUST_SIGMA,
    GAP_TRUST_TIME_CONSTANT_S,
    GapTrustMonitor,
)

DT_S = 0.05


def _shifts(residual_m: np.ndarray, closing_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    mon = GapTrustMonitor(MPCConfig())
    shifts, flags = [], []
    for k, r in enumerate(residual_m):
        flags.append(mon.update(residual_m=float(r), closing_m_s=closing_m_s, time_s=k * DT_S))
        shifts.append(mon.shift_m)
    return np.array(shifts), np.array(flags)


def _oracle(residual_m: np.ndarray, closing_m_s: float) -> np.ndarray:
    """scipy's first-order average of the clipped residuals, the allowance in closed form."""
    a = DT_S / GAP_TRUST_TIME_CONSTANT_S
    r = np.clip(residual_m, -GAP_TRUST_CLIP_M, GAP_TRUST_CLIP_M)
    avg = scipy.signal.lfilter([a], [1.0, a - 1.0], r, zi=[(1.0 - a) * r[0]])[0]
    noise = MPCConfig().estimator.gap_noise_m
    allowance = np.full(r.size, GAP_TRUST_SIGMA * noise * math.sqrt(a / (2.0 - a)))
    allowance[0] = GAP_TRUST_SIGMA * noise  # (the first residual alone)
    allowance += GAP_TRUST_LATENCY_TOLERANCE_S * abs(closing_m_s)
    return np.minimum(0.0, avg + allowance)


@pytest.mark.parametrize("closing_m_s", [0.0, 0.5])
def test_a_laser_reading_short_shifts_the_plan_by_its_average(closing_m_s: float) -> None:
    t = np.arange(200) * DT_S
    residual = np.where(t > 2.0, -0.03 * (t - 2.0), 0.0)  # the deck rising beyond the estimate
    residual[150] = -1.0  # one spurious short return: clipped
    shifts, flags = _shifts(residual, closing_m_s)
    np.testing.assert_allclose(shifts, _oracle(residual, closing_m_s), rtol=0, atol=1e-12)
    assert shifts[-1] < -0.09  # (it follows the residual, clipped at 0.1 m)
    assert np.all((flags == int(StepFlag.GAP_UNTRUSTED)) == (shifts < 0.0))


def test_a_laser_reading_long_or_within_its_noise_shifts_nothing() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(400) * DT_S
    noise = 0.5 * MPCConfig().estimator.gap_noise_m
    assert np.all(_shifts(0.02 * t, 0.0)[0] == 0.0)  # one-sided
    assert np.all(_shifts(rng.normal(0.0, noise, t.size), 0.0)[0] >= -1e-3)


def test_a_dropout_keeps_the_shift_and_reset_forgets_it() -> None:
    mon = GapTrustMonitor(MPCConfig())
    for k in range(20):
        mon.update(residual_m=-0.05, closing_m_s=0.0, time_s=k * DT_S)
    held = mon.shift_m
    assert held < -0.04
    assert mon.update(residual_m=math.nan, closing_m_s=0.0, time_s=1.0) == int(
        StepFlag.GAP_UNTRUSTED
    )
    assert mon.shift_m == held
    mon.reset()
    assert mon.shift_m == 0.0
