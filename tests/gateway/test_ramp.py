"""The watchdog's jerk-limited stop against the closed form and against its own limits.

Oracles: from a constant speed v0 (a0 = 0) the time-optimal stop under |a| <= A, |j| <= J takes
T = v0/A + A/J when v0 >= A^2/J (else 2*sqrt(v0/J)) and covers v0*T/2 (the acceleration
profile is symmetric about T/2). From any (v0, a0) the profile is checked numerically: sampled
on a fine grid, its finite-difference acceleration and jerk stay within the limits, the speed
never crosses zero, and the trapezoidal integral of the speed equals `distance_m`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.ramp import JerkLimitedStop
from ship_model.errors import ConfigError

A_M_S2 = 0.6  # the gateway's default acceleration limit
J_M_S3 = 2.0  # the controller's default jerk limit


def _closed_form(v0: float, a: float, j: float) -> tuple[float, float]:
    v = abs(v0)
    t = v / a + a / j if v >= a * a / j else 2.0 * math.sqrt(v / j)
    return t, v * t / 2.0


@pytest.mark.parametrize("v0", [1.4, -1.4, 1.5, -0.05, 0.18, 0.1, 3.0])
@pytest.mark.parametrize("a_max, j_max", [(A_M_S2, J_M_S3), (0.8, 2.0), (0.3, 10.0)])
def test_stop_from_constant_speed_matches_the_closed_form(
    v0: float, a_max: float, j_max: float
) -> None:
    stop = JerkLimitedStop.plan(v0_m_s=v0, a0_m_s2=0.0, max_accel_m_s2=a_max, max_jerk_m_s3=j_max)
    t_ref, x_ref = _closed_form(v0, a_max, j_max)
    assert stop.duration_s == pytest.approx(t_ref, rel=1e-12)
    assert stop.distance_m == pytest.approx(x_ref, rel=1e-12)
    assert stop.speed_at(0.0) == v0
    assert stop.speed_at(t_ref) == 0.0
    assert stop.speed_at(t_ref / 2.0) == pytest.approx(v0 / 2.0, rel=1e-12)  # point symmetry


def test_default_limits_from_1_4_m_s() -> None:
    # The figures written in gateway/README.md.
    stop = JerkLimitedStop.plan(v0_m_s=-1.4, a0_m_s2=0.0, max_accel_m_s2=0.6, max_jerk_m_s3=2.0)
    assert stop.duration_s == pytest.approx(1.4 / 0.6 + 0.6 / 2.0)  # 2.633 s
    assert stop.distance_m == pytest.approx(1.4 * (1.4 / 0.6 + 0.3) / 2.0)  # 1.843 m
    assert round(stop.distance_m, 3) == 1.843


def _sampled(stop: JerkLimitedStop, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, stop.duration_s + 0.5, dt_s)
    return t, np.array([stop.speed_at(float(x)) for x in t])


@pytest.mark.parametrize("seed", range(4))
def test_any_start_stays_within_the_limits(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dt = 1e-3
    for _ in range(25):
        a_max = float(rng.uniform(0.1, 2.0))
        j_max = float(rng.uniform(0.5, 10.0))
        v0 = float(rng.uniform(-2.0, 2.0))
        a0 = float(rng.uniform(-a_max, a_max))
        stop = JerkLimitedStop.plan(
            v0_m_s=v0, a0_m_s2=a0, max_accel_m_s2=a_max, max_jerk_m_s3=j_max
        )
        t, v = _sampled(stop, dt)
        assert v[0] == v0
        assert np.all(v * math.copysign(1.0, v0) >= 0.0)  # never through zero
        assert np.all(v[t >= stop.duration_s] == 0.0)
        acc = np.diff(v) / dt
        assert np.max(np.abs(acc)) <= a_max * (1 + 1e-6) + 1e-9
        released = a0 * math.copysign(1.0, v0) < 0.0 and abs(v0) < a0 * a0 / (2.0 * j_max)
        jerk = np.diff(acc) / dt
        if released:
            # One step of the acceleration to zero where the speed reaches it (<= |a0|).
            big = np.abs(jerk) > j_max * 1.01
            assert np.count_nonzero(big) <= 2
            assert np.max(np.abs(np.diff(acc))) <= abs(a0) + 1e-9
        else:
            assert np.max(np.abs(jerk)) <= j_max * (1 + 1e-3) + 1e-6
        # Distance: the integral of the speed.
        x = float(np.sum((v[1:] + v[:-1]) / 2.0) * dt)
        assert abs(x) == pytest.approx(stop.distance_m, rel=1e-4, abs=1e-6)


def test_a_faster_start_is_not_stopped_sooner() -> None:
    # Accelerating away from zero at the trip costs time and distance; braking already saves.
    kw = {"v0_m_s": -1.0, "max_accel_m_s2": A_M_S2, "max_jerk_m_s3": J_M_S3}
    away = JerkLimitedStop.plan(a0_m_s2=-0.6, **kw)
    held = JerkLimitedStop.plan(a0_m_s2=0.0, **kw)
    braking = JerkLimitedStop.plan(a0_m_s2=0.6, **kw)
    assert away.duration_s > held.duration_s > braking.duration_s
    assert away.distance_m > held.distance_m > braking.distance_m


def test_zero_speed_and_bad_limits() -> None:
    stop = JerkLimitedStop.plan(v0_m_s=0.0, a0_m_s2=0.3, max_accel_m_s2=0.6, max_jerk_m_s3=2.0)
    assert stop.duration_s == 0.0 and stop.distance_m == 0.0 and stop.speed_at(0.0) == 0.0
    with pytest.raises(ConfigError, match="max_jerk_m_s3"):
        JerkLimitedStop.plan(v0_m_s=1.0, a0_m_s2=0.0, max_accel_m_s2=0.6, max_jerk_m_s3=0.0)
    with pytest.raises(ConfigError, match="v0_m_s"):
        JerkLimitedStop.plan(v0_m_s=math.nan, a0_m_s2=0.0, max_accel_m_s2=0.6, max_jerk_m_s3=2.0)
