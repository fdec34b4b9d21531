"""Announced gantry loads (``[[gantry]] announced = true``): their moment reaches the MPC as
known (`sim.closed_loop.announced_moments`); unannounced ones leave the run as it was."""

from __future__ import annotations

import dataclasses

import pytest

from ship_model import ConfigError
from ship_model.constants import G_M_S2
from sim.closed_loop import announced_moments, make_controller, run
from sim.scenario import load_scenario, scenario_from_dict

_LOAD = {"time_s": 2.0, "mass_t": 40.0, "x_m": 35.0, "y_m": -7.0, "z_m": 14.8, "ramp_s": 1.0}


def test_the_toml_key_and_its_default() -> None:
    sc = scenario_from_dict({"gantry": [_LOAD, {**_LOAD, "time_s": 5.0, "announced": True}]})
    assert [g.announced for g in sc.gantries] == [False, True]
    with pytest.raises(ConfigError, match=r"gantry\[0\]\.announced: expected true or false"):
        scenario_from_dict({"gantry": [{**_LOAD, "announced": 1}]})


def test_announced_moments_by_hand() -> None:
    sc0 = load_scenario("busy_ship")
    assert announced_moments(sc0) is None  # the bundled loads are not announced
    sc = sc0.replace(gantries=tuple(dataclasses.replace(g, announced=True) for g in sc0.gantries))
    m = announced_moments(sc)
    load = -40e3 * G_M_S2 * (-7.0)  # 40 t put on at y = -7 m
    discharge = 30e3 * G_M_S2 * 4.5  # -(signed mass -30 t) * g * y: taken off at y = +4.5 m
    assert m.at(1.0) == 0.0
    assert m.at(2.5) == pytest.approx(0.5 * load, rel=1e-12)
    assert m.at(11.5) == pytest.approx(load + 0.5 * discharge, rel=1e-12)
    assert m.at(80.0) == pytest.approx(load + discharge, rel=1e-12)
    # only the announced ones
    one = sc0.replace(
        gantries=(dataclasses.replace(sc0.gantries[0], announced=True), sc0.gantries[1])
    )
    assert announced_moments(one).at(80.0) == pytest.approx(load, rel=1e-12)


def test_the_run_gives_the_mpc_the_announced_moments() -> None:
    sc0 = load_scenario("busy_ship")
    sc = sc0.replace(
        gantries=tuple(dataclasses.replace(g, announced=True) for g in sc0.gantries),
        sim=dataclasses.replace(sc0.sim, duration_s=20.0),
    )
    ctrl = make_controller("mpc", sc)
    res = run(sc, ctrl, controller_name="mpc", stop_after_contact_s=1.0)
    assert ctrl.known_moments is not None
    assert ctrl.known_moments.at(30.0) == pytest.approx(announced_moments(sc).at(30.0))
    assert res.metrics.landed and not res.metrics.early_contact
    # a baseline takes no known moments: the same run announced or not
    short = dataclasses.replace(sc.sim, duration_s=5.0)
    a = run(sc.replace(sim=short), make_controller("static", sc))
    b = run(sc0.replace(sim=short), make_controller("static", sc0))
    assert (a.series["heel_rad"] == b.series["heel_rad"]).all()
    assert (a.ticks["hoist_speed_ref_m_s"] == b.ticks["hoist_speed_ref_m_s"]).all()
