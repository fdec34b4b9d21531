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
    GAP_TRUST_RESET_HOLD_S,
    GAP_TRUST_RESET_M,
    GAP_TRUST_SIGMA,
    GAP_TRUST_TIME_CONSTANT_S,
    GapTrustMonitor,
    Request,
)

DT_S = 0.05


def _shifts(residual_m: np.ndarray, closing_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The shifts and flags of a run whose residuals stay within `GAP_TRUST_RESET_M`."""
    mon = GapTrustMonitor(MPCConfig())
    shifts, flags = [], []
    for k, r in enumerate(residual_m):
        f, request = mon.update(residual_m=float(r), closing_m_s=closing_m_s, time_s=k * DT_S)
        assert request is None
        flags.append(f)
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
    # the deck rising beyond the estimate, to a steady 2.5 cm (under the reset's 3 cm)
    residual = np.where(t > 2.0, -0.01 * np.minimum(t - 2.0, 2.5), 0.0)
    residual[30] = -0.2  # one spurious short return: clipped (and averaged down)
    shifts, flags = _shifts(residual, closing_m_s)
    np.testing.assert_allclose(shifts, _oracle(residual, closing_m_s), rtol=0, atol=1e-12)
    assert shifts[-1] < -0.015  # (it follows the residual)
    assert np.all((flags == int(StepFlag.GAP_UNTRUSTED)) == (shifts < 0.0))


def test_a_residual_beyond_the_reset_level_requests_a_reset_and_starts_again() -> None:
    """A steady -5 cm residual: the first sample seeds the average beyond
    `GAP_TRUST_RESET_M`, so the reset is requested at once; the next residual seeds it again,
    and the requests come every `GAP_TRUST_RESET_HOLD_S` (rounded up to whole samples)."""
    mon = GapTrustMonitor(MPCConfig())
    times = []
    for k in range(40):
        _, request = mon.update(residual_m=-0.05, closing_m_s=0.0, time_s=k * DT_S)
        if request is not None:
            assert request is Request.RESET_GAP_COVARIANCE
            times.append(k * DT_S)
    assert 0.05 > GAP_TRUST_RESET_M
    hold = math.ceil(GAP_TRUST_RESET_HOLD_S / DT_S - 1e-9) * DT_S
    np.testing.assert_allclose(times, np.arange(len(times)) * hold, atol=1e-9)
    assert len(times) == math.ceil(40 * DT_S / hold)


def test_a_laser_reading_long_or_within_its_noise_shifts_nothing() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(400) * DT_S
    noise = 0.5 * MPCConfig().estimator.gap_noise_m
    assert np.all(_shifts(0.02 * t, 0.0)[0] == 0.0)  # one-sided
    assert np.all(_shifts(rng.normal(0.0, noise, t.size), 0.0)[0] >= -1e-3)


def test_a_dropout_keeps_the_shift_and_reset_forgets_it() -> None:
    mon = GapTrustMonitor(MPCConfig())
    for k in range(20):
        mon.update(residual_m=-0.025, closing_m_s=0.0, time_s=k * DT_S)
    held = mon.shift_m
    assert held < -0.02
    assert mon.update(residual_m=math.nan, closing_m_s=0.0, time_s=1.0) == (
        int(StepFlag.GAP_UNTRUSTED),
        None,
    )
    assert mon.shift_m == held
    mon.reset()
    assert mon.shift_m == 0.0


@pytest.mark.parametrize("wave", [False, True])
def test_reset_covariance_is_the_persistent_rejection_reset(wave: bool) -> None:
    """`reset_covariance` of the gap: the rows and columns of the states the gap sees (the
    roll, the disturbance, the container's height and, in the wave filter, the wave moment)
    take the initial covariance's diagonal, uncorrelated; the speed's variance is unchanged."""
    from controller.config import EstimatorParams
    from controller.estimator import KalmanFilter, Sensor, WaveKalmanFilter
    from controller.prediction import build_prediction_model
    from tests.controller.conftest import b354_like_model

    model = build_prediction_model(b354_like_model().before, 0.05, 0.15)
    params = EstimatorParams(wave_period_s=10.0) if wave else EstimatorParams()
    f = (WaveKalmanFilter if wave else KalmanFilter)(model, params, 0.0)
    f.initialize(10.0, 0.0)
    P0 = f.P  # (the initial covariance)
    for k in range(30):
        f.filter_step(0.0, 0.0, 1, 10.0 - 0.01 * k, 10.0, 0.0, math.nan, math.nan, 0.0, 0)
    before = f.P
    f.reset_covariance(Sensor.GAP)
    after = f.P
    seen = np.zeros(before.shape[0], dtype=bool)
    seen[[0, 1, 2, 3] + ([5, 6] if wave else [])] = True
    expected = before.copy()
    expected[seen, :] = 0.0
    expected[:, seen] = 0.0
    expected[seen, seen] = np.diag(P0)[seen]
    np.testing.assert_allclose(after, expected, rtol=0, atol=1e-15)
