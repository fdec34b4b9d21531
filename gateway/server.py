"""The OPC UA server that exposes a `HoistController` to a PLC (asyncua; see gateway/README.md).

Handshake (lock-step, one step per PLC cycle)
---------------------------------------------
1. The PLC writes, in **one Write request**, the ten ``Measurement.*`` values (the fields of
   `controller.interface.Measurement`, the deck scan's points as Double arrays) and then
   ``Measurement.sequence`` (a new value;
   `gateway.nodes.MEASUREMENT_WRITE_ORDER`).
2. The server processes the write items in order. The write of ``Measurement.sequence`` runs the
   step *inside* the Write service: it takes the measurement values written since the previous
   step, calls ``controller.step()`` once, passes the command through the gateway's limiter,
   writes the ``Command.*`` nodes and, last, ``Command.sequence`` = the measurement's sequence.
   So when the PLC receives a Good Write response the command for that sequence is already in
   place.
3. The PLC reads the ``Command.*`` nodes (one Read request) and checks that ``Command.sequence``
   equals the sequence it wrote; if not (another writer, a restarted server) it reads again until
   its own response timeout, then falls back to its own safe stop.

A ``Measurement.sequence`` write equal to the last one is a retry and is ignored (counted in
``Diagnostics.duplicate_sequences``); any other value (including a wrap or a restart at 0) is a
new cycle. Required fields (``time_s``, ``gap_m``, ``hoist_position_m``, ``hoist_speed_m_s``)
must be written every cycle; one not written since the previous step (e.g. its write was
refused with ``BadTypeMismatch``) or written with a Bad status code is passed to the controller
as NaN and reported: ``Command.status`` = ``BAD_MEASUREMENT``, its ``StepFlag.BAD_*`` bit in
``Command.flags``. Optional fields (``rope_force_n``, ``heel_rad``, ``heel_rate_rad_s``, the
deck scan's ``scan_y_m``, ``scan_z_m``, ``scan_time_s``) not written this cycle are NaN ("not
fitted"; the scan's arrays None, as an empty array). A scan array longer than
`controller.measurement.MAX_SCAN_POINTS` or not of Doubles is passed as None with
``StepFlag.BAD_SCAN``.

Observe-only ticks (``Measurement.observe_only``, a mode the PLC holds: the node keeps the
value last written): while it is true, a sequence write runs ``controller.observe(measurement)``
instead of ``step()`` (the landing MPC's check, monitors, observer and swell detector, with the
hoist held by its drive before the descent, e.g. while the trolley travels over the ship) and
answers a zero speed reference with ``StepFlag.OBSERVING`` and the flags ``observe`` returned
(``Status`` from them; ``fallback`` false: the zero is the intended command). A controller
without ``observe`` (the baselines) only gets the zero command. The landing MPC's ``observe``
does nothing once it has commanded: the mode is for the ticks between ``Reset()`` and the
descent; set during a landing it stops the hoist through the limiter.

Safety
------
* ``controller.step()`` is guarded: an exception or a malformed command gives the safe command
  (decelerate towards zero within the acceleration limit), ``Status.SOLVER_FAILED`` with
  ``StepFlag.INTERNAL_ERROR``; nothing escapes into the OPC UA stack.
* Every command passes a limiter (speed limit, and at most ``max_accel_m_s2*control_period_s``
  from the last command written): a no-op on a controller that keeps its contract, it matters
  after the watchdog has decelerated the hoist behind the controller's back
  (``Status.COMMAND_LIMITED`` with ``SPEED_CLIPPED`` / ``ACCEL_CLIPPED``). After ``Reset()``
  the limiter restarts from the measured hoist speed of the next step, not the last command.
* Watchdog: a periodic task. A measurement is *fresh* when its ``time_s`` advances past the
  last one. Once the first measurement has arrived, if no fresh one arrives for more than
  ``watchdog_timeout_s`` (server monotonic clock) the gateway trips: every
  ``watchdog_period_s`` it writes the safe command (the speed reference follows the
  jerk-limited stop planned at the trip, `gateway.ramp.JerkLimitedStop`, within
  ``max_accel_m_s2`` and ``max_jerk_m_s3``, then holds zero) with ``Status.STALE_MEASUREMENT``,
  ``fallback`` true and ``StepFlag.STALE_TIME | DECELERATING``, leaving ``Command.sequence`` at
  the last answered sequence. Two cases: a stalled PLC (no writes) and a PLC that keeps
  cycling with a frozen time stamp; in the second, each new sequence still steps the controller
  (its state follows the PLC) but is answered with the safe ramp. The next fresh measurement
  ends the trip (the limiter ramps the controller's commands back in).
* Security (`gateway.security`): without a `SecurityConfig` the server offers policy None with
  anonymous sessions and binds to loopback only (anonymous users may write ``Measurement.*``
  and nothing else); with one, only the signed / encrypted policies, a trust list of client
  certificates, password or certificate users, anonymous sessions read-only or refused, and
  any bind address.

`GatewayServer` is the asyncio object; `GatewayThread` runs one in a background thread for
synchronous callers (tests, benchmarks, the simulated PLC).
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import ipaddress
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, ClassVar, Self
from urllib.parse import urlsplit, urlunsplit

from asyncua import Server, ua

from controller.config import HoistLimits
from controller.interface import Command, HoistController, Measurement, Phase, Status, StepFlag
from controller.status import status_of
from gateway import nodes as N
from gateway.gc_policy import GC_POLICIES, make_gc_policy
from gateway.ramp import JerkLimitedStop
from gateway.security import APPLICATION_URI, SecurityConfig, configure_server
from ship_model.errors import ConfigError, GantryMpcError, require_range
from ship_model.ranges import RangeTable, check_fields, interval

__all__ = [
    "COMMAND_FIELDS",
    "DEFAULT_ENDPOINT",
    "CommandRecord",
    "GatewayConfig",
    "GatewayServer",
    "GatewayStats",
    "GatewayThread",
    "check_endpoint",
]

logger = logging.getLogger(__name__)

#: Default endpoint (loopback only).
DEFAULT_ENDPOINT = N.DEFAULT_ENDPOINT

_U32 = 0xFFFFFFFF
_U64 = 0xFFFFFFFFFFFFFFFF

#: Measurement fields: node name -> (StepFlag bit, required every cycle).
_FIELDS: dict[str, tuple[StepFlag, bool]] = {
    "time_s": (StepFlag.BAD_TIME, True),
    "gap_m": (StepFlag.BAD_GAP, True),
    "hoist_position_m": (StepFlag.BAD_POSITION, True),
    "hoist_speed_m_s": (StepFlag.BAD_SPEED, True),
    "rope_force_n": (StepFlag.BAD_ROPE_FORCE, False),
    "heel_rad": (StepFlag.BAD_HEEL, False),
    "heel_rate_rad_s": (StepFlag.BAD_HEEL_RATE, False),
    "scan_y_m": (StepFlag.BAD_SCAN, False),
    "scan_z_m": (StepFlag.BAD_SCAN, False),
    "scan_time_s": (StepFlag.BAD_SCAN, False),
}

#: Controller statuses that already say "this command is a fallback"; the gateway keeps them.
_FALLBACK_STATUSES = frozenset(
    {Status.SOLVER_FAILED, Status.BAD_MEASUREMENT, Status.STALE_MEASUREMENT}
)

#: The `Command` fields the gateway publishes as ``Command.*`` nodes, in the dataclass's order:
#: its scalar fields (the plan arrays, not part of ``==``, stay in process).
COMMAND_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Command) if f.compare)


#: The measurement fields whose nodes hold arrays (the deck scan's points).
_ARRAY_FIELDS = frozenset(n.name for n in N.NODES if n.group == N.MEASUREMENT and n.is_array)


def _is_float_list(raw: Any, max_length: int) -> bool:
    """Whether an array node's value is a list of at most ``max_length`` floats."""
    return (
        isinstance(raw, list) and len(raw) <= max_length and all(isinstance(v, float) for v in raw)
    )


def _node_value(data_type: str, value: Any) -> Any:
    """``value`` as the Python type asyncua writes to a node of ``data_type``."""
    if data_type == "Double":
        return float(value)
    if data_type == "Boolean":
        return bool(value)
    if data_type == "UInt32":
        return max(int(value), 0) & _U32
    if data_type == "UInt64":
        return max(int(value), 0) & _U64
    return int(value)


def check_endpoint(endpoint: str, *, secured: bool = False) -> tuple[str, int]:
    """Validate an ``opc.tcp://HOST:PORT[/path]`` endpoint; return (host, port).

    Port 0 asks the OS for a free port (`GatewayServer.endpoint` then holds the real one).
    Without security the host must be loopback; with it (``secured``) any host.

    Raises
    ------
    ConfigError
        If the scheme is not ``opc.tcp``, the host is not a loopback address (``127.0.0.0/8``,
        ``::1``, ``localhost``) on an unsecured gateway, or the port is not in [0, 65535].
    """
    if not isinstance(endpoint, str):
        raise ConfigError(f"endpoint: expected a string, got {endpoint!r}")
    parts = urlsplit(endpoint)
    if parts.scheme != "opc.tcp":
        raise ConfigError(f"endpoint: {endpoint!r} must start with opc.tcp://")
    host = parts.hostname or ""
    try:
        port = parts.port
    except ValueError as exc:
        raise ConfigError(f"endpoint: {endpoint!r} has an invalid port ({exc})") from exc
    if port is None:
        raise ConfigError(f"endpoint: {endpoint!r} has no port (e.g. opc.tcp://127.0.0.1:4840)")
    if not host:
        raise ConfigError(f"endpoint: {endpoint!r} has no host")
    if host != "localhost" and not secured:
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ConfigError(
                f"endpoint: host {host!r} is not a loopback address; without OPC UA security "
                "the gateway binds to 127.0.0.1, ::1 or localhost only (give a security "
                "configuration: gantry-mpc serve --trust-dir ... --users-file ...)"
            )
    return host, port


@dataclass(frozen=True)
class GatewayConfig:
    """How the gateway runs and what it reports in its ``Config`` nodes.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT[/path]``, loopback unless ``security`` is given (`check_endpoint`);
        port 0 = any free port.
    control_period_s : float
        The controller's period, s, in (0, 2]; the limiter allows a speed change of
        ``max_accel_m_s2 * control_period_s`` per step.
    max_speed_m_s : float
        Hoist speed limit enforced on every command, m/s, in (0, 10].
    max_accel_m_s2 : float
        Hoist acceleration limit (limiter and watchdog ramp), m/s^2, in (0, 10].
    max_jerk_m_s3 : float
        Jerk limit of the watchdog's stop ramp, m/s^3, in (0, 100]; default the controller's
        (`controller.HoistLimits.max_jerk_m_s3`, 2.0).
    standstill_speed_m_s : float
        After ``Reset()`` the limiter restarts from the measured hoist speed, taken as 0 when
        within this of zero, m/s, in [0, 0.5]; default 0.02 (4 sigma of the simulator's
        encoder speed noise, 5 mm/s).
    watchdog_timeout_s : float
        Age of the last measurement (server clock) beyond which the watchdog commands the
        safe stop, s, in (0, 3600].
    watchdog_period_s : float
        Period of the watchdog task, s, in (0, watchdog_timeout_s].
    heartbeat_period_s : float
        Period of ``Diagnostics.heartbeat``, s, in (0, 60].
    step_in_thread : bool
        Run ``controller.step()`` in a worker thread (keeps the event loop serving the watchdog
        and heartbeat during a long step); default: on the event loop (steps are fast).
    history_size : int
        Keep the last this many written commands in `GatewayServer.history` (0 = none), in
        [0, 1_000_000].
    controller_name, scenario_name, ship_name : str
        Reported in ``Config.*``.
    container_mass_kg : float
        Reported in ``Config.container_mass_kg`` (nan = unknown).
    landing_point_m : tuple of 3 float
        ``(x, y, surface height above keel)``, ship axes, m; reported (nan = unknown).
    security : gateway.security.SecurityConfig, optional
        OPC UA security (policies, certificates, trust list, users); None = policy None,
        anonymous sessions, loopback only.
    gc_policy : str
        The process's cyclic garbage collector (`gateway.gc_policy`): ``"landing"`` (default)
        collects and freezes at start and keeps the GC off from a landing's first step to its
        end, collecting between landings; ``"python"`` leaves it alone. Reported in
        ``Config.gc_policy``.
    """

    endpoint: str = DEFAULT_ENDPOINT
    control_period_s: float = 0.05
    max_speed_m_s: float = 1.5
    max_accel_m_s2: float = 0.6
    max_jerk_m_s3: float = HoistLimits().max_jerk_m_s3
    standstill_speed_m_s: float = 0.02
    watchdog_timeout_s: float = 0.5
    watchdog_period_s: float = 0.02
    heartbeat_period_s: float = 0.1
    step_in_thread: bool = False
    history_size: int = 0
    controller_name: str = ""
    scenario_name: str = ""
    ship_name: str = ""
    container_mass_kg: float = math.nan
    landing_point_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    security: SecurityConfig | None = None
    gc_policy: str = "landing"

    _RANGES: ClassVar[RangeTable] = {
        "control_period_s": interval("(0, 2]", "s"),
        "max_speed_m_s": interval("(0, 10]", "m/s"),
        "max_accel_m_s2": interval("(0, 10]", "m/s^2"),
        "max_jerk_m_s3": interval("(0, 100]", "m/s^3"),
        "standstill_speed_m_s": interval("[0, 0.5]", "m/s"),
        "watchdog_timeout_s": interval("(0, 3600]", "s"),
        "heartbeat_period_s": interval("(0, 60]", "s"),
        "history_size": interval("[0, 1_000_000]"),
    }

    def __post_init__(self) -> None:
        if self.security is not None and not isinstance(self.security, SecurityConfig):
            raise ConfigError(
                f"gateway.security: expected a SecurityConfig, got {type(self.security).__name__}"
            )
        check_endpoint(self.endpoint, secured=self.security is not None)
        p = "gateway"
        check_fields(self, p, self._RANGES)
        require_range(
            f"{p}.watchdog_period_s",
            self.watchdog_period_s,
            0.0,
            self.watchdog_timeout_s,
            low_inclusive=False,
            unit="s",
        )
        if self.gc_policy not in GC_POLICIES:
            raise ConfigError(
                f"{p}.gc_policy: {self.gc_policy!r}; allowed: {', '.join(GC_POLICIES)}"
            )
        if not isinstance(self.step_in_thread, bool):
            raise ConfigError(
                f"{p}.step_in_thread: expected true or false, got {self.step_in_thread!r}"
            )
        point = tuple(float(v) for v in self.landing_point_m)
        if len(point) != 3:
            raise ConfigError(
                f"{p}.landing_point_m: expected (x, y, z), got {self.landing_point_m!r}"
            )
        object.__setattr__(self, "landing_point_m", point)

    @classmethod
    def from_task(cls, task: Any, controller: Any = None, **changes: Any) -> GatewayConfig:
        """A config from a `sim.task.LandingTask` (limits, period, ship, landing point, mass).

        Parameters
        ----------
        task : sim.task.LandingTask
            The landing the controller was built for.
        controller : HoistController, optional
            Its jerk limit (``controller.config.hoist.max_jerk_m_s3``, where it has one) becomes
            the watchdog's.
        **changes
            Any other field (``endpoint``, ``watchdog_timeout_s``, ``controller_name``, ...).
        """
        base: dict[str, Any] = {
            "control_period_s": float(task.control_period_s),
            "max_speed_m_s": float(task.hoist.max_speed_m_s),
            "max_accel_m_s2": float(task.hoist.max_accel_m_s2),
            "ship_name": str(getattr(task.ship, "name", "")),
            "container_mass_kg": float(task.container_mass_kg),
            "landing_point_m": (float(task.x_m), float(task.y_m), float(task.surface_height_m)),
        }
        hoist = getattr(getattr(controller, "config", None), "hoist", None)
        jerk = getattr(hoist, "max_jerk_m_s3", None)
        if isinstance(jerk, int | float) and not isinstance(jerk, bool):
            base["max_jerk_m_s3"] = float(jerk)
        base.update(changes)
        return cls(**base)


@dataclass(frozen=True)
class GatewayStats:
    """Counters of a running gateway (a snapshot)."""

    steps: int
    watchdog_trips: int
    duplicate_sequences: int
    bad_inputs: int
    internal_errors: int
    limited_commands: int
    watchdog_tripped: bool
    last_sequence: int | None


@dataclass(frozen=True)
class CommandRecord:
    """One command the gateway wrote (`GatewayServer.history`).

    ``source`` is ``"step"``, ``"watchdog"`` or ``"reset"``; ``server_time_s`` is the gateway's
    monotonic clock since start; ``sequence`` the answered measurement (None for the watchdog).
    """

    server_time_s: float
    source: str
    sequence: int | None
    command: Command


class GatewayServer:
    """An OPC UA server owning one `HoistController` (asyncio; see the module docstring).

    Parameters
    ----------
    controller : HoistController
        Any controller (the MPC, a baseline); `step` is called once per new measurement sequence.
    config : GatewayConfig, optional
        Endpoint, limits, watchdog and the values of the ``Config`` nodes.

    Examples
    --------
    >>> async def main(controller):  # doctest: +SKIP
    ...     async with GatewayServer(controller, GatewayConfig()) as gw:
    ...         await gw.serve(duration_s=60.0)
    """

    def __init__(self, controller: HoistController, config: GatewayConfig | None = None) -> None:
        self.controller = controller
        self.config = GatewayConfig() if config is None else config
        self._server: Server | None = None
        self._ids: dict[str, ua.NodeId] = {}
        self._vt: dict[str, ua.VariantType] = {}
        self._tasks: list[asyncio.Task[None]] = []
        self._lock: asyncio.Lock | None = None
        self._endpoint = self.config.endpoint
        self._t_start = time.monotonic()
        hist = self.config.history_size
        self._history: collections.deque[CommandRecord] = collections.deque(maxlen=max(hist, 1))
        self._keep_history = hist > 0
        self._hist_lock = threading.Lock()  # `history` may be read from another thread
        self._clear_state()
        self._u = 0.0
        self._t_u = self._t_start
        self._fresh_rx = self._t_start
        self._counts = dict.fromkeys(
            (
                "steps",
                "watchdog_trips",
                "duplicate_sequences",
                "bad_inputs",
                "internal_errors",
                "limited_commands",
            ),
            0,
        )
        self._tripped = False
        self._armed = False
        self._limiter_from_measurement = False
        self._a_ref = 0.0
        self._stop = JerkLimitedStop(0.0, 0.0, 1.0, ())
        self._t_trip = self._t_start
        self._last_cmd: Command | None = None
        self._errors_logged = 0
        self._gc = make_gc_policy(self.config.gc_policy)

    def _clear_state(self) -> None:
        self._last_seq: int | None = None
        self._last_time_s: float | None = None
        self._fresh: set[str] = set()
        self._phase = Phase.APPROACH

    # ------------------------------------------------------------------ properties
    @property
    def endpoint(self) -> str:
        """The endpoint clients connect to (with the real port once started)."""
        return self._endpoint

    @property
    def running(self) -> bool:
        """Whether the server is listening."""
        return self._server is not None

    @property
    def stats(self) -> GatewayStats:
        """Counters (a snapshot)."""
        c = self._counts
        return GatewayStats(
            steps=c["steps"],
            watchdog_trips=c["watchdog_trips"],
            duplicate_sequences=c["duplicate_sequences"],
            bad_inputs=c["bad_inputs"],
            internal_errors=c["internal_errors"],
            limited_commands=c["limited_commands"],
            watchdog_tripped=self._tripped,
            last_sequence=self._last_seq,
        )

    @property
    def watchdog_stop(self) -> tuple[JerkLimitedStop, float]:
        """The last watchdog stop planned and its trip time (the `history` clock, s)."""
        return self._stop, self._t_trip - self._t_start

    @property
    def history(self) -> tuple[CommandRecord, ...]:
        """The last ``config.history_size`` commands written (oldest first)."""
        if not self._keep_history:
            return ()
        with self._hist_lock:
            return tuple(self._history)

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Build the address space and start listening (idempotent).

        Raises
        ------
        GantryMpcError
            If the server cannot bind its endpoint.
        """
        if self._server is not None:
            return
        cfg = self.config
        srv = Server()
        await srv.init()
        srv.set_endpoint(cfg.endpoint)
        srv.set_server_name("gantry-mpc gateway")
        if cfg.security is None:
            srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        else:
            await srv.set_application_uri(APPLICATION_URI)
            host = urlsplit(cfg.endpoint).hostname or "localhost"
            await configure_server(srv, cfg.security, host)
        srv.allow_remote_admin(False)
        idx = await srv.register_namespace(N.NAMESPACE_URI)
        root = await srv.nodes.objects.add_object(
            ua.NodeId(N.ROOT_NAME, idx), ua.QualifiedName(N.ROOT_NAME, idx)
        )
        groups = {}
        for g in N.GROUPS:
            groups[g] = await root.add_object(
                ua.NodeId(f"{N.ROOT_NAME}.{g}", idx), ua.QualifiedName(g, idx)
            )
        for spec in N.NODES:
            vt = getattr(ua.VariantType, spec.data_type)
            nid = ua.NodeId(spec.node_id, idx)
            var = await groups[spec.group].add_variable(
                nid, ua.QualifiedName(spec.name, idx), spec.initial, varianttype=vt
            )
            if spec.is_array:
                await var.write_attribute(
                    ua.AttributeIds.ValueRank,
                    ua.DataValue(ua.Variant(ua.ValueRank.OneDimension, ua.VariantType.Int32)),
                )
                await var.write_attribute(
                    ua.AttributeIds.ArrayDimensions,
                    ua.DataValue(ua.Variant([spec.max_length], ua.VariantType.UInt32)),
                )
            await var.write_attribute(
                ua.AttributeIds.Description,
                ua.DataValue(ua.Variant(ua.LocalizedText(spec.description))),
            )
            if spec.unit:
                code, desc = N.UNECE_UNITS[spec.unit]
                eu = ua.EUInformation(
                    NamespaceUri="http://www.opcfoundation.org/UA/units/un/cefact",
                    # OPC UA Part 8: the common code's characters packed big-endian.
                    UnitId=int.from_bytes(code.encode("ascii"), "big"),
                    DisplayName=ua.LocalizedText(spec.unit),
                    Description=ua.LocalizedText(desc),
                )
                await var.add_property(
                    ua.NodeId(f"{spec.node_id}.EngineeringUnits", idx),
                    ua.QualifiedName("EngineeringUnits", 0),
                    eu,
                    datatype=ua.NodeId(ua.ObjectIds.EUInformation),
                )
            if spec.writable:
                await var.set_writable()
            self._ids[spec.node_id] = nid
            self._vt[spec.node_id] = vt
        await root.add_method(
            ua.NodeId(N.RESET_METHOD, idx),
            ua.QualifiedName("Reset", idx),
            self._reset_method,
            [],
            [],
        )
        aspace = srv.iserver.aspace
        for name in _FIELDS:
            aspace.add_datachange_callback(
                self._ids[f"{N.MEASUREMENT}.{name}"],
                ua.AttributeIds.Value,
                self._field_callback(name),
            )
        aspace.add_datachange_callback(
            self._ids[f"{N.MEASUREMENT}.sequence"], ua.AttributeIds.Value, self._on_sequence
        )
        self._aspace = aspace
        self._server = srv
        self._lock = asyncio.Lock()
        await self._write_config()
        try:
            await srv.start()
        except OSError as exc:
            self._server = None
            raise GantryMpcError(f"gateway: cannot listen on {cfg.endpoint}: {exc}") from exc
        port = srv.bserver.port if srv.bserver is not None else None
        parts = urlsplit(cfg.endpoint)
        host = parts.netloc.rsplit(":", 1)[0]
        self._endpoint = urlunsplit(parts._replace(netloc=f"{host}:{port}"))
        self._t_start = time.monotonic()
        self._t_u = self._t_start
        self._tasks = [
            asyncio.create_task(self._watchdog_loop(), name="gateway-watchdog"),
            asyncio.create_task(self._heartbeat_loop(), name="gateway-heartbeat"),
        ]
        self._gc.start()
        logger.info("gateway listening on %s (controller %s)", self._endpoint, cfg.controller_name)

    async def stop(self) -> None:
        """Stop the periodic tasks and the server (idempotent); the process's GC as found at
        start (`GatewayConfig.gc_policy`)."""
        try:
            for t in self._tasks:
                t.cancel()
            for t in self._tasks:
                try:
                    await t
                except asyncio.CancelledError:
                    pass
            self._tasks = []
            srv, self._server = self._server, None
            if srv is not None:
                await srv.stop()
                logger.info("gateway on %s stopped", self._endpoint)
        finally:
            self._gc.stop()

    async def __aenter__(self) -> GatewayServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def serve(
        self, duration_s: float | None = None, stop_event: asyncio.Event | None = None
    ) -> None:
        """Run until ``stop_event`` is set or ``duration_s`` has passed (starts if needed).

        With neither, runs until cancelled. The server is left running; call `stop`.
        """
        await self.start()
        event = stop_event if stop_event is not None else asyncio.Event()
        try:
            await asyncio.wait_for(event.wait(), timeout=duration_s)
        except TimeoutError:
            pass

    # ------------------------------------------------------------------ node I/O
    async def _write(self, node_id: str, value: Any) -> None:
        srv = self._server
        if srv is None:
            return
        await srv.write_attribute_value(
            self._ids[node_id], ua.DataValue(ua.Variant(value, self._vt[node_id]))
        )

    async def _write_config(self) -> None:
        cfg = self.config
        x, y, z = cfg.landing_point_m
        values = {
            "layout_version": N.LAYOUT_VERSION,
            "controller": cfg.controller_name,
            "scenario": cfg.scenario_name,
            "ship": cfg.ship_name,
            "container_mass_kg": cfg.container_mass_kg,
            "landing_x_m": x,
            "landing_y_m": y,
            "landing_surface_height_m": z,
            "control_period_s": cfg.control_period_s,
            "max_speed_m_s": cfg.max_speed_m_s,
            "max_accel_m_s2": cfg.max_accel_m_s2,
            "watchdog_timeout_s": cfg.watchdog_timeout_s,
            "heartbeat_period_s": cfg.heartbeat_period_s,
            "gc_policy": cfg.gc_policy,
        }
        for name, v in values.items():
            await self._write(f"{N.CONFIG}.{name}", v)

    async def _count(self, name: str) -> None:
        self._counts[name] += 1
        await self._write(f"{N.DIAGNOSTICS}.{name}", self._counts[name] & _U32)

    def _field_callback(self, name: str) -> Any:
        async def callback(_handle: int, _value: ua.DataValue, *_args: Any) -> None:
            self._fresh.add(name)

        return callback

    def _snapshot(self, fresh: set[str]) -> tuple[Measurement, int]:
        """The measurement from the input nodes, NaN (None for the scan's arrays) for
        missing/malformed fields, and flags."""
        values: dict[str, Any] = {}
        flags = 0
        for name, (bit, required) in _FIELDS.items():
            array = name in _ARRAY_FIELDS
            value: Any = None if array else math.nan
            ok = name in fresh
            if ok:
                dv = self._aspace.read_attribute_value(
                    self._ids[f"{N.MEASUREMENT}.{name}"], ua.AttributeIds.Value
                )
                raw = dv.Value.Value if dv.Value is not None else None
                good = dv.StatusCode is None or dv.StatusCode.is_good()
                if not good:
                    ok = False
                elif array:
                    ok = _is_float_list(raw, N.node(N.MEASUREMENT, name).max_length)
                    if ok and raw:  # (empty: no scan this cycle)
                        value = tuple(raw)
                elif isinstance(raw, float):
                    value = raw
                else:
                    ok = False
            if not ok and (required or name in fresh):
                flags |= int(bit)
            values[name] = value
        return Measurement(**values), flags

    # ------------------------------------------------------------------ the step
    async def _on_sequence(self, _handle: int, dv: ua.DataValue, *_args: Any) -> None:
        """Datachange callback of ``Measurement.sequence``: one controller step."""
        rx = time.monotonic()
        lock = self._lock
        if lock is None:  # pragma: no cover - callbacks only after start()
            return
        async with lock:
            try:
                await self._step_locked(dv, rx)
            except Exception as exc:  # never into the OPC UA stack
                await self._internal_error(exc)
                try:
                    safe = self._safe_command(
                        Status.SOLVER_FAILED,
                        int(StepFlag.INTERNAL_ERROR | StepFlag.DECELERATING),
                        self.config.control_period_s,
                    )
                    await self._publish(safe, self._last_seq, "step", limit=False)
                except Exception:  # pragma: no cover - nothing more we can do
                    logger.exception("gateway: could not publish the safe command")
                finally:
                    await self._end_landing("step raised")

    async def _step_locked(self, dv: ua.DataValue, rx: float) -> None:
        raw = dv.Value.Value if dv is not None and dv.Value is not None else None
        fresh, self._fresh = self._fresh, set()
        if isinstance(raw, bool) or not isinstance(raw, int):
            # A Bad status code nulls the value; there is no sequence to answer.
            await self._count("bad_inputs")
            return
        seq = raw & _U32
        if seq == self._last_seq:
            await self._count("duplicate_sequences")
            return
        self._last_seq = seq
        meas, in_flags = self._snapshot(fresh)
        if self._limiter_from_measurement:
            self._restart_limiter(meas.hoist_speed_m_s)
        t = meas.time_s
        advanced = math.isfinite(t) and (self._last_time_s is None or t > self._last_time_s)
        if not self._armed:
            self._armed, self._fresh_rx = True, rx
        if advanced:
            self._last_time_s, self._fresh_rx = t, rx
            if self._tripped:
                self._tripped = False
                await self._write(f"{N.DIAGNOSTICS}.watchdog_tripped", False)
                logger.info("gateway: fresh measurement (sequence %d), watchdog released", seq)
        # The controller steps on every new sequence, so that its state follows the PLC's.
        if self._observe_only():
            cmd = await self._controller_observe(meas)
        else:
            self._gc.step()  # the first step after the start or a Reset starts a landing
            cmd = await self._controller_step(meas)
        if in_flags:
            await self._count("bad_inputs")
            status = cmd.status if cmd.status in _FALLBACK_STATUSES else Status.BAD_MEASUREMENT
            cmd = dataclasses.replace(cmd, status=status, flags=int(cmd.flags) | in_flags)
        now = time.monotonic()
        if not self._tripped and now - self._fresh_rx > self.config.watchdog_timeout_s:
            await self._trip(now, "measurement time stamp has not advanced")
        if self._tripped:
            # Writes go on, but their time stamp is frozen: the answer is the safe ramp.
            cmd = self._stop_command(
                int(cmd.flags) | int(StepFlag.STALE_TIME | StepFlag.DECELERATING),
                now,
                step_time_s=cmd.step_time_s,
            )
            await self._publish(cmd, seq, "step", limit=False, at_s=now)
        else:
            await self._publish(cmd, seq, "step")
        await self._count("steps")
        if cmd.phase is Phase.RELEASED:
            await self._end_landing("released")
        elif self._tripped:
            await self._end_landing("watchdog")
        elif cmd.flags & StepFlag.INTERNAL_ERROR:
            await self._end_landing("step raised")

    async def _end_landing(self, reason: str) -> None:
        """A landing's end for the GC policy; its collection's count to the diagnostics."""
        found = self._gc.end_landing(reason)
        if found is not None:
            await self._write(f"{N.DIAGNOSTICS}.gc_unreachable", min(found, _U32))

    async def _trip(self, now: float, reason: str) -> None:
        """Enter the watchdog's safe stop (call with the lock held)."""
        self._tripped = True
        # The reference's acceleration at the trip: that of the last step if the PLC is still
        # cycling (a frozen time stamp), zero if the reference has been held (a stalled PLC).
        recent = now - self._t_u <= 2.0 * self.config.control_period_s
        self._stop = JerkLimitedStop.plan(
            v0_m_s=self._u,
            a0_m_s2=self._a_ref if recent else 0.0,
            max_accel_m_s2=self.config.max_accel_m_s2,
            max_jerk_m_s3=self.config.max_jerk_m_s3,
        )
        self._t_trip = now  # the ramp starts at the trip, not at the last command
        await self._count("watchdog_trips")
        await self._write(f"{N.DIAGNOSTICS}.watchdog_tripped", True)
        logger.warning(
            "gateway: %s for %.3f s (> %.3f s): safe stop",
            reason,
            now - self._fresh_rx,
            self.config.watchdog_timeout_s,
        )

    async def _controller_step(self, meas: Measurement) -> Command:
        t0 = time.perf_counter()
        try:
            if self.config.step_in_thread:
                out = await asyncio.to_thread(self.controller.step, meas)
            else:
                out = self.controller.step(meas)
            cmd = _normalise(out)
        except Exception as exc:  # a controller must not raise; guard anyway
            await self._internal_error(exc)
            return self._safe_command(
                Status.SOLVER_FAILED,
                int(StepFlag.INTERNAL_ERROR | StepFlag.DECELERATING),
                self.config.control_period_s,
                step_time_s=time.perf_counter() - t0,
            )
        if cmd.step_time_s <= 0.0:
            cmd = dataclasses.replace(cmd, step_time_s=time.perf_counter() - t0)
        return cmd

    def _observe_only(self) -> bool:
        """Whether ``Measurement.observe_only`` holds a Good true (anything else: stepping)."""
        dv = self._aspace.read_attribute_value(
            self._ids[f"{N.MEASUREMENT}.observe_only"], ua.AttributeIds.Value
        )
        good = dv.StatusCode is None or dv.StatusCode.is_good()
        return bool(good and dv.Value is not None and dv.Value.Value is True)

    async def _controller_observe(self, meas: Measurement) -> Command:
        """An observe-only tick (module docstring): ``controller.observe``, a zero command."""
        t0 = time.perf_counter()
        observe = getattr(self.controller, "observe", None)
        flags = 0
        if callable(observe):
            try:
                if self.config.step_in_thread:
                    out = await asyncio.to_thread(observe, meas)
                else:
                    out = observe(meas)
                if isinstance(out, bool) or not isinstance(out, int):
                    raise TypeError(f"controller.observe returned {type(out).__name__}, not int")
                flags = out & _U64
            except Exception as exc:  # a controller must not raise; guard anyway
                await self._internal_error(exc)
                flags = int(StepFlag.INTERNAL_ERROR)
        flags |= int(StepFlag.OBSERVING)
        return Command(
            hoist_speed_ref_m_s=0.0,
            phase=self._phase,
            status=status_of(flags),
            fallback=False,
            step_time_s=time.perf_counter() - t0,
            flags=flags,
        )

    async def _internal_error(self, exc: BaseException) -> None:
        text = f"{type(exc).__name__}: {exc}"[:500]
        if self._errors_logged < 10:
            logger.error("gateway: caught %s (safe command)", text, exc_info=exc)
            self._errors_logged += 1
        else:
            logger.debug("gateway: caught %s (safe command)", text)
        await self._count("internal_errors")
        await self._write(f"{N.DIAGNOSTICS}.last_error", text)

    def _stop_command(self, flags: int, now: float, step_time_s: float = 0.0) -> Command:
        """The watchdog's command: the jerk-limited stop planned at the trip, at ``now``."""
        u = self._stop.speed_at(now - self._t_trip)
        flags = flags if u != 0.0 else flags & ~int(StepFlag.DECELERATING)
        return Command(
            hoist_speed_ref_m_s=u,
            phase=self._phase,
            status=Status.STALE_MEASUREMENT,
            fallback=True,
            step_time_s=step_time_s,
            flags=flags,
        )

    def _safe_command(
        self, status: Status, flags: int, dt_s: float, step_time_s: float = 0.0
    ) -> Command:
        """Decelerate from the last written speed towards zero at the acceleration limit."""
        dv = self.config.max_accel_m_s2 * max(dt_s, 0.0)
        u = self._u
        u = max(u - dv, 0.0) if u > 0.0 else min(u + dv, 0.0)
        flags = flags if u != 0.0 else flags & ~int(StepFlag.DECELERATING)
        return Command(
            hoist_speed_ref_m_s=u,
            phase=self._phase,
            status=status,
            fallback=True,
            step_time_s=step_time_s,
            flags=flags,
        )

    def _restart_limiter(self, hoist_speed_m_s: float) -> None:
        """After `Reset`: the limiter's previous speed becomes the measured hoist speed.

        A speed within ``standstill_speed_m_s`` of zero is standstill (0 exactly: the encoder's
        noise must not clip a controller that starts from rest). A non-finite measurement keeps
        the last written command as the base (and the restart pending): the hoist is assumed
        where it was told to be.
        """
        if not math.isfinite(hoist_speed_m_s):
            return
        cfg = self.config
        v = float(hoist_speed_m_s) if abs(hoist_speed_m_s) > cfg.standstill_speed_m_s else 0.0
        self._u = min(max(v, -cfg.max_speed_m_s), cfg.max_speed_m_s)
        self._limiter_from_measurement = False

    def _limit(self, cmd: Command) -> Command:
        """Speed limit and acceleration limit from the last written command."""
        cfg = self.config
        u = float(cmd.hoist_speed_ref_m_s)
        vmax = cfg.max_speed_m_s
        dv = cfg.max_accel_m_s2 * cfg.control_period_s
        tol = 1e-9 * dv + 1e-12
        flags = 0
        if u > self._u + dv + tol:
            u, flags = self._u + dv, flags | int(StepFlag.ACCEL_CLIPPED)
        elif u < self._u - dv - tol:
            u, flags = self._u - dv, flags | int(StepFlag.ACCEL_CLIPPED)
        if u > vmax * (1.0 + 1e-12):
            u, flags = vmax, flags | int(StepFlag.SPEED_CLIPPED)
        elif u < -vmax * (1.0 + 1e-12):
            u, flags = -vmax, flags | int(StepFlag.SPEED_CLIPPED)
        if not flags:
            return cmd  # within the limits (to rounding): passed through bit for bit
        u = min(max(u, -vmax), vmax)  # the limiter's own arithmetic stays exactly inside
        status = Status.COMMAND_LIMITED if cmd.status == Status.OK else cmd.status
        return dataclasses.replace(
            cmd, hoist_speed_ref_m_s=u, status=status, flags=int(cmd.flags) | flags
        )

    async def _publish(
        self,
        cmd: Command,
        seq: int | None,
        source: str,
        *,
        limit: bool = True,
        at_s: float | None = None,
    ) -> None:
        """Write a command (through the limiter unless it is a safe ramp); ``Command.sequence``
        last (if it answers a measurement). ``at_s``: the monotonic time the command is the
        value for (a watchdog stop's sample time; default now)."""
        if limit:
            limited = self._limit(cmd)
            if limited is not cmd:
                await self._count("limited_commands")
            cmd = limited
        u = float(cmd.hoist_speed_ref_m_s)
        if source == "step":
            self._a_ref = (u - self._u) / self.config.control_period_s
        self._u = u
        self._t_u = time.monotonic() if at_s is None else at_s
        self._phase = cmd.phase
        self._last_cmd = cmd
        for name in COMMAND_FIELDS:
            spec = N.node(N.COMMAND, name)
            await self._write(spec.node_id, _node_value(spec.data_type, getattr(cmd, name)))
        if seq is not None:
            await self._write(f"{N.COMMAND}.sequence", seq)
        if self._keep_history:
            rec = CommandRecord(self._t_u - self._t_start, source, seq, cmd)
            with self._hist_lock:
                self._history.append(rec)

    # ------------------------------------------------------------------ periodic tasks
    async def _watchdog_loop(self) -> None:
        period = self.config.watchdog_period_s
        while True:
            await asyncio.sleep(period)
            try:
                await self._watchdog_tick(time.monotonic())
            except Exception as exc:  # keep the watchdog alive whatever happens
                await self._internal_error(exc)

    async def _watchdog_tick(self, now: float) -> None:
        age = now - self._fresh_rx if self._armed else math.nan
        await self._write(f"{N.DIAGNOSTICS}.measurement_age_s", age)
        if not self._armed or age <= self.config.watchdog_timeout_s:
            return
        lock = self._lock
        if lock is None:  # pragma: no cover
            return
        async with lock:
            if time.monotonic() - self._fresh_rx <= self.config.watchdog_timeout_s:
                return  # a measurement arrived while we waited for the lock
            if not self._tripped:
                await self._trip(now, "no fresh measurement")
            last = self._last_cmd
            held = (
                self._u == 0.0
                and last is not None
                and last.status == Status.STALE_MEASUREMENT
                and last.fallback
            )  # stopped and reported: hold
            if not held:
                cmd = self._stop_command(int(StepFlag.STALE_TIME | StepFlag.DECELERATING), now)
                await self._publish(cmd, None, "watchdog", limit=False, at_s=now)
            await self._end_landing("watchdog")

    async def _heartbeat_loop(self) -> None:
        beat = 0
        period = self.config.heartbeat_period_s
        while True:
            await asyncio.sleep(period)
            beat = (beat + 1) & _U32
            try:
                await self._write(f"{N.DIAGNOSTICS}.heartbeat", beat)
                await self._write(
                    f"{N.DIAGNOSTICS}.server_time_s", time.monotonic() - self._t_start
                )
            except Exception as exc:  # pragma: no cover - keep beating
                await self._internal_error(exc)

    # ------------------------------------------------------------------ reset
    async def _reset_method(self, _parent: ua.NodeId) -> list[ua.Variant]:
        """OPC UA method ``GantryMpc.Reset()``: reset the controller for a new landing."""
        lock = self._lock
        if lock is None:  # pragma: no cover
            return []
        async with lock:
            await self._end_landing("reset")
            try:
                self.controller.reset()
            except Exception as exc:
                await self._internal_error(exc)
                raise ua.UaStatusCodeError(ua.StatusCodes.BadInternalError) from exc
            self._gc.arm()
            self._clear_state()
            # A new landing starts from the hoist as measured, not from the last command.
            self._limiter_from_measurement = True
            logger.info("gateway: controller reset")
        return []


def _normalise(out: Any) -> Command:
    """Check a controller's return value; coerce its fields to the node types.

    Raises
    ------
    TypeError, ValueError
        If it is not a `Command` or its speed reference is not finite.
    """
    if not isinstance(out, Command):
        raise TypeError(f"controller.step returned {type(out).__name__}, not a Command")
    u = float(out.hoist_speed_ref_m_s)
    if not math.isfinite(u):
        raise ValueError(f"controller.step returned a non-finite speed reference {u!r}")

    def finite(v: Any) -> float:
        f = float(v)
        return f if math.isfinite(f) else 0.0

    return Command(
        hoist_speed_ref_m_s=u,
        phase=Phase(int(out.phase)),
        status=Status(int(out.status)),
        fallback=bool(out.fallback),
        solve_time_s=finite(out.solve_time_s),
        step_time_s=finite(out.step_time_s),
        iterations=int(out.iterations),
        slack_m=finite(out.slack_m),
        flags=int(out.flags),
        touchdown_time_s=float(getattr(out, "touchdown_time_s", math.nan)),
        touchdown_rel_velocity_m_s=float(getattr(out, "touchdown_rel_velocity_m_s", math.nan)),
    )


class ServerThread:
    """An OPC UA server (an object with async ``start()``, ``stop()`` and an ``endpoint``)
    running in a background thread with its own event loop, for synchronous callers.

    Parameters
    ----------
    server : object
        The server; started and stopped on the thread's loop only.
    label : str
        Names the server in errors, logs and the thread's name.
    """

    def __init__(self, server: Any, *, label: str) -> None:
        self.server = server
        self._label = label
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def endpoint(self) -> str:
        """The server's endpoint (real port)."""
        return str(self.server.endpoint)

    def start(self, timeout_s: float = 60.0) -> Self:
        """Start the thread and wait until the server listens.

        Raises
        ------
        GantryMpcError
            If the server failed to start or did not start within ``timeout_s``.
        """
        if self._thread is not None:
            return self
        self._thread = threading.Thread(
            target=self._main, name=f"gantry-mpc-{self._label}", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise GantryMpcError(f"{self._label}: server did not start within {timeout_s:g} s")
        if self._error is not None:
            err = self._error
            self.stop()
            raise GantryMpcError(f"{self._label}: server failed to start: {err}") from err
        return self

    def _main(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            try:
                await self.server.start()
            except BaseException as exc:
                self._error = exc
                self._ready.set()
                return
            self._ready.set()
            try:
                await self._stop.wait()
            finally:
                await self.server.stop()

        try:
            asyncio.run(main())
        except BaseException as exc:  # pragma: no cover - reported through start()
            self._error = exc
            self._ready.set()

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop the server and join the thread (idempotent)."""
        loop, ev, th = self._loop, self._stop, self._thread
        if loop is not None and ev is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(ev.set)
            except RuntimeError:  # pragma: no cover - loop already closed
                pass
        if th is not None:
            th.join(timeout_s)
            if th.is_alive():  # pragma: no cover
                logger.warning("%s thread did not stop within %.1f s", self._label, timeout_s)
        self._thread = None

    def call(self, coro_fn: Any, timeout_s: float = 30.0) -> Any:
        """Run ``coro_fn()`` (a coroutine function) on the server's loop and return its result."""
        loop = self._loop
        if loop is None:
            raise GantryMpcError(f"{self._label}: thread not started")
        return asyncio.run_coroutine_threadsafe(coro_fn(), loop).result(timeout_s)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class GatewayThread(ServerThread):
    """A `GatewayServer` running in a background thread with its own event loop
    (`ServerThread`).

    For synchronous callers: the tests, the benchmark and `gateway.plc.simulate_landing`.

    Parameters
    ----------
    controller : HoistController
        The controller the server owns (used from the server's thread only).
    config : GatewayConfig, optional
        As for `GatewayServer`.
    """

    def __init__(self, controller: HoistController, config: GatewayConfig | None = None) -> None:
        super().__init__(GatewayServer(controller, config), label="gateway")
