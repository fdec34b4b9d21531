"""Swell found without a forecast (`controller.swell`, ``estimator.swell_detection``).

Oracles: synthetic roll records built from closed forms, the ship's free decay (the model's
natural period and damping, or a few per cent off them) plus a swell sinusoid of known period,
with white noise; the detector must recover the period and must stay silent without the
sinusoid.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller import MPCConfig
from controller.estimator import KalmanFilter, WaveKalmanFilter
from controller.interface import StepFlag
from controller.swell import SwellDetector
from ship_model.errors import ConfigError

#: B-354's model roll in the bundled scenarios: natural period (s) and damping ratio.
T_N, ZETA = 16.72, 0.05
#: The stated tolerance on the period found after a 120 s window.
PERIOD_TOLERANCE = 0.03


def _detector() -> SwellDetector:
    ep = MPCConfig().estimator
    return SwellDetector(
        natural_period_s=T_N,
        damping_ratio=ZETA,
        window_s=ep.swell_window_s,
        min_period_s=4.0,
        max_period_s=30.0,
        f_threshold=20.0,
        min_amplitude_rad=ep.swell_min_amplitude_rad,
    )


def _record(
    *,
    swell_period_s: float | None,
    swell_amplitude_rad: float = 0.005,
    free_period_s: float = T_N,
    free_damping: float = ZETA,
    free_amplitude_rad: float = 0.02,
    seed: int = 0,
    duration_s: float = 120.0,
) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 0.05)
    wn = 2.0 * math.pi / free_period_s
    wd = wn * math.sqrt(1.0 - free_damping**2)
    y = free_amplitude_rad * np.exp(-free_damping * wn * t) * np.cos(wd * t + 0.3)
    if swell_period_s is not None:
        y = y + swell_amplitude_rad * np.sin(2.0 * math.pi / swell_period_s * t + 1.0)
    return t, y + 5.0e-4 * rng.standard_normal(t.size)


def _feed(det: SwellDetector, t: np.ndarray, y: np.ndarray) -> float | None:
    """Feed the record; the time of the first detection (None: none)."""
    first = None
    for ti, yi in zip(t.tolist(), y.tolist(), strict=True):
        det.update(ti, yi)
        if first is None and det.detected:
            first = ti
    return first


@pytest.mark.parametrize("swell_period_s", [9.0, 11.0, 14.0, 22.0])
@pytest.mark.parametrize(
    ("free_period_s", "free_damping", "free_amplitude_rad"),
    [(T_N, ZETA, 0.02), (1.05 * T_N, 2 * ZETA, 0.02), (0.95 * T_N, 0.5 * ZETA, 0.04)],
)
def test_the_swell_period_is_found_beside_the_free_decay(
    swell_period_s: float, free_period_s: float, free_damping: float, free_amplitude_rad: float
) -> None:
    det = _detector()
    t, y = _record(
        swell_period_s=swell_period_s,
        free_period_s=free_period_s,
        free_damping=free_damping,
        free_amplitude_rad=free_amplitude_rad,
    )
    first = _feed(det, t, y)
    assert first is not None
    assert abs(det.period_s - swell_period_s) <= PERIOD_TOLERANCE * swell_period_s
    # found once the window spans 2.5 periods (the swell beside a 16.7 s natural period)
    assert first >= 2.5 * swell_period_s * (1.0 - PERIOD_TOLERANCE)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    ("free_period_s", "free_damping", "free_amplitude_rad"),
    [(T_N, ZETA, 0.02), (1.05 * T_N, 2 * ZETA, 0.02), (0.95 * T_N, 0.5 * ZETA, 0.04)],
)
def test_no_swell_is_found_in_a_calm_free_decay(
    seed: int, free_period_s: float, free_damping: float, free_amplitude_rad: float
) -> None:
    det = _detector()
    t, y = _record(
        swell_period_s=None,
        free_period_s=free_period_s,
        free_damping=free_damping,
        free_amplitude_rad=free_amplitude_rad,
        seed=seed,
    )
    assert _feed(det, t, y) is None
    assert math.isnan(det.period_s)


def test_a_swell_below_the_amplitude_floor_is_not_reported() -> None:
    det = _detector()
    t, y = _record(swell_period_s=9.0, swell_amplitude_rad=0.5 * det.min_amplitude_rad)
    assert _feed(det, t, y) is None


def test_reset_forgets_the_swell() -> None:
    det = _detector()
    t, y = _record(swell_period_s=9.0)
    assert _feed(det, t, y) is not None
    det.reset()
    assert not det.detected and det.last is None and det.window()[0].size == 0


@pytest.mark.parametrize(
    ("key", "value"), [("swell_window_s", 10.0), ("swell_min_amplitude_rad", 0.0)]
)
def test_bad_swell_keys_name_themselves(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"estimator\.{key}"):
        MPCConfig.from_dict({"estimator": {key: value}})


def test_swell_detection_must_be_a_bool() -> None:
    with pytest.raises(ConfigError, match=r"estimator\.swell_detection"):
        MPCConfig.from_dict({"estimator": {"swell_detection": 1}})


def _swell_scenario(**controller: object):
    from sim.scenario import load_scenario

    sc = load_scenario("swell")
    # a long approach (30 m at 0.6 m/s) in an 8 s swell: the window spans 2.5 periods
    # before contact
    return dataclasses.replace(
        sc,
        container=dataclasses.replace(sc.container, start_height_m=30.0),
        hoist=dataclasses.replace(sc.hoist, max_speed_m_s=0.6),
        swell=dataclasses.replace(sc.swell, peak_period_s=8.0),
        sim=dataclasses.replace(sc.sim, duration_s=70.0),
        controller={**dict(sc.controller), **controller},
    )


def test_a_landing_in_swell_switches_the_wave_filter_on_and_reset_restores_it() -> None:
    from sim.closed_loop import make_controller, run

    sc = _swell_scenario()
    ctl = make_controller("mpc", sc)
    assert isinstance(ctl.observer.filter, KalmanFilter)
    res = run(sc, ctl)
    flags = np.asarray(res.ticks["flags"], dtype=np.int64)
    phase = np.asarray(res.ticks["phase"])
    seen = (flags & int(StepFlag.SWELL_DETECTED)) != 0
    assert seen.any()
    first = int(np.argmax(seen))
    assert seen[first:].all()  # kept from then on
    assert phase[first] == 0  # found during the approach (Phase.APPROACH == 0)
    assert isinstance(ctl.observer.filter, WaveKalmanFilter)
    # the JONSWAP peak period 8 s; the roll's own line sits near it (within 15 %)
    assert abs(ctl.wave_filter_period_s - 8.0) <= 0.15 * 8.0
    assert res.metrics.landed and not res.metrics.early_contact
    ctl.reset()
    assert isinstance(ctl.observer.filter, KalmanFilter)
    assert ctl.wave_filter_period_s == 0.0 and math.isnan(ctl.swell_period_s)


def test_without_detection_the_filter_never_changes() -> None:
    from sim.closed_loop import make_controller

    sc = _swell_scenario(estimator={"swell_detection": False})
    ctl = make_controller("mpc", sc)
    assert ctl.swell is None and math.isnan(ctl.swell_period_s)
    sc = _swell_scenario(estimator={"wave_period_s": 8.0})
    ctl = make_controller("mpc", sc)
    assert ctl.swell is None and ctl.wave_filter_period_s == 8.0


@pytest.mark.parametrize(("swell_period_s", "every"), [(None, 1), (9.0, 1), (22.0, 1), (9.0, 2)])
def test_the_staged_fit_gives_the_one_shot_fit_of_the_same_window(
    swell_period_s: float | None, every: int
) -> None:
    """Each fit the detector judges (eight stages over the samples, two a sample at 0.1 s;
    the candidates' sinusoids from the ring at the blocks' own times) against
    `SwellDetector.fit` of its window (the sinusoids at times relative to the newest block):
    the same detection, the same numbers to round-off."""
    det = _detector()
    t, y = _record(swell_period_s=swell_period_s, duration_s=160.0, seed=4)
    t, y = t[::every], y[::every]
    fits = 0
    for ti, yi in zip(t.tolist(), y.tolist(), strict=True):
        if det.update(ti, yi) and det.last is not None:
            ref = det.fit(*det.window())
            est = det.last
            assert ref is not None and est.detected == ref.detected
            np.testing.assert_allclose(
                [est.period_s, est.amplitude_rad, est.f_ratio, est.span_s],
                [ref.period_s, ref.amplitude_rad, ref.f_ratio, ref.span_s],
                rtol=1e-10,
            )
            fits += 1
    assert fits >= 280  # one a block once the window holds 16 blocks
