"""Fault injection (`sim.faults`): each fault does what its key says, seeded; drive and solver
faults in the closed loop; the ``[faults]`` table is validated."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.interface import Measurement, Status, StepFlag
from ship_model import ConfigError
from sim.closed_loop import make_controller, run
from sim.faults import FaultConfig, FaultInjector, FaultyBackend
from sim.task import budget_backend

DT = 0.001
PERIOD = 0.05
SPC = 50


class _StubSensors:
    """Clean readings that are simple functions of the plant step."""

    def measure(self, step, history):
        t = step * DT
        return Measurement(
            time_s=t,
            gap_m=10.0 - 0.1 * t,
            hoist_position_m=20.0 - 0.1 * t,
            hoist_speed_m_s=-0.1,
            rope_force_n=3.5e5,
        )


def _deliver(cfg: FaultConfig, n_ticks: int = 400, seed: int = 0) -> list[Measurement]:
    inj = FaultInjector(cfg, dt_s=DT, control_period_s=PERIOD, n_ticks=n_ticks, seed=seed)
    sensors = _StubSensors()
    return [inj.measure(i, i * SPC, sensors, {}) for i in range(n_ticks)]


def _clean_gap(t: float) -> float:
    return 10.0 - 0.1 * t


def test_no_faults_by_default_and_the_clean_stream_passes_unchanged():
    assert not FaultConfig().active
    ms = _deliver(FaultConfig(seed_offset=3))
    assert all(m == _StubSensors().measure(i * SPC, {}) for i, m in enumerate(ms))


def test_gap_bursts_and_single_dropouts():
    ms = _deliver(FaultConfig(gap_burst_start_s=(2.0, 10.0), gap_burst_duration_s=2.0))
    t = np.array([m.time_s for m in ms])
    gap = np.array([m.gap_m for m in ms])
    in_burst = ((t >= 2.0) & (t < 4.0 - 1e-9)) | ((t >= 10.0) & (t < 12.0 - 1e-9))
    assert np.all(np.isnan(gap[in_burst])) and np.all(np.isfinite(gap[~in_burst]))
    assert in_burst.sum() == 80  # two bursts of 2 s at 20 Hz
    ms = _deliver(FaultConfig(gap_dropout_rate_hz=2.0), n_ticks=2000)
    drops = np.isnan([m.gap_m for m in ms])
    assert 120 < drops.sum() < 280  # 2/s over 100 s
    # single samples: isolated (bursts of 2 or more are rare at 10 % per tick)
    assert np.sum(drops[1:] & drops[:-1]) < 0.25 * drops.sum()


def test_gap_spikes_freeze_and_bias():
    ms = _deliver(FaultConfig(gap_spike_rate_hz=1.0, gap_spike_m=3.0), n_ticks=2000)
    err = np.array([m.gap_m - _clean_gap(m.time_s) for m in ms])
    spikes = np.abs(err) > 1e-9
    assert np.allclose(np.abs(err[spikes]), 3.0)
    assert 60 < spikes.sum() < 140 and np.any(err > 0) and np.any(err < 0)
    ms = _deliver(FaultConfig(gap_freeze_start_s=5.0, gap_freeze_duration_s=3.0))
    t = np.array([m.time_s for m in ms])
    gap = np.array([m.gap_m for m in ms])
    frozen = (t >= 5.0) & (t < 8.0)
    assert np.all(gap[frozen] == _clean_gap(4.95))
    assert gap[~frozen] == pytest.approx([_clean_gap(x) for x in t[~frozen]])
    ms = _deliver(FaultConfig(gap_bias_start_s=4.0, gap_bias_rate_m_s=0.05))
    err = np.array([m.gap_m - _clean_gap(m.time_s) for m in ms])
    t = np.array([m.time_s for m in ms])
    assert err == pytest.approx(np.where(t >= 4.0, 0.05 * (t - 4.0), 0.0), abs=1e-12)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e300])
@pytest.mark.parametrize("field_name", ["gap_m", "hoist_position_m", "rope_force_n", "time_s"])
def test_corrupt_field(field_name, value):
    ms = _deliver(FaultConfig(corrupt_field=field_name, corrupt_value=value, corrupt_rate_hz=2.0))
    vals = np.array([getattr(m, field_name) for m in ms])
    hit = np.isnan(vals) if math.isnan(value) else vals == value
    assert 20 < hit.sum() < 60
    clean = np.array([getattr(_StubSensors().measure(i * SPC, {}), field_name) for i in range(400)])
    assert np.array_equal(vals[~hit], clean[~hit])


def test_timing_faults_jitter_out_of_order_stale():
    ms = _deliver(FaultConfig(latency_jitter_s=0.2))
    age = np.array([i * PERIOD - m.time_s for i, m in enumerate(ms)])
    assert np.all(age >= -1e-12) and np.all(age <= 0.2 + 1e-12) and age.max() > 0.15
    # the reading is the sample taken at its time stamp (stamped with its true time)
    assert all(m.gap_m == pytest.approx(_clean_gap(m.time_s)) for m in ms)
    steps = np.diff([m.time_s for m in ms])
    assert np.std(steps) > 0.01  # irregular time stamps
    ms = _deliver(FaultConfig(out_of_order_probability=0.1))
    back = np.diff([m.time_s for m in ms]) < 0
    assert 20 < back.sum() < 60
    ms = _deliver(FaultConfig(stale_probability=0.1))
    same = [a == b for a, b in zip(ms[1:], ms[:-1], strict=True)]
    assert 20 < sum(same) < 60


def test_window_limits_the_random_faults_and_draws_are_seeded():
    cfg = FaultConfig(gap_dropout_rate_hz=5.0, window_start_s=5.0, window_duration_s=5.0)
    ms = _deliver(cfg)
    t = np.array([m.time_s for m in ms])
    drops = np.isnan([m.gap_m for m in ms])
    assert drops.any() and np.all((t[drops] >= 5.0) & (t[drops] < 10.0))
    again = np.isnan([m.gap_m for m in _deliver(cfg)])
    other = np.isnan([m.gap_m for m in _deliver(cfg, seed=1)])
    assert np.array_equal(drops, again) and not np.array_equal(drops, other)
    # adding another fault does not move the dropouts (fixed order of draws)
    both = _deliver(dataclasses.replace(cfg, gap_spike_rate_hz=3.0))
    assert np.array_equal(drops, np.isnan([m.gap_m for m in both]))


# ---------------------------------------------------------------------------- closed loop
def _short(make_scenario, faults: dict, duration_s: float = 12.0):
    return make_scenario({"faults": faults, "sim": {"duration_s": duration_s}})


def test_stuck_and_saturated_drive(make_scenario):
    sc = _short(make_scenario, {"drive_stuck_start_s": 4.0, "drive_stuck_duration_s": 4.0})
    res = run(sc, make_controller("reactive", sc))
    t, v = res.series["t_s"], res.series["drum_speed_m_s"]
    cmd_t, cmd = res.ticks["t_s"], res.ticks["hoist_speed_ref_m_s"]
    assert np.all(cmd[(cmd_t > 4.0) & (cmd_t < 8.0)] < -0.3)  # the controller still asks
    # the drive brakes at its limit (2.5 s from full speed), then stands still until the end
    acc = np.diff(v) / res.dt_s
    assert np.max(acc) <= sc.hoist.max_accel_m_s2 * (1 + 1e-9)
    assert np.max(np.abs(v[(t > 7.5) & (t < 8.0)])) < 1e-3
    assert v[np.searchsorted(t, 9.5)] < -0.3
    assert res.info["faults_injected"]["drive_stuck"] == 4000
    sc = _short(
        make_scenario, {"drive_fault_start_s": 0.0, "drive_speed_factor": 0.5}, duration_s=8.0
    )
    res = run(sc, make_controller("reactive", sc))
    v = res.series["drum_speed_m_s"]
    vmax = sc.hoist.max_speed_m_s
    assert np.min(v) >= -0.5 * vmax - 1e-9 and np.min(v) < -0.5 * vmax + 1e-3
    assert res.metrics.command_violations == 0  # the controller's commands are unaffected


def test_slow_drive_has_a_longer_lag(make_scenario):
    base = _short(make_scenario, {}, duration_s=3.0)
    slow = _short(
        make_scenario,
        {"drive_fault_start_s": 0.0, "drive_lag_factor": 4.0, "drive_accel_factor": 0.5},
        duration_s=3.0,
    )
    r0 = run(base, make_controller("static", base))
    r1 = run(slow, make_controller("static", slow))
    np.testing.assert_array_equal(
        r0.ticks["hoist_speed_ref_m_s"][:10], r1.ticks["hoist_speed_ref_m_s"][:10]
    )
    acc = np.diff(r1.series["drum_speed_m_s"]) / r1.dt_s
    assert np.min(acc) >= -0.5 * slow.hoist.max_accel_m_s2 * (1 + 1e-9)
    # the drum lags the same reference further behind
    lag0 = r0.series["drive_ref_m_s"] - r0.series["drum_speed_m_s"]
    lag1 = r1.series["drive_ref_m_s"] - r1.series["drum_speed_m_s"]
    assert np.max(np.abs(lag1)) > 2.0 * np.max(np.abs(lag0))


def test_sudden_unannounced_heeling_moment_is_a_gantry_load(make_scenario):
    from sim.plant import build_plant

    load = {"time_s": 1.0, "mass_t": 40.0, "x_m": 35.0, "y_m": -8.8, "z_m": 14.8, "ramp_s": 0.0}
    sc = make_scenario({"gantry": [load], "sim": {"duration_s": 4.0}})
    ref = make_scenario({"sim": {"duration_s": 4.0}})
    assert sc.task().ship is sc.ship  # the controller is not told
    r1 = run(sc, make_controller("reactive", sc))
    r0 = run(ref, make_controller("reactive", ref))
    t = r1.series["t_s"]
    dp = r1.series["roll_rate_rad_s"] - r0.series["roll_rate_rad_s"]
    assert np.all(dp[t < 0.9995] == 0.0)
    # the whole moment at once: the roll acceleration steps by dQ/I at t = 1 s
    P = build_plant(sc)
    i = np.searchsorted(t, 1.1)
    phi = r1.series["heel_rad"][i]
    dq = P.restoring_n_m_at(phi, 1) - P.restoring_n_m_at(phi, 0)
    assert dq < -3.0e6  # 40 t at 8.8 m to starboard lifts port (positive heel)
    assert dp[i] == pytest.approx(-dq / P.inertia_kg_m2 * 0.1, rel=0.02)


@pytest.mark.parametrize("mode", ["infeasible", "timeout"])
def test_solver_faults_in_the_mpc(make_scenario, mode):
    pytest.importorskip("controller.mpc")
    sc = _short(
        make_scenario,
        {"solver_fault": mode, "solver_fault_start_s": 3.0, "solver_fault_duration_s": 1.0},
        duration_s=6.0,
    )
    ctl = make_controller("mpc", sc)
    ctl.set_backend(budget_backend(ctl))  # no wall-time limit: only the injected faults
    inner = ctl.backend
    res = run(sc, ctl, controller_name="mpc")
    assert ctl.backend is inner  # the wrapper is removed after the run
    assert res.info["solver_faults_installed"]
    assert res.info["faults_injected"]["solver_fault"] == 20
    t, st, fl = res.ticks["t_s"], res.ticks["status"], res.ticks["flags"]
    window = (t >= 3.0) & (t < 4.0)
    assert res.metrics.command_violations == 0 and res.metrics.jerk_violations == 0
    if mode == "infeasible":
        assert np.all(st[window] == Status.SOLVER_FAILED)
        assert np.all(fl[window] & StepFlag.SOLVER_FAILED)
        assert np.all(res.ticks["fallback"][window])
    else:
        # reported as timed out (or, by a controller without a timeout status, inaccurate or
        # failed), never silent
        said = StepFlag.SOLVER_INACCURATE | StepFlag.SOLVER_FAILED
        said |= getattr(StepFlag, "SOLVER_TIMEOUT", 0)
        assert np.all(fl[window] & said)
    assert not np.any(fl[t < 3.0] & StepFlag.SOLVER_FAILED)


def test_faulty_backend_passes_through_outside_its_window(make_scenario):
    pytest.importorskip("controller.mpc")
    sc = _short(make_scenario, {}, duration_s=3.0)
    ref = make_controller("mpc", sc)
    ref.set_backend(budget_backend(ref))  # two runs compared: no wall-time limit
    a = run(sc, ref)
    faults = FaultConfig(solver_fault="infeasible", solver_fault_start_s=100.0)
    ctl = make_controller("mpc", sc)
    ctl.set_backend(budget_backend(ctl))
    b = run(sc, ctl, faults=faults)
    assert b.info["solver_faults_installed"]
    np.testing.assert_array_equal(a.ticks["hoist_speed_ref_m_s"], b.ticks["hoist_speed_ref_m_s"])
    assert not isinstance(ctl.backend, FaultyBackend)


# ---------------------------------------------------------------------------- the table
@pytest.mark.parametrize(
    ("faults", "needle"),
    [
        ({"gap_burst_duration_s": 3.0}, "faults.gap_burst_duration_s: 3 s is outside"),
        ({"gap_dropout_rate_hz": -1.0}, "faults.gap_dropout_rate_hz: -1 1/s is outside"),
        ({"solver_fault": "crash"}, "faults.solver_fault: 'crash' is not one of"),
        ({"corrupt_field": "wind_m_s"}, "faults.corrupt_field: 'wind_m_s' is not one of"),
        ({"laser_on_fire": True}, "faults.laser_on_fire: unknown key"),
        ({"gap_burst_start_s": ["soon"]}, "faults.gap_burst_start_s: expected a list of numbers"),
        ({"drive_lag_factor": 0.5}, "faults.drive_lag_factor: 0.5 is outside"),
        ({"seed_offset": 1.5}, "faults.seed_offset: expected an integer"),
    ],
)
def test_bad_faults_table_names_the_key(make_scenario, faults, needle):
    with pytest.raises(ConfigError) as err:
        make_scenario({"faults": faults})
    assert needle in str(err.value)


def test_faults_table_reads_lists_and_infinities(make_scenario):
    sc = make_scenario(
        {
            "faults": {
                "gap_burst_start_s": [1, 5.5],
                "corrupt_value": float("inf"),
                "drive_stuck_duration_s": float("inf"),
            }
        }
    )
    assert sc.faults.gap_burst_start_s == (1.0, 5.5)
    assert sc.faults.corrupt_value == math.inf and sc.faults.active


def test_a_longer_run_sees_the_same_faults_first():
    cfg = FaultConfig(gap_dropout_rate_hz=3.0, gap_spike_rate_hz=2.0, stale_probability=0.05)
    short, long = _deliver(cfg, n_ticks=200), _deliver(cfg, n_ticks=600)
    assert short == long[:200]
