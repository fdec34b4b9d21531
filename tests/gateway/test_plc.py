"""The simulated PLC: a landing through OPC UA equals the same landing in process, and the PLC
falls back to its own safe stop when the gateway disappears.

Tolerance: with the lock-step handshake the plant does not advance before the command of
cycle k has been read, the doubles cross the wire bit for bit and the controller sees the same
measurements in the same order, so the two runs must be **identical**: every plant series and
every command bit-equal, the metrics equal (compared at a relative 1e-12, which they meet with
zero difference). Only the timing statistics (step and solve wall time) differ.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from typing import Any

import numpy as np
import pytest

pytest.importorskip("asyncua")

from controller.interface import Command, Measurement, Phase, Status, StepFlag  # noqa: E402
from gateway.plc import RemoteController, simulate_landing  # noqa: E402
from gateway.server import GatewayThread  # noqa: E402
from ship_model.errors import GantryMpcError  # noqa: E402
from sim.baselines import ReactiveBaseline  # noqa: E402
from sim.closed_loop import make_controller, run  # noqa: E402

TIMING = {"step_time_us", "solve_time_us", "step_time_all_us"}
REL_TOL = 1e-12


def _assert_same_run(r0: Any, r1: Any) -> None:
    m0, m1 = r0.metrics.to_dict(), r1.metrics.to_dict()
    assert m0.keys() == m1.keys()
    for key, v0 in m0.items():
        v1 = m1[key]
        if key in TIMING:
            assert v0["n"] == v1["n"]
        elif isinstance(v0, float) and not isinstance(v0, bool):
            assert v1 == pytest.approx(v0, rel=REL_TOL, abs=REL_TOL), key
        else:
            assert v1 == v0, key
    for key in ("step", "hoist_speed_ref_m_s", "phase", "status", "fallback", "gap_meas_m"):
        np.testing.assert_array_equal(r1.ticks[key], r0.ticks[key], err_msg=key)
    for key, a in r0.series.items():
        np.testing.assert_array_equal(r1.series[key], a, err_msg=key)


def test_reactive_landing_through_opcua_equals_in_process(paper_short: Any) -> None:
    sc = paper_short
    r0 = run(sc, make_controller("reactive", sc), controller_name="reactive")
    out = simulate_landing(sc, "reactive", response_timeout_s=30.0, watchdog_timeout_s=30.0)
    r1 = out.result
    assert r0.metrics.landed and r0.metrics.transferred  # a whole landing, not an approach
    _assert_same_run(r0, r1)
    n = r0.ticks["step"].size
    assert out.timing.failures == 0
    assert out.stats is not None and out.stats.steps == n
    assert out.stats.watchdog_trips == 0 and out.stats.limited_commands == 0
    assert out.timing.latency_s.size == n
    # The handshake's promise: the answer is in place when the Write returns.
    assert np.all(out.timing.reads == 1)


@pytest.mark.skipif(
    importlib.util.find_spec("controller.mpc") is None, reason="controller.mpc not available"
)
def test_mpc_landing_through_opcua_equals_in_process(paper_short: Any) -> None:
    # The first 8 s of the approach (160 steps; the MPC lands at ~17 s, which the benchmark
    # shows through OPC UA): the plans, flags, iterations and slack cross the wire unchanged.
    sc = paper_short.replace(sim=dataclasses.replace(paper_short.sim, duration_s=8.0))
    r0 = run(sc, make_controller("mpc", sc), controller_name="mpc")
    out = simulate_landing(sc, "mpc", response_timeout_s=60.0, watchdog_timeout_s=60.0)
    assert r0.metrics.min_gap_m < 10.0  # well under way (15 m at the start)
    _assert_same_run(r0, out.result)
    assert out.timing.failures == 0


@pytest.mark.skipif(
    importlib.util.find_spec("controller.mpc") is None, reason="controller.mpc not available"
)
def test_mpc_landing_with_the_deck_scanner_through_opcua_equals_in_process(
    paper_short: Any,
) -> None:
    # The scan's arrays cross the wire (layout 3): the same fused approach, flag for flag.
    sc = paper_short.replace(
        sim=dataclasses.replace(paper_short.sim, duration_s=6.0),
        deck_scanner=dataclasses.replace(paper_short.deck_scanner, enabled=True),
    )
    ctl = make_controller("mpc", sc)
    r0 = run(sc, ctl, controller_name="mpc")
    assert ctl.observer.scan.profile is not None  # the scans were fused in process
    out = simulate_landing(sc, "mpc", response_timeout_s=60.0, watchdog_timeout_s=60.0)
    _assert_same_run(r0, out.result)
    np.testing.assert_array_equal(out.result.ticks["flags"], r0.ticks["flags"])
    scan_absent = (r0.ticks["flags"].astype(np.int64) & int(StepFlag.SCAN_ABSENT)) != 0
    assert not scan_absent.any()


def test_step_in_a_worker_thread_gives_the_same_commands(paper_short: Any) -> None:
    # GatewayConfig.step_in_thread: the step leaves the event loop, the answer is still in
    # place when the Write returns (the write callback awaits it).
    sc = paper_short.replace(sim=dataclasses.replace(paper_short.sim, duration_s=6.0))
    r0 = run(sc, make_controller("reactive", sc), controller_name="reactive")
    out = simulate_landing(sc, "reactive", step_in_thread=True, watchdog_timeout_s=30.0)
    _assert_same_run(r0, out.result)
    assert np.all(out.timing.reads == 1)


def test_plc_falls_back_when_the_gateway_dies(paper_short: Any, helpers: Any) -> None:
    task = paper_short.task()
    cfg = helpers.gateway_config(paper_short)
    dv = cfg.max_accel_m_s2 * cfg.control_period_s
    gw = GatewayThread(ReactiveBaseline(task), cfg).start()
    plc = RemoteController(gw.endpoint, response_timeout_s=3.0, request_timeout_s=3.0)
    try:
        plc.connect()
        assert plc.gateway_config["max_accel_m_s2"] == cfg.max_accel_m_s2
        plc.reset()

        def meas(k: int) -> Measurement:
            return Measurement(0.05 * k, 14.0, 20.0, 0.0, 36_000.0 * 9.81)

        u = 0.0
        for k in range(1, 21):
            cmd = plc.step(meas(k))
            assert cmd.status == Status.OK
            u = cmd.hoist_speed_ref_m_s
        assert u < -10 * dv
        gw.stop()
        us = [u]
        for k in range(21, 26):  # never raises: the PLC's own ramp to zero
            cmd = plc.step(meas(k))
            assert cmd.status == Status.STALE_MEASUREMENT and cmd.fallback
            assert cmd.flags & StepFlag.INTERNAL_ERROR
            us.append(cmd.hoist_speed_ref_m_s)
        steps = np.diff(us)
        assert np.all(steps > 0) and np.all(steps <= dv * (1 + 1e-12))
        assert plc.failures == 5 and plc.timing.failures == 5
        assert math.isnan(plc.timing.latency_s[-1])
    finally:
        plc.close()
        gw.stop()


def test_connect_to_nothing_raises_a_project_error() -> None:
    plc = RemoteController("opc.tcp://127.0.0.1:1", request_timeout_s=2.0)
    with pytest.raises(GantryMpcError, match="cannot connect"):
        plc.connect()


def test_unreadable_command_nodes_read_as_a_failed_command() -> None:
    from gateway.plc import _command_value
    from gateway.server import COMMAND_FIELDS

    cmd = Command(**{name: _command_value(name, None) for name in COMMAND_FIELDS})
    assert math.isnan(cmd.hoist_speed_ref_m_s)  # fails the PLC's own finiteness check
    assert cmd.status == Status.SOLVER_FAILED and cmd.phase == Phase.APPROACH
    assert (cmd.iterations, cmd.flags, cmd.solve_time_s, cmd.fallback) == (0, 0, 0.0, False)
    assert math.isnan(cmd.touchdown_time_s)


@pytest.mark.skipif(
    importlib.util.find_spec("controller.mpc") is None, reason="controller.mpc not available"
)
def test_mpc_landing_after_an_observe_hold_through_opcua_equals_in_process(
    paper_short: Any,
) -> None:
    # ``Measurement.observe_only`` (layout 4): the 3 s the hoist is held before the descent
    # run the controller's ``observe`` through the gateway, then the same descent, bit for bit.
    hold_s = 3.0
    sc = paper_short.replace(
        sim=dataclasses.replace(paper_short.sim, duration_s=6.0, observe_before_descent_s=hold_s)
    )
    ctl = make_controller("mpc", sc)
    r0 = run(sc, ctl, controller_name="mpc")
    out = simulate_landing(sc, "mpc", response_timeout_s=60.0, watchdog_timeout_s=60.0)
    _assert_same_run(r0, out.result)
    np.testing.assert_array_equal(out.result.ticks["flags"], r0.ticks["flags"])
    n_held = round(hold_s / sc.sim.control_period_s)
    n = r0.ticks["step"].size
    assert out.stats is not None and out.stats.steps == n_held + n
    assert out.timing.latency_s.size == n_held + n
    assert out.stats.limited_commands == 0


class _Observer:
    """A controller with an ``observe`` that returns ``bits`` (or raises), counting calls."""

    def __init__(self, inner: ReactiveBaseline, bits: Any) -> None:
        self.inner, self.bits, self.observed, self.stepped = inner, bits, 0, 0

    def reset(self) -> None:
        self.inner.reset()

    def step(self, measurement: Measurement) -> Command:
        self.stepped += 1
        return self.inner.step(measurement)

    def observe(self, measurement: Measurement) -> Any:
        self.observed += 1
        if isinstance(self.bits, Exception):
            raise self.bits
        return self.bits


@pytest.mark.parametrize(
    ("bits", "status", "flags"),
    [
        (int(StepFlag.GAP_DROPOUT), Status.GAP_DROPOUT, StepFlag.GAP_DROPOUT),
        (0, Status.OK, StepFlag.NONE),
        (RuntimeError("observer"), Status.SOLVER_FAILED, StepFlag.INTERNAL_ERROR),
        ("0", Status.SOLVER_FAILED, StepFlag.INTERNAL_ERROR),  # not an int
        (None, Status.OK, None),  # no observe at all (a baseline)
    ],
)
def test_observe_only_ticks_answer_zero_and_never_step(
    paper_short: Any, helpers: Any, bits: Any, status: Status, flags: StepFlag | None
) -> None:
    task = paper_short.task()
    cfg = helpers.gateway_config(paper_short)
    inner = ReactiveBaseline(task)
    ctl: Any = inner if flags is None else _Observer(inner, bits)
    gw = GatewayThread(ctl, cfg).start()
    plc = RemoteController(gw.endpoint, response_timeout_s=30.0, request_timeout_s=30.0)
    try:
        plc.connect()
        plc.reset()

        def meas(k: int) -> Measurement:
            return Measurement(0.05 * k, 14.0, 20.0, 0.0, 36_000.0 * 9.81)

        for k in range(1, 6):
            got = plc.observe(meas(k))
            cmd = plc.last_command
            assert cmd is not None and cmd.hoist_speed_ref_m_s == 0.0
            assert cmd.status == status and not cmd.fallback
            assert got == int(cmd.flags) == int(StepFlag.OBSERVING | (flags or 0))
        for k in range(6, 9):  # the mode cleared: the controller steps again
            cmd = plc.step(meas(k))
            assert not cmd.flags & StepFlag.OBSERVING
        if flags is not None:
            assert (ctl.observed, ctl.stepped) == (5, 3)
        assert gw.server.stats.steps == 8
    finally:
        plc.close()
        gw.stop()
