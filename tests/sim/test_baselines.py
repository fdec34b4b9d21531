"""The baselines' transfer and release (a crane driver's): pay out at a fixed rate, release on a
slack rope, never re-tension after it, never slacken the rope while the container is in the air."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.interface import Measurement, Phase
from ship_model.constants import G_M_S2
from sim.baselines import AIRBORNE_GAP_M, ReactiveBaseline, StaticBaseline
from sim.closed_loop import make_controller, run
from sim.metrics import DROPPED_LOAD_GAP_M, RETENSION_FORCE_FRACTION, TRANSFER_FORCE_FRACTION
from sim.scenario import load_scenario

SCENARIOS = ("paper", "swell", "busy_ship", "light_container")
BASELINES = {"static": StaticBaseline, "reactive": ReactiveBaseline}


@pytest.fixture(scope="module")
def bundled_runs():
    runs = {}
    for name in SCENARIOS:
        sc = load_scenario(name)
        for c in BASELINES:
            runs[name, c] = (
                sc,
                run(sc, make_controller(c, sc), controller_name=c, stop_after_contact_s=25.0),
            )
    return runs


@pytest.mark.parametrize("controller", list(BASELINES))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_baseline_releases_on_a_slack_rope_and_never_retensions(bundled_runs, scenario, controller):
    sc, res = bundled_runs[scenario, controller]
    m = res.metrics
    w = sc.container.mass_kg * G_M_S2
    assert m.landed and m.transferred and m.released
    t, rope = res.series["t_s"], res.series["rope_force_n"]
    # the first RELEASED command, read from the ticks (the plant step it acts from)
    ph = res.ticks["phase"]
    k_open = int(res.ticks["step"][np.flatnonzero(ph == int(Phase.RELEASED))[0]])
    # the twistlocks opened on a slack rope: the release is that command's instant
    assert rope[k_open] <= TRANSFER_FORCE_FRACTION * w
    assert m.release_time_s == pytest.approx(t[k_open])
    # the driver's pay-out at 0.1 m/s unloads the rope within 2 s of the first contact
    assert 0.0 < m.transfer_duration_s < 2.0
    assert m.transfer_time_s <= m.release_time_s < m.transfer_time_s + 0.5
    assert m.cycle_time_s == pytest.approx(m.release_time_s - t[0])
    # after the release: the rope never takes 10 % of the weight again, the hook never hoists
    assert np.max(rope[k_open:]) <= RETENSION_FORCE_FRACTION * w
    assert m.rope_retension_s == 0.0
    after = res.ticks["t_s"] >= t[k_open]
    assert np.all(res.ticks["hoist_speed_ref_m_s"][after] <= 0.0)
    # the run went on well past the release (a roll's worth of deck motion)
    assert t[-1] - t[k_open] > 20.0


@pytest.mark.parametrize("controller", list(BASELINES))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_baseline_never_slackens_the_rope_in_the_air(bundled_runs, scenario, controller):
    sc, res = bundled_runs[scenario, controller]
    w = sc.container.mass_kg * G_M_S2
    gap, rope = res.series["gap_m"], res.series["rope_force_n"]
    airborne = gap > DROPPED_LOAD_GAP_M
    # in the air the rope holds most of the weight (its bounce aside): never near slack
    assert np.min(rope[airborne]) > 0.5 * w
    assert not res.metrics.dropped_load


def _meas(t_s: float, pos_m: float, gap_m: float, rope_n: float) -> Measurement:
    return Measurement(
        time_s=t_s, gap_m=gap_m, hoist_position_m=pos_m, hoist_speed_m_s=0.0, rope_force_n=rope_n
    )


def _low_position_m(ctrl) -> float:
    """A hoist position at which either baseline's approach has reached its creep."""
    return float(getattr(ctrl, "target_height_m", 10.0))


def _landed(ctrl, w: float, t0: float = 0.0) -> float:
    """Drive a baseline through its approach to LOAD_TRANSFER on a resting container; time."""
    dt = ctrl.task.control_period_s
    t = t0
    pos = _low_position_m(ctrl)
    for _ in range(2000):
        gap = 0.0 if ctrl._phase != Phase.APPROACH else 0.02
        cmd = ctrl.step(_meas(t, pos, gap, 0.5 * w if ctrl._phase == Phase.TOUCHDOWN else w))
        t += dt
        if cmd.phase == Phase.LOAD_TRANSFER:
            return t
    raise AssertionError("never reached LOAD_TRANSFER")


@pytest.mark.parametrize("cls", list(BASELINES.values()))
def test_pay_out_holds_while_the_container_is_in_the_air(paper, cls):
    task = paper.task()
    w = task.container_mass_kg * G_M_S2
    ctrl = cls(task)
    t = _landed(ctrl, w)
    dt = task.control_period_s
    cfg = ctrl.config
    # resting (half the weight on the deck, no gap): pays out at the fixed rate
    for _ in range(40):
        cmd = ctrl.step(_meas(t, 10.0, 0.0, 0.5 * w))
        t += dt
    assert cmd.phase == Phase.LOAD_TRANSFER
    assert cmd.hoist_speed_ref_m_s == pytest.approx(-cfg.payout_speed_m_s)
    # the deck falls away: the rope has the whole weight back, or the laser sees a gap
    for gap, rope in ((0.0, w), (2.0 * AIRBORNE_GAP_M, 0.5 * w)):
        for _ in range(40):
            cmd = ctrl.step(_meas(t, 10.0, gap, rope))
            t += dt
        assert cmd.phase == Phase.LOAD_TRANSFER
        assert cmd.hoist_speed_ref_m_s == 0.0  # held (reached at the acceleration limit)


@settings(max_examples=30, deadline=None)
@given(
    samples=st.lists(
        st.tuples(
            st.floats(-0.5, 2.0),  # gap, m
            st.floats(-1.0, 1.0),  # position change, m
            st.floats(0.0, 2.0),  # rope force / weight
        ),
        min_size=1,
        max_size=60,
    )
)
def test_a_released_baseline_never_hoists_again(paper, samples):
    task = paper.task()
    w = task.container_mass_kg * G_M_S2
    dt = task.control_period_s
    for cls in BASELINES.values():
        ctrl = cls(task)
        t = _landed(ctrl, w)
        cmd = ctrl.step(_meas(t, 10.0, 0.0, 0.0))  # slack rope: the twistlocks open
        assert cmd.phase == Phase.RELEASED
        pos = 10.0
        for gap, dpos, frac in samples:
            t += dt
            pos += dpos
            cmd = ctrl.step(_meas(t, pos, gap, frac * w))
            assert cmd.phase == Phase.RELEASED
            assert cmd.hoist_speed_ref_m_s <= 0.0


def test_without_a_load_cell_the_release_follows_the_blind_pay_out(paper):
    task = paper.task()
    ctrl = StaticBaseline(task)
    cfg = ctrl.config
    dt = task.control_period_s
    t = 0.0
    # approach and touchdown on the gap alone (no load-cell reading)
    pos = _low_position_m(ctrl)
    cmd = None
    for _ in range(3000):
        cmd = ctrl.step(_meas(t, pos, 0.0 if ctrl._phase != Phase.APPROACH else 0.02, math.nan))
        t += dt
        if cmd.phase == Phase.LOAD_TRANSFER:
            break
    assert cmd is not None and cmd.phase == Phase.LOAD_TRANSFER
    start = pos
    while cmd.phase == Phase.LOAD_TRANSFER and start - pos < 2.0 * cfg.blind_payout_m:
        pos -= cfg.payout_speed_m_s * dt
        cmd = ctrl.step(_meas(t, pos, 0.0, math.nan))
        t += dt
    assert cmd.phase == Phase.RELEASED
    assert start - pos == pytest.approx(cfg.blind_payout_m, abs=cfg.payout_speed_m_s * dt + 1e-9)


def test_config_ranges_name_the_field():
    from ship_model.errors import ConfigError
    from sim.baselines import StaticBaselineConfig

    with pytest.raises(ConfigError, match="static_baseline.slack_speed_m_s"):
        StaticBaselineConfig(slack_speed_m_s=0.0)
    with pytest.raises(ConfigError, match="static_baseline.blind_payout_m"):
        dataclasses.replace(StaticBaselineConfig(), blind_payout_m=-1.0)
