"""The gateway server: configuration checks, the handshake, bad inputs, controller failures,
the limiter and the watchdog (through a real OPC UA client on loopback)."""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

import numpy as np
import pytest

pytest.importorskip("asyncua")

from asyncua import ua  # noqa: E402

from controller.interface import Command, Measurement, Phase, Status, StepFlag  # noqa: E402
from gateway import nodes as N  # noqa: E402
from gateway.plc import PlcClient  # noqa: E402
from gateway.ramp import JerkLimitedStop  # noqa: E402
from gateway.server import COMMAND_FIELDS, GatewayConfig, GatewayThread, check_endpoint  # noqa: E402
from ship_model.constants import G_M_S2  # noqa: E402
from ship_model.errors import ConfigError  # noqa: E402
from sim.baselines import ReactiveBaseline  # noqa: E402

# ---------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    "endpoint, match",
    [
        ("opc.tcp://0.0.0.0:4840", "loopback"),
        ("opc.tcp://192.168.1.10:4840", "loopback"),
        ("opc.tcp://plc.example.com:4840", "loopback"),
        ("http://127.0.0.1:4840", "opc.tcp"),
        ("opc.tcp://127.0.0.1", "no port"),
        ("opc.tcp://127.0.0.1:99999", "port"),
    ],
)
def test_endpoint_must_be_loopback_opc_tcp(endpoint: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GatewayConfig(endpoint=endpoint)


def test_loopback_endpoints_accepted() -> None:
    assert check_endpoint("opc.tcp://127.0.0.1:4840") == ("127.0.0.1", 4840)
    assert check_endpoint("opc.tcp://localhost:0/gantry") == ("localhost", 0)
    assert check_endpoint("opc.tcp://[::1]:4841")[1] == 4841


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"watchdog_timeout_s": 0.0}, "watchdog_timeout_s"),
        ({"watchdog_timeout_s": 0.1, "watchdog_period_s": 0.2}, "watchdog_period_s"),
        ({"max_accel_m_s2": -1.0}, "max_accel_m_s2"),
        ({"max_speed_m_s": math.nan}, "max_speed_m_s"),
        ({"control_period_s": 5.0}, "control_period_s"),
        ({"history_size": 1.5}, "history_size"),
        ({"step_in_thread": "yes"}, "step_in_thread"),
        ({"landing_point_m": (1.0, 2.0)}, "landing_point_m"),
    ],
)
def test_bad_config_names_the_field(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        GatewayConfig(**changes)


def test_config_from_task(paper_short: Any) -> None:
    task = paper_short.task()
    cfg = GatewayConfig.from_task(task, controller_name="reactive")
    assert cfg.max_speed_m_s == task.hoist.max_speed_m_s
    assert cfg.max_accel_m_s2 == task.hoist.max_accel_m_s2
    assert cfg.control_period_s == task.control_period_s
    assert cfg.landing_point_m == (task.x_m, task.y_m, task.surface_height_m)
    assert cfg.container_mass_kg == task.container_mass_kg


# ---------------------------------------------------------------------------- helpers


def _meas(k: int, **over: float) -> Measurement:
    """A plausible sample at tick k: container 14 m above the deck, hanging on the rope."""
    vals = {
        "time_s": 0.05 * k,
        "gap_m": 14.0,
        "hoist_position_m": 20.0,
        "hoist_speed_m_s": 0.0,
        "rope_force_n": 36_000.0 * G_M_S2,
        "heel_rad": math.nan,
        "heel_rate_rad_s": 0.0,
    }
    vals.update(over)
    return Measurement(**vals)


def _items(m: Measurement, seq: int, **over: Any) -> list[tuple[str, Any]]:
    # (``observe_only``, a held mode, is not written: it stays false, the controller steps)
    vals = {f: getattr(m, f) for f in N.MEASUREMENT_WRITE_ORDER if hasattr(m, f)}
    for f in ("scan_y_m", "scan_z_m"):  # no scan: an empty array
        vals[f] = [] if vals[f] is None else [float(x) for x in vals[f]]
    vals["sequence"] = seq
    vals.update(over)
    return [(name, vals[name]) for name in N.MEASUREMENT_WRITE_ORDER if name in vals]


async def _answer(plc: PlcClient, seq: int) -> Any:
    """Read the command; the gateway answers inside the Write, so one read must do."""
    got, cmd, _ = await plc.read_command()
    assert got == seq
    return cmd


# ---------------------------------------------------------------------------- handshake


def test_config_nodes_and_write_access(
    switchable_gateway: Any, paper_short: Any, helpers: Any
) -> None:
    gw, _ = switchable_gateway

    async def body() -> None:
        async with PlcClient(gw.endpoint) as plc:
            cfg = plc.config
            task = paper_short.task()
            assert cfg["layout_version"] == N.LAYOUT_VERSION
            assert cfg["controller"] == "reactive"
            assert cfg["landing_y_m"] == task.y_m
            assert cfg["container_mass_kg"] == task.container_mass_kg
            assert cfg["max_accel_m_s2"] == task.hoist.max_accel_m_s2
            # The command is the gateway's: a client may not write it.
            codes = await plc._client.uaclient.write_attributes(
                [plc.node_id(N.COMMAND, "hoist_speed_ref_m_s")],
                [ua.DataValue(ua.Variant(-1.0, ua.VariantType.Double))],
                ua.AttributeIds.Value,
            )
            assert not codes[0].is_good()
            got, cmd, _ = await plc.read_command()
            assert cmd.hoist_speed_ref_m_s != -1.0

    helpers.run_async(body())


def test_values_pass_exactly_and_one_step_per_sequence(
    switchable_gateway: Any, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        steps0 = gw.server.stats.steps
        m = _meas(
            1, gap_m=0.1 + 0.2, hoist_position_m=1.0 / 3.0, heel_rad=-1e-300, scan_time_s=0.04
        )
        ex = await plc.exchange(m)
        assert ex.reads == 1  # the command was in place when the Write returned
        assert ctrl.received[-1] == m  # bit-exact doubles (no NaN: NaN != NaN)
        # A retry of the same sequence is ignored; a new one steps once.
        codes = await plc.write_values(_items(_meas(2), ex.sequence))
        assert all(c.is_good() for c in codes)
        assert gw.server.stats.steps == steps0 + 1
        dup = (await plc.read_group(N.DIAGNOSTICS))["duplicate_sequences"]
        assert dup >= 1
        ex2 = await plc.exchange(_meas(2))
        assert ex2.sequence == ex.sequence + 1
        assert gw.server.stats.steps == steps0 + 2
        assert ex2.command.status == Status.OK

    helpers.plc_session(gw, ctrl, body)


def test_a_deck_scan_passes_exactly_and_an_empty_one_is_none(
    switchable_gateway: Any, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway
    y = np.linspace(-11.0, 11.0, 1000) / 3.0  # the most points a scan may have
    z = np.full(1000, 1.0 / 7.0)
    z[::50] = math.nan  # rays without a return

    async def body(plc: PlcClient) -> None:
        ex = await plc.exchange(_meas(1, scan_time_s=0.02, scan_y_m=y, scan_z_m=z))
        got = ctrl.received[-1]
        assert got.scan_time_s == 0.02
        np.testing.assert_array_equal(np.asarray(got.scan_y_m), y)  # bit-exact doubles
        np.testing.assert_array_equal(np.asarray(got.scan_z_m), z)  # (NaN where NaN)
        assert not ex.command.flags & StepFlag.BAD_SCAN
        ex = await plc.exchange(_meas(2))  # no scan: empty arrays, NaN time
        got = ctrl.received[-1]
        assert got.scan_y_m is None and got.scan_z_m is None and math.isnan(got.scan_time_s)
        assert not ex.command.flags & StepFlag.BAD_SCAN
        assert ex.command.status == Status.OK

    helpers.plc_session(gw, ctrl, body)


@pytest.mark.parametrize(
    "value",
    [
        [0.5] * 1001,  # more points than MAX_SCAN_POINTS
        ua.Variant(2.0, ua.VariantType.Double),  # a scalar where the array goes
    ],
    ids=["too_long", "scalar"],
)
def test_a_malformed_scan_array_is_no_scan_with_bad_scan(
    switchable_gateway: Any, value: Any, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        await plc.exchange(_meas(1))
        seq = (await plc.read_command())[0] + 1
        over = dict(scan_y_m=value, scan_z_m=[0.5] * 1001, scan_time_s=0.02)
        codes = await plc.write_values(_items(_meas(2), seq, **over))
        assert codes[-1].is_good()
        cmd = await _answer(plc, seq)
        assert cmd.flags & StepFlag.BAD_SCAN
        assert cmd.status == Status.BAD_MEASUREMENT
        assert ctrl.received[-1].scan_y_m is None and ctrl.received[-1].scan_z_m is None
        assert math.isfinite(cmd.hoist_speed_ref_m_s)

    helpers.plc_session(gw, ctrl, body)


def test_every_command_field_reaches_the_plc(switchable_gateway: Any, helpers: Any) -> None:
    gw, ctrl = switchable_gateway
    sent = Command(
        hoist_speed_ref_m_s=0.0,
        phase=Phase.TOUCHDOWN,
        status=Status.OUTLIER_REJECTED,
        fallback=True,
        solve_time_s=1.25e-4,
        step_time_s=3.5e-4,
        iterations=17,
        slack_m=0.03125,
        flags=int(StepFlag.GAP_OUTLIER | StepFlag.GAP_DRIFT | StepFlag.SCAN_OUTLIER),  # bit 35
        touchdown_time_s=2.5,
        touchdown_rel_velocity_m_s=-0.0125,
    )
    assert sorted(COMMAND_FIELDS) == sorted(n for n in _command_nodes() if n != "sequence")

    async def body(plc: PlcClient) -> None:
        ctrl.fixed_u_m_s, ctrl.mode = 0.0, "hold"  # the limiter ramps back to standstill
        for k in range(1, 101):
            if (await plc.exchange(_meas(k))).command.hoist_speed_ref_m_s == 0.0:
                break
        ctrl.fixed_command, ctrl.mode = sent, "fixed"
        got = (await plc.exchange(_meas(k + 1))).command
        ctrl.mode = "ok"
        for name in COMMAND_FIELDS:
            assert getattr(got, name) == getattr(sent, name), name
            assert getattr(got, name) != getattr(Command(1.0, Phase.APPROACH, Status.OK), name)

    helpers.plc_session(gw, ctrl, body)


def _command_nodes() -> list[str]:
    return [n.name for n in N.NODES if n.group == N.COMMAND]


# ---------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    "variant",
    [
        ua.Variant("12.0", ua.VariantType.String),
        ua.Variant(12.0, ua.VariantType.Float),
        ua.Variant(12, ua.VariantType.Int32),
        ua.Variant(True, ua.VariantType.Boolean),
    ],
    ids=["string", "float32", "int32", "bool"],
)
def test_wrong_type_is_refused_and_reported(
    switchable_gateway: Any, variant: ua.Variant, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        await plc.exchange(_meas(1))
        bad0 = gw.server.stats.bad_inputs
        seq = (await plc.read_command())[0] + 1
        codes = await plc.write_values(_items(_meas(2), seq, gap_m=variant))
        assert codes[N.MEASUREMENT_WRITE_ORDER.index("gap_m")].value == (
            ua.StatusCodes.BadTypeMismatch
        )
        assert codes[-1].is_good()
        cmd = await _answer(plc, seq)
        assert cmd.status == Status.BAD_MEASUREMENT
        assert cmd.flags & StepFlag.BAD_GAP
        assert math.isnan(ctrl.received[-1].gap_m)  # not the previous cycle's 14 m
        assert math.isfinite(cmd.hoist_speed_ref_m_s)
        assert abs(cmd.hoist_speed_ref_m_s) <= gw.server.config.max_speed_m_s
        assert gw.server.stats.bad_inputs == bad0 + 1
        # The gateway carries on: the next good cycle is nominal.
        ex = await plc.exchange(_meas(3))
        assert ex.command.status == Status.OK

    helpers.plc_session(gw, ctrl, body)


@pytest.mark.parametrize(
    "field, value",
    [
        ("time_s", math.nan),
        ("hoist_position_m", math.nan),
        ("hoist_speed_m_s", math.inf),
        ("gap_m", -math.inf),
    ],
)
def test_non_finite_values_give_bad_measurement(
    switchable_gateway: Any,
    field: str,
    value: float,
    helpers: Any,
) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        await plc.exchange(_meas(1))
        ex = await plc.exchange(_meas(2, **{field: value}))
        assert ex.command.status == Status.BAD_MEASUREMENT
        assert ex.command.fallback
        assert math.isfinite(ex.command.hoist_speed_ref_m_s)

    helpers.plc_session(gw, ctrl, body)


def test_nan_gap_is_a_dropout(switchable_gateway: Any, helpers: Any) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        await plc.exchange(_meas(1))
        ex = await plc.exchange(_meas(2, gap_m=math.nan))
        assert ex.command.status == Status.GAP_DROPOUT
        assert not ex.command.flags & StepFlag.BAD_GAP

    helpers.plc_session(gw, ctrl, body)


def test_bad_status_code_and_missing_fields(switchable_gateway: Any, helpers: Any) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        await plc.exchange(_meas(1))
        seq = (await plc.read_command())[0] + 1
        bad = ua.DataValue(
            ua.Variant(20.0, ua.VariantType.Double),
            StatusCode=ua.StatusCode(ua.StatusCodes.BadSensorFailure),
        )
        codes = await plc.write_values(_items(_meas(2), seq, hoist_position_m=bad))
        assert all(c.is_good() for c in codes)
        cmd = await _answer(plc, seq)
        assert cmd.status == Status.BAD_MEASUREMENT
        assert cmd.flags & StepFlag.BAD_POSITION
        assert math.isnan(ctrl.received[-1].hoist_position_m)
        # Only the sequence written: every required field is missing this cycle.
        codes = await plc.write_values([("sequence", seq + 1)])
        cmd = await _answer(plc, seq + 1)
        required = StepFlag.BAD_TIME | StepFlag.BAD_GAP | StepFlag.BAD_POSITION
        required |= StepFlag.BAD_SPEED
        assert cmd.flags & required == required
        assert not cmd.flags & (StepFlag.BAD_ROPE_FORCE | StepFlag.BAD_HEEL)
        assert cmd.status == Status.BAD_MEASUREMENT

    helpers.plc_session(gw, ctrl, body)


def test_sequence_of_wrong_type_does_not_step(switchable_gateway: Any, helpers: Any) -> None:
    gw, ctrl = switchable_gateway

    async def body(plc: PlcClient) -> None:
        ex = await plc.exchange(_meas(1))
        steps0 = gw.server.stats.steps
        codes = await plc.write_values(
            _items(_meas(2), 0, sequence=ua.Variant(ex.sequence + 1, ua.VariantType.Int64))
        )
        assert codes[-1].value == ua.StatusCodes.BadTypeMismatch
        assert gw.server.stats.steps == steps0
        assert (await plc.read_command())[0] == ex.sequence

    helpers.plc_session(gw, ctrl, body)


# ---------------------------------------------------------------------------- controller faults


@pytest.mark.parametrize("mode", ["raise", "nan", "garbage"])
def test_controller_failure_gives_safe_command(
    switchable_gateway: Any, mode: str, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        u = 0.0
        for k in range(1, 11):  # the reactive baseline ramps the lowering speed up
            u = (await plc.exchange(_meas(k))).command.hoist_speed_ref_m_s
        assert u < -5 * dv
        errors0 = gw.server.stats.internal_errors
        ctrl.mode = mode
        cmd = (await plc.exchange(_meas(11))).command
        assert cmd.status == Status.SOLVER_FAILED
        assert cmd.fallback
        assert cmd.flags & StepFlag.INTERNAL_ERROR
        assert cmd.hoist_speed_ref_m_s == pytest.approx(u + dv, abs=1e-12)  # decelerates
        assert gw.server.stats.internal_errors == errors0 + 1
        diag = await plc.read_group(N.DIAGNOSTICS)
        assert diag["last_error"]
        ctrl.mode = "ok"
        cmd = (await plc.exchange(_meas(12))).command
        assert cmd.status in (Status.OK, Status.COMMAND_LIMITED)

    helpers.plc_session(gw, ctrl, body)


def test_limiter_clips_a_command_beyond_the_limits(switchable_gateway: Any, helpers: Any) -> None:
    gw, ctrl = switchable_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        u0 = (await plc.exchange(_meas(1))).command.hoist_speed_ref_m_s
        ctrl.mode = "too_fast"  # asks for -5 m/s at once
        us = [u0]
        for k in range(2, 62):
            cmd = (await plc.exchange(_meas(k))).command
            assert cmd.status == Status.COMMAND_LIMITED
            us.append(cmd.hoist_speed_ref_m_s)
        steps = [b - a for a, b in zip(us, us[1:], strict=False)]
        assert max(abs(s) for s in steps) <= dv * (1 + 1e-9)
        assert min(us) == -cfg.max_speed_m_s  # reached and held the speed limit exactly
        assert cmd.flags & StepFlag.SPEED_CLIPPED

    helpers.plc_session(gw, ctrl, body)


@pytest.mark.parametrize("measured_m_s", [0.0, -0.24, 0.1])
def test_reset_restarts_the_limiter_from_the_measured_speed(
    switchable_gateway: Any, measured_m_s: float, helpers: Any
) -> None:
    # A landing commanded at -0.24 m/s, then Reset(): the next command starts from the hoist
    # speed the PLC reports, within one limiter step (max_accel * period) of it.
    gw, ctrl = switchable_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        ctrl.fixed_u_m_s, ctrl.mode = -0.24, "hold"
        for k in range(1, 40):
            u = (await plc.exchange(_meas(k))).command.hoist_speed_ref_m_s
            if u == -0.24:
                break
        assert u == -0.24
        await plc.reset()
        cmd = (await plc.exchange(_meas(1, hoist_speed_m_s=measured_m_s))).command
        u = cmd.hoist_speed_ref_m_s
        assert abs(u - measured_m_s) <= dv * (1 + 1e-9)
        if abs(-0.24 - measured_m_s) > dv:
            assert u == pytest.approx(measured_m_s - dv, abs=1e-12)  # towards the request
            assert cmd.status == Status.COMMAND_LIMITED and cmd.flags & StepFlag.ACCEL_CLIPPED
        else:
            assert u == -0.24 and cmd.status == Status.OK  # reachable: passed unchanged
        # The restart happens once: the following step is limited from the last command.
        u2 = (
            await plc.exchange(_meas(2, hoist_speed_m_s=measured_m_s))
        ).command.hoist_speed_ref_m_s
        assert abs(u2 - u) <= dv * (1 + 1e-9)
        ctrl.mode = "ok"

    helpers.plc_session(gw, ctrl, body)


def test_reset_with_a_non_finite_speed_keeps_the_last_command(
    switchable_gateway: Any, helpers: Any
) -> None:
    gw, ctrl = switchable_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        ctrl.fixed_u_m_s, ctrl.mode = -0.24, "hold"
        for k in range(1, 40):
            if (await plc.exchange(_meas(k))).command.hoist_speed_ref_m_s == -0.24:
                break
        await plc.reset()
        ctrl.fixed_u_m_s = 0.0
        cmd = (await plc.exchange(_meas(1, hoist_speed_m_s=math.nan))).command
        assert cmd.hoist_speed_ref_m_s == pytest.approx(-0.24 + dv, abs=1e-12)
        # The next finite speed restarts it.
        cmd = (await plc.exchange(_meas(2, hoist_speed_m_s=0.0))).command
        assert cmd.hoist_speed_ref_m_s == 0.0
        ctrl.mode = "ok"

    helpers.plc_session(gw, ctrl, body)


# ---------------------------------------------------------------------------- watchdog

WATCHDOG_TIMEOUT_S = 1.0


@pytest.fixture(scope="module")
def watchdog_gateway(paper_short: Any, helpers: Any) -> Any:
    ctrl = helpers.SwitchableController(ReactiveBaseline(paper_short.task()))
    cfg = helpers.gateway_config(
        paper_short, watchdog_timeout_s=WATCHDOG_TIMEOUT_S, watchdog_period_s=0.02
    )
    with GatewayThread(ctrl, cfg) as gw:
        yield gw, ctrl


def _check_ramp(gw: Any, ramp: Any, a0_m_s2: float) -> None:
    """The watchdog's commands follow the jerk-limited stop planned at the trip from the last
    step's speed and ``a0_m_s2``, sampled at their own times, and end at rest."""
    cfg = gw.server.config
    stop, t_trip = gw.server.watchdog_stop
    u0 = ramp[0].command.hoist_speed_ref_m_s
    expected = JerkLimitedStop.plan(
        v0_m_s=u0,
        a0_m_s2=a0_m_s2,
        max_accel_m_s2=cfg.max_accel_m_s2,
        max_jerk_m_s3=cfg.max_jerk_m_s3,
    )
    assert stop == expected
    us = [r.command.hoist_speed_ref_m_s for r in ramp[1:]]
    ts = [r.server_time_s - t_trip for r in ramp[1:]]
    assert us == [stop.speed_at(t) for t in ts]
    assert all(t >= 0.0 for t in ts)
    # Monotone towards zero, never faster than the acceleration limit.
    for k in range(len(us) - 1):
        dv_m_s = (us[k + 1] - us[k]) * math.copysign(1.0, -u0)
        assert 0.0 <= dv_m_s <= cfg.max_accel_m_s2 * (ts[k + 1] - ts[k]) + 1e-12
    assert all(r.command.status == Status.STALE_MEASUREMENT for r in ramp[1:])
    assert all(r.command.fallback for r in ramp[1:])
    assert us[-1] == 0.0
    first_zero = ts[us.index(0.0)]
    assert stop.duration_s <= first_zero <= stop.duration_s + 1.0  # ticks of 20 ms, a busy CPU


def test_stalled_plc_trips_the_watchdog(watchdog_gateway: Any, helpers: Any) -> None:
    gw, ctrl = watchdog_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        for k in range(1, 16):
            ex = await plc.exchange(_meas(k))
        u_stall = ex.command.hoist_speed_ref_m_s
        assert u_stall < -10 * dv
        trips0 = gw.server.stats.watchdog_trips
        # Stall: only read (reads are not measurements) until the hoist is stopped.
        deadline = time.monotonic() + 60.0
        for _ in range(3000):
            got, cmd, _ = await plc.read_command()
            if cmd.status == Status.STALE_MEASUREMENT and cmd.hoist_speed_ref_m_s == 0.0:
                break
            assert time.monotonic() < deadline, "watchdog did not stop the hoist"
            await asyncio.sleep(0.02)
        assert got == ex.sequence  # the watchdog answers no measurement
        assert cmd.fallback and cmd.flags & StepFlag.STALE_TIME
        diag = await plc.read_group(N.DIAGNOSTICS)
        assert diag["watchdog_tripped"] is True
        assert diag["measurement_age_s"] > WATCHDOG_TIMEOUT_S
        assert gw.server.stats.watchdog_trips == trips0 + 1
        # The ramp: from the last step's command to zero, never faster than a_max.
        hist = gw.server.history
        last_step = max(i for i, r in enumerate(hist) if r.source == "step")
        ramp = hist[last_step:]
        assert all(r.source == "watchdog" for r in ramp[1:]) and len(ramp) > 2
        # Not before the timeout (0.9: the record's clock starts after the receipt).
        assert ramp[1].server_time_s - ramp[0].server_time_s >= 0.9 * WATCHDOG_TIMEOUT_S
        _check_ramp(gw, ramp, 0.0)  # the reference was held since the last step
        # Fresh measurements end the trip; the limiter ramps the controller back in.
        ex = await plc.exchange(_meas(16))
        assert ex.command.status == Status.COMMAND_LIMITED
        assert ex.command.flags & StepFlag.ACCEL_CLIPPED
        assert abs(ex.command.hoist_speed_ref_m_s) <= dv * (1 + 1e-9)
        assert (await plc.read_group(N.DIAGNOSTICS))["watchdog_tripped"] is False

    helpers.plc_session(gw, ctrl, body)


def test_frozen_time_stamp_trips_the_watchdog(watchdog_gateway: Any, helpers: Any) -> None:
    gw, ctrl = watchdog_gateway
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s

    async def body(plc: PlcClient) -> None:
        for k in range(1, 16):
            ex = await plc.exchange(_meas(k))
        ctrl.fixed_u_m_s = ex.command.hoist_speed_ref_m_s
        assert ctrl.fixed_u_m_s < -10 * dv
        ctrl.mode = "hold"  # a controller that would keep lowering on stale data
        trips0 = gw.server.stats.watchdog_trips
        n_steps0 = len(ctrl.received)
        # The PLC keeps cycling, but its samples carry the same time stamp (k = 15).
        deadline = time.monotonic() + 60.0
        for _ in range(1200):
            ex = await plc.exchange(_meas(15))
            assert ex.reads == 1  # every cycle is answered ...
            cmd = ex.command
            if cmd.status == Status.STALE_MEASUREMENT and cmd.hoist_speed_ref_m_s == 0.0:
                break
            assert time.monotonic() < deadline, "the frozen time stamp did not trip"
            await asyncio.sleep(0.02)
        assert gw.server.stats.watchdog_trips == trips0 + 1
        assert len(ctrl.received) > n_steps0  # ... and the controller kept stepping
        hist = gw.server.history
        # From the last fresh measurement's answer on: the controller's speed until the
        # timeout, then the safe ramp (answers and watchdog ticks alike).
        fresh_seq = ex.sequence - (len(ctrl.received) - n_steps0)
        i0 = max(i for i, r in enumerate(hist) if r.sequence == fresh_seq)
        tail = hist[i0:]
        i_trip = next(i for i, r in enumerate(tail) if r.command.status != Status.OK)
        assert all(r.command.hoist_speed_ref_m_s == ctrl.fixed_u_m_s for r in tail[:i_trip])
        t_trip = tail[i_trip].server_time_s - tail[0].server_time_s
        assert t_trip >= 0.9 * WATCHDOG_TIMEOUT_S
        _check_ramp(gw, tail[i_trip - 1 :], 0.0)  # a controller holding its speed
        # An advancing time stamp ends it.
        ctrl.mode = "ok"
        ex = await plc.exchange(_meas(16))
        assert ex.command.status != Status.STALE_MEASUREMENT
        assert abs(ex.command.hoist_speed_ref_m_s) <= dv * (1 + 1e-9)

    helpers.plc_session(gw, ctrl, body)
