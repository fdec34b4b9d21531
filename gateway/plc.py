"""The simulated PLC: the sim plant as an OPC UA client of the gateway (see gateway/README.md).

`PlcClient` (asyncio) speaks the gateway's handshake: one Write request with the measurement
nodes and, last, a new ``Measurement.sequence``; then Read requests of the ``Command`` nodes until
``Command.sequence`` answers it (normally the first read: the gateway steps inside the Write).

`RemoteController` wraps a `PlcClient` as a synchronous `HoistController`, so that
`sim.closed_loop.run` drives the plant and the sensors exactly as in process while every
controller step crosses the network (lock-step: the plant does not advance until the command of
cycle ``k`` has been read). It owns a private event loop that runs only during its calls; it
must not be used from inside a running event loop. Optionally it paces the cycles on the wall
clock (``period_s``) like a real PLC task. If the gateway does not answer within
``response_timeout_s`` (or the connection fails), ``step`` returns the PLC's own safe command
(decelerate to zero at the gateway's acceleration limit, ``Status.STALE_MEASUREMENT``) and
never raises.

`simulate_landing` runs one scenario through a gateway (its own, in a background thread, or an
external one given by endpoint) and returns the `SimResult`, the PLC's timing and the gateway's
counters. ``python -m gateway.cli plc --endpoint URL`` runs it against ``gantry-mpc serve``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from asyncua import Client, ua

from controller.interface import Command, HoistController, Measurement, Phase, Status, StepFlag
from gateway import nodes as N
from gateway.security import ClientSecurity, SecurityConfig
from gateway.server import COMMAND_FIELDS, GatewayConfig, GatewayStats, GatewayThread
from ship_model.errors import GantryMpcError, require_range

__all__ = [
    "Exchange",
    "GatewayRun",
    "PlcClient",
    "PlcTiming",
    "RemoteController",
    "simulate_landing",
]

logger = logging.getLogger(__name__)

_U32 = 0xFFFFFFFF
_MEAS_TYPES = {
    name: getattr(ua.VariantType, N.node(N.MEASUREMENT, name).data_type)
    for name in N.MEASUREMENT_WRITE_ORDER
}
#: The `Measurement` fields that have nodes (all of them).
_MEAS_FIELDS = tuple(f for f in dataclasses.fields(Measurement) if f.name in _MEAS_TYPES)
#: The fields written as arrays (the deck scan's points; None is written as an empty array).
_MEAS_ARRAYS = frozenset(n for n in _MEAS_TYPES if N.node(N.MEASUREMENT, n).is_array)
#: A `Command` field's default, for a node read without a usable value (nan: it has none).
_CMD_DEFAULTS: dict[str, Any] = {
    f.name: math.nan if f.default is dataclasses.MISSING else f.default
    for f in dataclasses.fields(Command)
}


class GatewayTimeoutError(GantryMpcError, TimeoutError):
    """The gateway did not answer a measurement within the response timeout."""


@dataclass(frozen=True)
class Exchange:
    """One PLC cycle's round trip.

    Attributes
    ----------
    sequence : int
        The measurement's sequence number.
    command : Command
        The gateway's answer.
    t_write_s : float
        ``time.perf_counter()`` when the Write request was issued, s.
    write_s : float
        Duration of the Write request (the gateway steps inside it), s.
    latency_s : float
        From issuing the Write to receiving the Read response that holds the answer, s.
    reads : int
        Read requests needed (1 when the command was ready at the Write response).
    heartbeat : int
        ``Diagnostics.heartbeat`` read with the command.
    """

    sequence: int
    command: Command
    t_write_s: float
    write_s: float
    latency_s: float
    reads: int
    heartbeat: int


def _enum(cls: Any, value: Any, default: Any) -> Any:
    try:
        return cls(int(value))
    except (TypeError, ValueError):
        return default


def _command_value(name: str, value: Any) -> Any:
    """A ``Command.<name>`` node's value (None if unreadable) as the `Command` field.

    A missing or mistyped number gives the field's default (nan for the speed reference, which
    then fails the PLC's own check); an unknown status reads as ``SOLVER_FAILED``.
    """
    if name == "phase":
        return _enum(Phase, value, Phase.APPROACH)
    if name == "status":
        return _enum(Status, value, Status.SOLVER_FAILED)
    data_type = N.node(N.COMMAND, name).data_type
    if data_type == "Double":
        return float(value) if isinstance(value, float) else _CMD_DEFAULTS[name]
    if data_type == "Boolean":
        return bool(value)
    return int(value or _CMD_DEFAULTS[name])


class PlcClient:
    """Asyncio OPC UA client speaking the gateway's handshake.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://host:port[/path]`` of the gateway.
    request_timeout_s : float
        Timeout of each OPC UA request, s.
    security : gateway.security.ClientSecurity, optional
        Certificate, policy and user for a secured gateway (None: policy None, anonymous).
    """

    def __init__(
        self,
        endpoint: str,
        *,
        request_timeout_s: float = 10.0,
        security: ClientSecurity | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.security = security
        self._client = Client(endpoint, timeout=request_timeout_s)
        self._ids: dict[str, ua.NodeId] = {}
        self._ns: int | None = None
        #: The gateway's ``Config`` nodes, read at `connect`.
        self.config: dict[str, Any] = {}
        self._write_ids: list[ua.NodeId] = []
        self._read_ids: list[ua.NodeId] = []
        self._seq = 0

    async def connect(self) -> None:
        """Connect, resolve the namespace, read ``Config.*`` and the last answered sequence.

        Raises
        ------
        GantryMpcError
            If the server is not a gateway of this layout version.
        """
        if self.security is not None:
            await self.security.apply(self._client)
        await self._client.connect()
        try:
            ns = await self._client.get_namespace_index(N.NAMESPACE_URI)
        except (ValueError, ua.UaError) as exc:
            await self._client.disconnect()
            raise GantryMpcError(
                f"{self.endpoint}: no namespace {N.NAMESPACE_URI!r} (not a gantry-mpc gateway)"
            ) from exc
        self._ns = ns
        self._ids = {spec.node_id: ua.NodeId(spec.node_id, ns) for spec in N.NODES}
        self._write_ids = [self._ids[f"{N.MEASUREMENT}.{n}"] for n in N.MEASUREMENT_WRITE_ORDER]
        self._read_ids = [self._ids[f"{N.COMMAND}.{n}"] for n in ("sequence", *COMMAND_FIELDS)] + [
            self._ids[f"{N.DIAGNOSTICS}.heartbeat"]
        ]
        self.config = await self.read_group(N.CONFIG)
        if self.config.get("layout_version") != N.LAYOUT_VERSION:
            await self._client.disconnect()
            raise GantryMpcError(
                f"{self.endpoint}: node layout version {self.config.get('layout_version')!r}, "
                f"this client speaks {N.LAYOUT_VERSION}"
            )
        last = (await self.read_group(N.COMMAND))["sequence"]
        self._seq = int(last) if isinstance(last, int) else 0

    async def disconnect(self) -> None:
        """Close the session (errors are logged, not raised)."""
        try:
            await self._client.disconnect()
        except Exception as exc:  # closing a dead connection
            logger.debug("plc: disconnect: %s", exc)

    async def __aenter__(self) -> PlcClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.disconnect()

    def node_id(self, group: str, name: str) -> ua.NodeId:
        """NodeId of ``group.name`` in the gateway's namespace (after `connect`)."""
        return self._ids[f"{group}.{name}"]

    async def read_group(self, group: str) -> dict[str, Any]:
        """Values of all nodes of a group (one Read request)."""
        specs = [s for s in N.NODES if s.group == group]
        dvs = await self._client.uaclient.read_attributes(
            [ua.NodeId(s.node_id, self._ns) for s in specs], ua.AttributeIds.Value
        )
        pairs = zip(specs, dvs, strict=True)
        return {s.name: (dv.Value.Value if dv.Value is not None else None) for s, dv in pairs}

    async def write_values(self, items: Sequence[tuple[str, Any]]) -> list[ua.StatusCode]:
        """Write ``(measurement node name, value)`` pairs in one request, in order.

        ``value`` may be a plain value (sent as the node's type), a ``ua.Variant`` (sent as is,
        e.g. of a wrong type) or a ``ua.DataValue`` (e.g. with a Bad status code). A plain
        ``sequence`` becomes the last sequence `exchange` counts on from. Returns the per-item
        status codes (not raised).
        """
        ids, dvs = [], []
        for name, value in items:
            if name == "sequence" and isinstance(value, int) and not isinstance(value, bool):
                self._seq = value & _U32  # `exchange` continues after it
            ids.append(self._ids[f"{N.MEASUREMENT}.{name}"])
            if isinstance(value, ua.DataValue):
                dvs.append(value)
            elif isinstance(value, ua.Variant):
                dvs.append(ua.DataValue(value))
            else:
                dvs.append(ua.DataValue(ua.Variant(value, _MEAS_TYPES[name])))
        return list(await self._client.uaclient.write_attributes(ids, dvs, ua.AttributeIds.Value))

    async def write_measurement(
        self, sequence: int, m: Measurement, *, observe_only: bool = False
    ) -> list[ua.StatusCode]:
        """One cycle's Write: every `Measurement` field, ``observe_only`` (the hoist held by
        its drive: the gateway only observes), then ``sequence`` (the trigger)."""
        vals: dict[str, Any] = {"observe_only": bool(observe_only)}
        for f in _MEAS_FIELDS:
            v = getattr(m, f.name, f.default)
            if f.name in _MEAS_ARRAYS:
                vals[f.name] = [] if v is None else [float(x) for x in np.ravel(v)]
            else:
                vals[f.name] = float(v)
        vals["sequence"] = int(sequence) & _U32
        dvs = [ua.DataValue(ua.Variant(vals[n], _MEAS_TYPES[n])) for n in N.MEASUREMENT_WRITE_ORDER]
        return list(
            await self._client.uaclient.write_attributes(
                self._write_ids, dvs, ua.AttributeIds.Value
            )
        )

    async def read_command(self) -> tuple[int, Command, int]:
        """``(Command.sequence, the command, Diagnostics.heartbeat)`` in one Read request."""
        dvs = await self._client.uaclient.read_attributes(self._read_ids, ua.AttributeIds.Value)
        v = [dv.Value.Value if dv.Value is not None else None for dv in dvs]
        seq, *values, beat = v
        fields = zip(COMMAND_FIELDS, values, strict=True)
        cmd = Command(**{name: _command_value(name, x) for name, x in fields})
        return (int(seq) if isinstance(seq, int) else -1), cmd, int(beat or 0)

    async def exchange(
        self,
        m: Measurement,
        *,
        response_timeout_s: float = 5.0,
        poll_interval_s: float = 0.0005,
        observe_only: bool = False,
    ) -> Exchange:
        """One lock-step cycle: write ``m`` with the next sequence, read until answered
        (``observe_only``: `write_measurement`'s).

        Raises
        ------
        GatewayTimeoutError
            If ``Command.sequence`` does not answer within ``response_timeout_s``.
        GantryMpcError
            If the gateway refused a measurement write (a bad status code on an item).
        """
        seq = (self._seq + 1) & _U32
        self._seq = seq
        t0 = time.perf_counter()
        codes = await self.write_measurement(seq, m, observe_only=observe_only)
        t1 = time.perf_counter()
        pairs = zip(N.MEASUREMENT_WRITE_ORDER, codes, strict=True)
        bad = [(n, c) for n, c in pairs if not c.is_good()]
        if bad:
            raise GantryMpcError(f"gateway refused measurement writes: {bad}")
        reads = 0
        deadline = t0 + response_timeout_s
        while True:
            got, cmd, beat = await self.read_command()
            reads += 1
            t2 = time.perf_counter()
            if got == seq:
                return Exchange(seq, cmd, t0, t1 - t0, t2 - t0, reads, beat)
            if t2 > deadline:
                raise GatewayTimeoutError(
                    f"gateway did not answer sequence {seq} within {response_timeout_s:g} s "
                    f"(Command.sequence = {got})"
                )
            await asyncio.sleep(poll_interval_s)

    async def reset(self) -> None:
        """Call ``GantryMpc.Reset()`` (the controller's reset, for a new landing)."""
        root = self._client.get_node(ua.NodeId(N.ROOT_NAME, self._ns))
        await root.call_method(ua.NodeId(N.RESET_METHOD, self._ns))


@dataclass(frozen=True, eq=False)
class PlcTiming:
    """Per-cycle timing of a `RemoteController` (arrays of shape (n_cycles,)).

    Attributes
    ----------
    cycle_start_s : ndarray
        ``time.perf_counter()`` when each cycle's Write was issued, s.
    write_s, latency_s : ndarray
        Write round trip, and Write-to-answer latency, s (nan for a failed cycle).
    reads : ndarray
        Read requests per cycle (0 for a failed cycle).
    step_s : ndarray
        The controller's step time as the gateway reported it (``Command.step_time_s``), s
        (nan for a failed cycle); ``latency_s - step_s`` is the transport's share.
    period_s : float or None
        The pacing period (None: lock-step as fast as possible).
    failures : int
        Cycles that got the PLC's own fallback (timeout or connection error).
    """

    cycle_start_s: np.ndarray
    write_s: np.ndarray
    latency_s: np.ndarray
    reads: np.ndarray
    step_s: np.ndarray
    period_s: float | None
    failures: int


class RemoteController:
    """A `HoistController` whose `step` is one OPC UA round trip to a gateway (the PLC side).

    Parameters
    ----------
    endpoint : str
        The gateway's endpoint.
    period_s : float, optional
        Pace the cycles on the wall clock at this period (a PLC task); None = lock-step as fast
        as the gateway answers.
    response_timeout_s : float
        How long a cycle waits for its answer before the PLC's own safe command, s.
    request_timeout_s : float
        Timeout of each OPC UA request, s.
    security : gateway.security.ClientSecurity, optional
        As for `PlcClient`.
    """

    def __init__(
        self,
        endpoint: str,
        *,
        period_s: float | None = None,
        response_timeout_s: float = 5.0,
        request_timeout_s: float = 10.0,
        security: ClientSecurity | None = None,
    ) -> None:
        if period_s is not None:
            require_range("plc.period_s", period_s, 0.0, 10.0, low_inclusive=False, unit="s")
        require_range(
            "plc.response_timeout_s", response_timeout_s, 0.0, 600.0, low_inclusive=False, unit="s"
        )
        self.endpoint = endpoint
        self.security = security
        self.period_s = period_s
        self.response_timeout_s = response_timeout_s
        self._request_timeout_s = request_timeout_s
        self._loop: asyncio.AbstractEventLoop | None = None
        self._client: PlcClient | None = None
        self._u = 0.0
        self._phase = Phase.APPROACH
        self._next_deadline: float | None = None
        self._t: list[float] = []
        self._w: list[float] = []
        self._lat: list[float] = []
        self._reads: list[int] = []
        self._step: list[float] = []
        self.failures = 0
        #: The last exception that gave a fallback (None if none).
        self.last_error: BaseException | None = None
        #: The last cycle's command (the gateway's answer or the PLC's fallback; None before).
        self.last_command: Command | None = None

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> RemoteController:
        """Open the event loop and the session.

        Raises
        ------
        GantryMpcError
            If the gateway cannot be reached or is not a gateway of this layout.
        """
        if self._client is not None:
            return self
        self._loop = asyncio.new_event_loop()
        client = PlcClient(
            self.endpoint, request_timeout_s=self._request_timeout_s, security=self.security
        )
        try:
            self._loop.run_until_complete(client.connect())
        except GantryMpcError:
            self._close_loop()
            raise
        except Exception as exc:
            self._close_loop()
            raise GantryMpcError(f"plc: cannot connect to {self.endpoint}: {exc}") from exc
        self._client = client
        return self

    def _close_loop(self) -> None:
        if self._loop is not None:
            self._loop.close()
            self._loop = None

    def close(self) -> None:
        """Close the session and the event loop (idempotent)."""
        if self._client is not None and self._loop is not None:
            self._loop.run_until_complete(self._client.disconnect())
        self._client = None
        self._close_loop()

    def __enter__(self) -> RemoteController:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def gateway_config(self) -> dict[str, Any]:
        """The gateway's ``Config`` nodes (read at connect)."""
        return dict(self._client.config) if self._client is not None else {}

    # ------------------------------------------------------------------ HoistController
    def reset(self) -> None:
        """Reset the gateway's controller (``GantryMpc.Reset()``) and the PLC's own state."""
        self._u = 0.0
        self._phase = Phase.APPROACH
        self._next_deadline = None
        if self._client is None or self._loop is None:
            self.connect()
        try:
            self._loop.run_until_complete(self._client.reset())  # type: ignore[union-attr]
        except Exception as exc:
            self.last_error = exc
            logger.error("plc: reset failed: %s", exc)

    def step(self, measurement: Measurement) -> Command:
        """One PLC cycle through the gateway; never raises (fallback on any failure)."""
        return self._cycle(measurement, observe_only=False)

    def observe(self, measurement: Measurement) -> int:
        """One PLC cycle with ``Measurement.observe_only`` set, the hoist held by its drive
        before the descent (the gateway runs the controller's ``observe``): the answer's
        `StepFlag` bits (``OBSERVING`` among them); never raises (the fallback's bits)."""
        return int(self._cycle(measurement, observe_only=True).flags)

    def _cycle(self, measurement: Measurement, *, observe_only: bool) -> Command:
        if self._client is None or self._loop is None:
            try:
                self.connect()
            except GantryMpcError as exc:
                return self._fallback(exc)
        loop, client = self._loop, self._client
        if loop is None or client is None:  # pragma: no cover - connect() sets both
            return self._fallback(GantryMpcError("plc: not connected"))
        if self.period_s is not None:
            loop.run_until_complete(self._wait_for_cycle())
        try:
            ex = loop.run_until_complete(
                client.exchange(
                    measurement,
                    response_timeout_s=self.response_timeout_s,
                    observe_only=observe_only,
                )
            )
        except Exception as exc:
            return self._fallback(exc)
        self._t.append(ex.t_write_s)
        self._w.append(ex.write_s)
        self._lat.append(ex.latency_s)
        self._reads.append(ex.reads)
        self._step.append(ex.command.step_time_s)
        cmd = ex.command
        if not math.isfinite(cmd.hoist_speed_ref_m_s):
            return self._fallback(GantryMpcError("gateway sent a non-finite speed reference"))
        self._u = cmd.hoist_speed_ref_m_s
        self._phase = cmd.phase
        self.last_command = cmd
        return cmd

    async def _wait_for_cycle(self) -> None:
        period = float(self.period_s or 0.0)
        now = time.perf_counter()
        if self._next_deadline is None:
            self._next_deadline = now
        deadline = self._next_deadline
        self._next_deadline = deadline + period
        if deadline - now > 0.002:
            await asyncio.sleep(deadline - now - 0.001)
        while time.perf_counter() < deadline:  # the last millisecond: spin (timer granularity)
            pass

    def _fallback(self, exc: BaseException) -> Command:
        """The PLC's own safe command: decelerate at the gateway's acceleration limit."""
        self.failures += 1
        self.last_error = exc
        if self.failures <= 10:
            logger.error("plc: no command from the gateway (%s): safe stop", exc)
        self._t.append(time.perf_counter())
        self._w.append(math.nan)
        self._lat.append(math.nan)
        self._reads.append(0)
        self._step.append(math.nan)
        cfg = self.gateway_config
        a = cfg.get("max_accel_m_s2") or 0.1
        dt = cfg.get("control_period_s") or 0.05
        dv = float(a) * float(dt) if math.isfinite(a) and math.isfinite(dt) else 0.005
        u = self._u
        self._u = max(u - dv, 0.0) if u > 0.0 else min(u + dv, 0.0)
        flags = StepFlag.DECELERATING if self._u != 0.0 else StepFlag.NONE
        self.last_command = Command(
            hoist_speed_ref_m_s=self._u,
            phase=self._phase,
            status=Status.STALE_MEASUREMENT,
            fallback=True,
            flags=int(flags | StepFlag.INTERNAL_ERROR),
        )
        return self.last_command

    @property
    def timing(self) -> PlcTiming:
        """Per-cycle timing so far."""
        return PlcTiming(
            cycle_start_s=np.asarray(self._t, dtype=float),
            write_s=np.asarray(self._w, dtype=float),
            latency_s=np.asarray(self._lat, dtype=float),
            reads=np.asarray(self._reads, dtype=int),
            step_s=np.asarray(self._step, dtype=float),
            period_s=self.period_s,
            failures=self.failures,
        )


@dataclass(frozen=True, eq=False)
class GatewayRun:
    """Outcome of `simulate_landing`."""

    result: Any  # sim.closed_loop.SimResult
    timing: PlcTiming
    stats: GatewayStats | None
    endpoint: str


def simulate_landing(
    scenario: Any,
    controller: str | HoistController = "reactive",
    *,
    controller_name: str | None = None,
    endpoint: str | None = None,
    period_s: float | None = None,
    watchdog_timeout_s: float = 10.0,
    response_timeout_s: float = 10.0,
    step_in_thread: bool = False,
    security: SecurityConfig | None = None,
    client_security: ClientSecurity | None = None,
) -> GatewayRun:
    """Run one closed-loop landing with every controller step through OPC UA.

    Parameters
    ----------
    scenario : sim.scenario.Scenario
        The scenario (plant, sensors, seed) exactly as for `sim.closed_loop.run`.
    controller : str or HoistController
        A name for `sim.closed_loop.make_controller` or a controller; used for a gateway this
        function starts (ignored with ``endpoint``).
    controller_name : str, optional
        Name for the result and ``Config.controller``.
    endpoint : str, optional
        An external gateway (``gantry-mpc serve``) to use instead of starting one in a thread.
    period_s : float, optional
        Pace the PLC's cycles on the wall clock; None = lock-step as fast as possible.
    watchdog_timeout_s : float
        Watchdog of the gateway started here, s. A lock-step run is faster than real time, so
        it only guards against a hung PLC; keep it generous on a loaded machine.
    response_timeout_s : float
        The PLC's wait for each answer, s.
    step_in_thread : bool
        `GatewayConfig.step_in_thread` of the gateway started here.
    security : gateway.security.SecurityConfig, optional
        `GatewayConfig.security` of the gateway started here.
    client_security : gateway.security.ClientSecurity, optional
        The PLC's certificate, policy and user.
    """
    from sim.closed_loop import make_controller, run

    name = controller_name or (
        controller if isinstance(controller, str) else type(controller).__name__
    )
    if endpoint is not None:
        with RemoteController(
            endpoint,
            period_s=period_s,
            response_timeout_s=response_timeout_s,
            security=client_security,
        ) as plc:
            result = run(scenario, plc, controller_name=f"{name} via OPC UA")
            return GatewayRun(result, plc.timing, None, endpoint)
    ctrl = make_controller(controller, scenario) if isinstance(controller, str) else controller
    cfg = GatewayConfig.from_task(
        scenario.task(),
        ctrl,
        endpoint="opc.tcp://127.0.0.1:0",
        controller_name=name,
        scenario_name=scenario.name,
        watchdog_timeout_s=watchdog_timeout_s,
        watchdog_period_s=min(0.05, watchdog_timeout_s),
        step_in_thread=step_in_thread,
        security=security,
    )
    with GatewayThread(ctrl, cfg) as gw:
        with RemoteController(
            gw.endpoint,
            period_s=period_s,
            response_timeout_s=response_timeout_s,
            security=client_security,
        ) as plc:
            result = run(scenario, plc, controller_name=f"{name} via OPC UA")
        return GatewayRun(result, plc.timing, gw.server.stats, gw.endpoint)
