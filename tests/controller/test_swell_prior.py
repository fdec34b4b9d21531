"""A swell carried from one landing to the next (`LandingMPC.identified` -> ``prior=``).

Oracles: the controller configured with ``estimator.wave_period_s`` at the same period (the
wave filter a crane with a forecast runs), and the controller without any prior (a stale prior
must leave it bit for bit as it is).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from controller import MPCConfig
from controller.estimator import KalmanFilter, WaveKalmanFilter
from controller.identification import IdentifiedShip, merge_identified
from controller.interface import StepFlag
from ship_model.errors import ConfigError

#: The carried swell's period (s): the bundled swell scenario's peak period.
PERIOD_S = 14.0


def _scenario(**controller: object) -> Any:
    from sim.scenario import load_scenario

    sc = load_scenario("swell")
    return dataclasses.replace(
        sc,
        sim=dataclasses.replace(sc.sim, duration_s=8.0),
        controller={**dict(sc.controller), **controller},
    )


def _mpc(sc: Any, prior: IdentifiedShip | None) -> Any:
    from controller import LandingMPC
    from sim.closed_loop import make_controller
    from sim.task import bound_by_iterations

    base = make_controller("mpc", sc)
    if prior is None:
        return base
    mpc = LandingMPC(base.ship, base.landing_point, base.config, prior=prior)
    bound_by_iterations(mpc)
    return mpc


def _run(sc: Any, ctl: Any) -> Any:
    from sim.closed_loop import run

    return run(sc, ctl)


def _prior(found_time_s: float) -> IdentifiedShip:
    return IdentifiedShip(
        swell_period_s=PERIOD_S, swell_amplitude_rad=0.004, swell_time_s=found_time_s
    )


def test_a_prior_swell_gives_the_filter_a_configured_period_gives() -> None:
    sc = _scenario()
    carried = _mpc(sc, _prior(found_time_s=-600.0))
    configured = _mpc(_scenario(estimator={"wave_period_s": PERIOD_S}), None)
    assert isinstance(carried.observer.filter, KalmanFilter)  # until the first step
    a, b = _run(sc, carried), _run(sc, configured)
    assert isinstance(carried.observer.filter, WaveKalmanFilter)
    assert carried.wave_filter_period_s == configured.wave_filter_period_s == PERIOD_S
    # the same filter from the first step: the same estimate, the same commands
    np.testing.assert_array_equal(carried.observer.filter.x, configured.observer.filter.x)
    np.testing.assert_array_equal(carried.observer.filter.P, configured.observer.filter.P)
    np.testing.assert_array_equal(a.ticks["hoist_speed_ref_m_s"], b.ticks["hoist_speed_ref_m_s"])
    flags = np.asarray(a.ticks["flags"], dtype=np.int64)
    assert ((flags & int(StepFlag.SWELL_DETECTED)) != 0).all()  # from the first step on
    assert carried.swell_period_s == PERIOD_S


@pytest.mark.parametrize(
    "found_time_s",
    [-1200.5, 3.0],  # older than swell_prior_max_age_s (1200 s); after the first step
)
def test_a_stale_prior_swell_is_not_used(found_time_s: float) -> None:
    sc = _scenario()
    carried = _mpc(sc, _prior(found_time_s=found_time_s))
    plain = _mpc(sc, None)
    a, b = _run(sc, carried), _run(sc, plain)
    assert isinstance(carried.observer.filter, KalmanFilter)
    assert math.isnan(carried.swell_period_s)
    for key in ("hoist_speed_ref_m_s", "flags", "status"):
        np.testing.assert_array_equal(a.ticks[key], b.ticks[key])


def test_a_prior_swell_is_ignored_when_the_config_decides() -> None:
    for estimator in ({"swell_detection": False}, {"wave_period_s": 9.0}):
        sc = _scenario(estimator=estimator)
        ctl = _mpc(sc, _prior(found_time_s=0.0))
        assert ctl.carry_swell(period_s=PERIOD_S, amplitude_rad=0.004, found_time_s=0.0) is False
        _run(sc, ctl)
        assert ctl.wave_filter_period_s == (9.0 if "wave_period_s" in estimator else 0.0)


def test_a_prior_age_of_zero_turns_the_carry_off() -> None:
    sc = _scenario(estimator={"swell_prior_max_age_s": 0.0})
    ctl = _mpc(sc, _prior(found_time_s=0.0))
    _run(sc, ctl)
    assert isinstance(ctl.observer.filter, KalmanFilter)


def test_the_prior_swell_applies_again_after_reset() -> None:
    sc = _scenario()
    ctl = _mpc(sc, _prior(found_time_s=0.0))
    _run(sc, ctl)  # run() resets first
    _run(sc, ctl)
    assert isinstance(ctl.observer.filter, WaveKalmanFilter)
    assert ctl.wave_filter_period_s == PERIOD_S


@pytest.fixture(scope="module")
def found_landing() -> Any:
    """A landing whose detector finds the swell (test_swell's long approach in an 8 s
    swell), its controller and result."""
    from sim.scenario import load_scenario

    sc = load_scenario("swell")
    sc = dataclasses.replace(
        sc,
        container=dataclasses.replace(sc.container, start_height_m=30.0),
        hoist=dataclasses.replace(sc.hoist, max_speed_m_s=0.6),
        swell=dataclasses.replace(sc.swell, peak_period_s=8.0),
        sim=dataclasses.replace(sc.sim, duration_s=70.0),
    )
    ctl = _mpc(sc, None)
    res = _run(sc, ctl)
    return sc, ctl, res


def test_identified_records_the_swell_and_the_next_landing_starts_on_it(
    found_landing: Any,
) -> None:
    sc, ctl, res = found_landing
    ident = ctl.identified
    assert ident is not None
    assert ident.swell_period_s == ctl.swell_period_s and 4.0 < ident.swell_period_s < 30.0
    assert ident.swell_amplitude_rad > MPCConfig().estimator.swell_min_amplitude_rad
    flags = np.asarray(res.ticks["flags"], dtype=np.int64)
    first = float(res.ticks["t_s"][np.argmax((flags & int(StepFlag.SWELL_DETECTED)) != 0)])
    # the time of the last confirming fit: from the first flag (less one 0.5 s block) on
    assert first - 0.55 <= ident.swell_time_s <= float(res.ticks["t_s"][-1])
    # the next landing, on the same clock 100 s later: its found time moved back by 100 s
    nxt = dataclasses.replace(ident, swell_time_s=ident.swell_time_s - 100.0)
    short = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration_s=2.0))
    carried = _mpc(short, nxt)
    forecast = {"estimator": {"wave_period_s": ident.swell_period_s}}
    configured = _mpc(dataclasses.replace(short, controller=forecast), None)
    _run(short, carried)
    _run(short, configured)
    assert carried.wave_filter_period_s == ident.swell_period_s
    np.testing.assert_array_equal(carried.observer.filter.x, configured.observer.filter.x)
    # not found again in 2 s: the carried swell is identified with its own time, and ages
    again = carried.identified
    assert again is not None and again.swell_time_s == nxt.swell_time_s
    assert math.isnan(again.gm_m)


def test_merge_keeps_the_latest_swell_or_the_earlier_one() -> None:
    earlier = IdentifiedShip(gm_m=1.0, gm_std_m=0.1, **_swell(11.0, 10.0))
    without = IdentifiedShip(gm_m=1.1, gm_std_m=0.1)
    merged = merge_identified(earlier, without)
    assert (merged.swell_period_s, merged.swell_time_s) == (11.0, 10.0)
    assert merged.gm_m == pytest.approx(1.05)
    latest = IdentifiedShip(**_swell(9.0, 400.0))
    merged = merge_identified(earlier, latest)
    assert (merged.swell_period_s, merged.swell_time_s) == (9.0, 400.0)


def _swell(period_s: float, time_s: float) -> dict[str, float]:
    return {"swell_period_s": period_s, "swell_amplitude_rad": 0.003, "swell_time_s": time_s}


def test_the_prior_age_is_range_checked() -> None:
    with pytest.raises(ConfigError, match=r"estimator\.swell_prior_max_age_s"):
        MPCConfig.from_dict({"estimator": {"swell_prior_max_age_s": -1.0}})
