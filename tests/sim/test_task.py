"""The MPC built from a landing task (`sim.task.mpc_from_task`)."""

from __future__ import annotations

import dataclasses

import pytest

from controller import MPCConfig
from controller.config import HORIZON_STEPS_RANGE
from sim.task import HoistDrive, mpc_from_task


@pytest.fixture(scope="module")
def task(paper):
    return dataclasses.replace(paper.task(), controller_config={})


def test_the_period_and_limits_come_from_the_task(task):
    cfg = mpc_from_task(task).config
    assert cfg.dt_s == task.control_period_s == 0.05
    assert cfg.horizon_steps == 100  # the default 5 s horizon kept at the task's period
    assert cfg.horizon_s == pytest.approx(MPCConfig().horizon_s)
    assert cfg.hoist.max_lowering_speed_m_s == task.hoist.max_speed_m_s
    assert cfg.hoist.max_hoisting_speed_m_s == task.hoist.max_speed_m_s
    assert cfg.hoist.max_acceleration_m_s2 == task.hoist.max_accel_m_s2


@pytest.mark.parametrize(("period_s", "steps"), [(0.005, 400), (1.0, 10)])
def test_the_kept_horizon_stays_within_the_allowed_steps(task, period_s, steps):
    assert steps in HORIZON_STEPS_RANGE  # a bound of the allowed range
    cfg = mpc_from_task(dataclasses.replace(task, control_period_s=period_s)).config
    assert (cfg.dt_s, cfg.horizon_steps) == (period_s, steps)


def test_the_controller_table_wins_where_it_speaks(task):
    t = dataclasses.replace(
        task,
        hoist=HoistDrive(max_speed_m_s=1.2, max_accel_m_s2=0.4),
        controller_config={"horizon_steps": 30, "hoist": {"max_lowering_speed_m_s": 1.0}},
    )
    cfg = mpc_from_task(t).config
    assert (cfg.dt_s, cfg.horizon_steps) == (0.05, 30)
    assert cfg.hoist.max_lowering_speed_m_s == 1.0
    assert cfg.hoist.max_hoisting_speed_m_s == 1.2
    assert cfg.hoist.max_acceleration_m_s2 == 0.4
    given = mpc_from_task(dataclasses.replace(t, controller_config={"dt_s": 0.1})).config
    assert (given.dt_s, given.horizon_steps) == (0.1, MPCConfig().horizon_steps)


def test_the_landing_point_is_the_tasks(task):
    mpc = mpc_from_task(task)
    p = mpc.landing_point
    assert (p.x_m, p.y_m, p.z_m) == (task.x_m, task.y_m, task.surface_height_m)
    assert (p.mass_kg, p.water_level_m) == (task.container_mass_kg, task.water_level_m)
    assert p.container_height_m == task.container_height_m == 2.591
    assert p.roll_params == task.roll_params
    assert mpc.ship is task.ship


def _differences(a: dict, b: dict, prefix: str = "") -> set[str]:
    """Dotted keys where two nested config dicts differ."""
    out: set[str] = set()
    for key in set(a) | set(b):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _differences(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.add(f"{prefix}{key}")
    return out


#: What the simulator takes from the task rather than from MPCConfig(): the hoist's limits.
_FROM_THE_TASK = {
    "hoist.max_lowering_speed_m_s",
    "hoist.max_hoisting_speed_m_s",
    "hoist.max_acceleration_m_s2",
}


@pytest.mark.parametrize("name", ["paper", "swell", "busy_ship", "light_container"])
def test_the_simulator_runs_the_shipped_defaults(name):
    """The bundled scenarios and the landing Monte-Carlo run `MPCConfig()` as a user gets it
    (control period, horizon and every weight), the hoist's limits aside: the defaults a
    user gets are the ones the benchmarks validate."""
    from sim.scenario import load_scenario

    sc = load_scenario(name)
    cfg = mpc_from_task(sc.task()).config
    assert _differences(cfg.to_dict(), MPCConfig().to_dict()) <= _FROM_THE_TASK


def test_the_landing_monte_carlo_runs_the_shipped_defaults():
    from benchmarks import landing
    from sim.closed_loop import make_controller

    for case in landing.sample_cases(3):
        ctrl = landing.run_controller_config(case, "mpc", None)
        sc = landing.build_case_scenario(case, controller=ctrl)
        cfg = make_controller("mpc", sc).config
        assert _differences(cfg.to_dict(), MPCConfig().to_dict()) <= _FROM_THE_TASK
