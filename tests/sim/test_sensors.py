"""Sensors: deterministic for a seed, noise statistics and latency as configured."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim.sensors import SensorConfig, Sensors

DT = 0.001


def _history(n: int) -> dict[str, np.ndarray]:
    t = np.arange(n) * DT
    return {
        "gap_m": 5.0 + 0.0 * t,
        "encoder_position_m": 20.0 + 0.0 * t,
        "drum_speed_m_s": -1.0 + 0.0 * t,
        "rope_force_n": 3.5e5 + 0.0 * t,
        "heel_rad": 0.01 + 0.0 * t,
    }


def _collect(sensors: Sensors, hist, every: int):
    n = len(hist["gap_m"])
    return [sensors.measure(k, hist) for k in range(0, n, every)]


def test_same_seed_same_readings_other_seed_other_readings():
    cfg = SensorConfig(inclinometer_enabled=True)
    hist = _history(20001)
    a = _collect(Sensors(cfg, dt_s=DT, duration_s=20.0, seed=7), hist, 50)
    b = _collect(Sensors(cfg, dt_s=DT, duration_s=20.0, seed=7), hist, 50)
    c = _collect(Sensors(cfg, dt_s=DT, duration_s=20.0, seed=8), hist, 50)
    key = lambda ms: [(m.gap_m, m.hoist_position_m, m.rope_force_n, m.heel_rad) for m in ms]  # noqa: E731
    assert str(key(a)) == str(key(b))
    assert str(key(a)) != str(key(c))


def test_noise_statistics_and_dropout_rate_match_the_config():
    cfg = SensorConfig(
        gap_noise_std_m=0.01,
        gap_rate_hz=100.0,
        gap_dropout_probability=0.05,
        encoder_position_noise_std_m=0.002,
        encoder_speed_noise_std_m_s=0.01,
        encoder_rate_hz=100.0,
        load_cell_noise_std_n=1000.0,
        load_cell_rate_hz=100.0,
        inclinometer_enabled=True,
        inclinometer_noise_std_rad=math.radians(0.05),
        inclinometer_bias_rad=math.radians(0.1),
        inclinometer_rate_hz=100.0,
    )
    n_s = 100.0
    hist = _history(int(n_s / DT) + 1)
    ms = _collect(Sensors(cfg, dt_s=DT, duration_s=n_s, seed=1), hist, 10)  # every sample
    gap = np.array([m.gap_m for m in ms])
    drop = np.isnan(gap)
    n = gap.size
    p = cfg.gap_dropout_probability
    assert abs(drop.mean() - p) < 4.0 * math.sqrt(p * (1 - p) / n)
    g = gap[~drop] - 5.0
    assert abs(g.mean()) < 4.0 * 0.01 / math.sqrt(g.size)
    assert np.std(g) == pytest.approx(0.01, rel=0.05)
    pos = np.array([m.hoist_position_m for m in ms]) - 20.0
    assert np.std(pos) == pytest.approx(0.002, rel=0.05)
    spd = np.array([m.hoist_speed_m_s for m in ms]) + 1.0
    assert np.std(spd) == pytest.approx(0.01, rel=0.05)
    force = np.array([m.rope_force_n for m in ms]) - 3.5e5
    assert np.std(force) == pytest.approx(1000.0, rel=0.05)
    heel = np.array([m.heel_rad for m in ms]) - 0.01
    assert np.mean(heel) == pytest.approx(math.radians(0.1), abs=4 * math.radians(0.05) / 100)
    assert np.std(heel) == pytest.approx(math.radians(0.05), rel=0.05)


def test_latency_and_sample_rate_delay_the_reading():
    cfg = SensorConfig(
        gap_noise_std_m=0.0,
        gap_dropout_probability=0.0,
        gap_rate_hz=50.0,
        gap_latency_s=0.03,
        gap_max_range_m=200.0,
        load_cell_enabled=False,
    )
    n = 5001
    hist = _history(n)
    hist["gap_m"] = np.arange(n) * DT  # the gap equals the time
    s = Sensors(cfg, dt_s=DT, duration_s=5.0, seed=0)
    for k in (100, 1234, 4999):
        t = k * DT
        want = math.floor((t - 0.03) * 50.0 + 1e-9) / 50.0
        m = s.measure(k, hist)
        assert m.gap_m == pytest.approx(want, abs=1e-12)
        assert m.time_s == pytest.approx(t)
        assert math.isnan(m.rope_force_n) and math.isnan(m.heel_rad)


def test_gap_beyond_range_reads_nan():
    cfg = dataclasses.replace(SensorConfig(), gap_max_range_m=3.0, gap_dropout_probability=0.0)
    hist = _history(2001)
    m = Sensors(cfg, dt_s=DT, duration_s=2.0, seed=0).measure(1000, hist)
    assert math.isnan(m.gap_m)
    assert m.hoist_position_m == pytest.approx(20.0, abs=0.01)
