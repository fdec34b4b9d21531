"""The ship watched before the descent (`LandingController.observe`,
``[sim] observe_before_descent_s``).

Oracles: the plant's own record (the hoist held still over the hold), the swell's known peak
period, and the controller stepped without a hold (what ``observe`` must leave alone).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from controller.estimator import WaveKalmanFilter
from controller.interface import Measurement, StepFlag
from ship_model.errors import ConfigError

#: The swell's peak period in these landings (s).
PEAK_S = 8.0
#: The hold before the descent (s): 2.5 periods of the swell and the confirmation, with room.
HOLD_S = 40.0


def _scenario(hold_s: float) -> Any:
    from sim.scenario import load_scenario

    sc = load_scenario("swell")
    return dataclasses.replace(
        sc,
        swell=dataclasses.replace(sc.swell, peak_period_s=PEAK_S),
        sim=dataclasses.replace(sc.sim, duration_s=40.0 + hold_s, observe_before_descent_s=hold_s),
    )


@pytest.fixture(scope="module")
def held() -> tuple[Any, Any, Any]:
    from sim.closed_loop import make_controller, run

    sc = _scenario(HOLD_S)
    ctl = make_controller("mpc", sc)
    return sc, ctl, run(sc, ctl, stop_after_contact_s=10.0)


def test_a_swell_found_while_the_hoist_is_held_is_on_from_the_first_command(
    held: tuple[Any, Any, Any],
) -> None:
    sc, ctl, res = held
    t = np.asarray(res.ticks["t_s"])
    # no command during the hold: the first logged tick is its end, and the hoist stood still
    assert t[0] == pytest.approx(HOLD_S, abs=sc.sim.control_period_s)
    series_t = np.asarray(res.series["t_s"])
    z = np.asarray(res.series["encoder_position_m"])[series_t < HOLD_S]
    assert np.ptp(z) == 0.0
    flags = np.asarray(res.ticks["flags"], dtype=np.int64)
    assert ((flags & int(StepFlag.SWELL_DETECTED)) != 0).all()
    assert isinstance(ctl.observer.filter, WaveKalmanFilter)
    assert abs(ctl.wave_filter_period_s - PEAK_S) <= 0.15 * PEAK_S
    m = res.metrics
    assert m.landed and not m.early_contact
    # the landing time counts from the descent's start: the plant's first contact less the hold
    gap = np.asarray(res.series["gap_m"])
    first = float(series_t[np.flatnonzero(gap <= 0.0)[0]])
    assert m.landing_time_s == pytest.approx(first - HOLD_S, abs=sc.sim.dt_s)
    # and so does the cycle time: the hold is the trolley's travel, not the move's
    assert m.released
    assert m.cycle_time_s == pytest.approx(m.release_time_s - HOLD_S, abs=1e-9)


def test_observe_does_nothing_once_stepped_and_no_hold_is_the_plain_run() -> None:
    from sim.closed_loop import make_controller, run

    sc = _scenario(0.0)
    short = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration_s=6.0))
    a = make_controller("mpc", short)
    ra = run(short, a)
    x = a.observer.filter.x.copy()
    meas = Measurement(
        time_s=float(ra.ticks["t_s"][-1]) + 0.05,
        gap_m=5.0,
        hoist_position_m=0.0,
        hoist_speed_m_s=0.0,
    )
    assert a.observe(meas) == 0
    np.testing.assert_array_equal(a.observer.filter.x, x)
    # a controller without observe() runs through a hold as well (the baselines): its commands
    # start after it
    held = dataclasses.replace(
        short, sim=dataclasses.replace(short.sim, duration_s=8.0, observe_before_descent_s=2.0)
    )
    rs = run(held, make_controller("static", held))
    assert float(rs.ticks["t_s"][0]) == pytest.approx(2.0)


def test_observe_never_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    from sim.closed_loop import make_controller

    ctl = make_controller("mpc", _scenario(0.0))
    flags = ctl.observe(None)  # type: ignore[arg-type]
    assert flags & int(StepFlag.BAD_TIME) and not ctl.observer.initialized

    def broken(**_: object) -> None:
        raise RuntimeError("test")

    monkeypatch.setattr(ctl.observer, "initialize", broken)
    meas = Measurement(time_s=0.0, gap_m=5.0, hoist_position_m=0.0, hoist_speed_m_s=0.0)
    assert ctl.observe(meas) & int(StepFlag.INTERNAL_ERROR)


def test_the_hold_must_be_shorter_than_the_run() -> None:
    from sim.scenario import SimConfig

    with pytest.raises(ConfigError, match=r"sim\.observe_before_descent_s"):
        SimConfig(duration_s=30.0, observe_before_descent_s=30.0)
    with pytest.raises(ConfigError, match=r"sim\.observe_before_descent_s"):
        SimConfig(duration_s=900.0, observe_before_descent_s=-1.0)
    assert math.isclose(SimConfig().observe_before_descent_s, 0.0)
