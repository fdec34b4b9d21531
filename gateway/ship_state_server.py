"""The ship state shared over OPC UA: a server owning one `controller.ship_state.ShipStateService`
for the whole ship, and the cranes' client (`RemoteShipState`) with the service's read API.

Why a server of its own
-----------------------
A gateway (`gateway.server.GatewayServer`) is one crane's: it owns that crane's controller
and answers its PLC in lock-step. The ship state is one per ship and outlives any crane's
landing; every crane's gateway (or controller process) is its client. So it is its own OPC UA
server (its own namespace, `NAMESPACE_URI`), which one of the cranes' hosts or the terminal's
server runs, with the same endpoint rules and the same security options as a gateway
(`gateway.security.SecurityConfig`).

Node layout (gateway/README.md, "Ship-state server")
----------------------------------------------------
Object ``Objects/ShipState`` with methods

* ``Announce(crane, start_s, duration_s, mass_kg, x_m, y_m, z_m, kind) -> id``
* ``Withdraw(id)``
* ``Complete(id, start_s, duration_s)`` (NaN: as announced)
* ``PublishIdentification(crane, time_s, names, values)`` (``IdentifiedShip`` fields by name)

and read-only variables: the transfers as parallel arrays (``Transfers.id``, ``crane``,
``start_s``, ``duration_s``, ``mass_kg``, ``x_m``, ``y_m``, ``z_m``, ``kind``, ``state``, in
id order) with ``Transfers.revision`` (incremented on every change, written last), the
identifications likewise (``Identifications.*``), ``Diagnostics.*`` and ``Config.*``.

Bad input
---------
Each argument must have its declared type (``BadTypeMismatch`` on it otherwise) and the
call the declared number (``BadArgumentsMissing`` / ``BadTooManyArguments``); a value the
service refuses gives ``BadOutOfRange`` (a number outside its range) or
``BadInvalidArgument`` (a name or a kind), with that code on the argument in
``InputArgumentResults``; an unknown id ``BadNotFound``; withdrawing a completed transfer
``BadInvalidState``. The service's message (naming the field and the allowed range) goes to
``Diagnostics.last_error``; ``Diagnostics.refused_calls`` counts them. Nothing a client sends
reaches the OPC UA stack as an exception.

Bit for bit
-----------
`RemoteShipState.moment_schedule` reads every transfer array and the revision in one Read
request and replays them, in id order, into a local `ShipStateService` (rebuilt only when the
revision changed), whose `moment_schedule` it returns: Doubles cross OPC UA unchanged and the
service's sums run in id order, so a crane's schedule is bit-identical to the server's own.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from asyncua import Client, Server, ua

from controller.identification import ConsistencyAlarm, GMRejection, IdentifiedShip
from controller.ship_state import (
    AnnouncedTransfer,
    DeckPoint,
    IdentificationRecord,
    MomentSchedule,
    ShipStateService,
    TransferKind,
    TransferState,
)
from gateway.security import APPLICATION_URI, ClientSecurity, SecurityConfig, configure_server
from gateway.server import ServerThread, check_endpoint
from ship_model.errors import ConfigError, GantryMpcError

__all__ = [
    "DEFAULT_ENDPOINT",
    "IDENTIFICATION_FIELDS",
    "LAYOUT_VERSION",
    "METHODS",
    "NAMESPACE_URI",
    "ROOT_NAME",
    "TRANSFER_ARRAYS",
    "RemoteShipState",
    "ShipStateServer",
    "ShipStateThread",
    "main",
    "readme_table",
]

logger = logging.getLogger(__name__)

#: Namespace of every ship-state node (clients resolve its index by URI).
NAMESPACE_URI = "urn:gantry-mpc:ship-state"
#: BrowseName (and NodeId string) of the object under ``Objects``.
ROOT_NAME = "ShipState"
#: Bumped when a node or method is renamed, removed, retyped or changes meaning.
LAYOUT_VERSION = 1
#: Default endpoint (loopback; a gateway's default port + 1).
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4841"

_U32 = 0xFFFFFFFF

#: ``IdentifiedShip`` fields published by name (``alarm`` as the flag's integer value).
IDENTIFICATION_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(IdentifiedShip))
#: The ``IdentifiedShip`` fields that are flags, published as their integer bits (UInt32).
FLAG_FIELDS: dict[str, type] = {"alarm": ConsistencyAlarm, "gm_rejection": GMRejection}


@dataclass(frozen=True)
class ArraySpec:
    """One read-only variable: ``<group>.<name>``, its type, an array or a scalar."""

    group: str
    name: str
    data_type: str
    array: bool
    unit: str
    description: str

    @property
    def node_id(self) -> str:
        return f"{self.group}.{self.name}"


def _a(group: str, name: str, dt: str, unit: str, text: str, array: bool = True) -> ArraySpec:
    return ArraySpec(group, name, dt, array, unit, text)


#: The transfers, in id order (one element per transfer, announced or completed).
TRANSFER_ARRAYS: tuple[ArraySpec, ...] = (
    _a("Transfers", "id", "UInt32", "-", "The service's id (sequential from 0; gaps: withdrawn)"),
    _a("Transfers", "crane", "String", "-", "The announcing crane"),
    _a("Transfers", "start_s", "Double", "s", "Start of the linear ramp (service clock)"),
    _a("Transfers", "duration_s", "Double", "s", "Ramp duration (0: a step)"),
    _a("Transfers", "mass_kg", "Double", "kg", "Mass transferred (> 0; kind says which way)"),
    _a("Transfers", "x_m", "Double", "m", "Centre of gravity x (from the AP, ship axes)"),
    _a("Transfers", "y_m", "Double", "m", "Centre of gravity y (to port, ship axes)"),
    _a("Transfers", "z_m", "Double", "m", "Centre of gravity z (above the keel)"),
    _a("Transfers", "kind", "String", "-", '"load" or "discharge"'),
    _a("Transfers", "state", "String", "-", '"announced" or "completed"'),
)
_SCALARS: tuple[ArraySpec, ...] = (
    _a("Transfers", "revision", "UInt32", "-", "Incremented on every change; written last", False),
    _a("Identifications", "revision", "UInt32", "-", "Incremented on every publication", False),
    _a("Diagnostics", "calls", "UInt32", "-", "Method calls answered Good", False),
    _a("Diagnostics", "refused_calls", "UInt32", "-", "Method calls refused (a Bad status)", False),
    _a("Diagnostics", "last_error", "String", "-", "Why the last call was refused", False),
    _a("Config", "layout_version", "UInt32", "-", "Version of this node layout", False),
    _a("Config", "ship", "String", "-", "Ship name (empty: none given)", False),
    _a("Config", "length_m", "Double", "m", "x range checked: [0, length_m] (nan: none)", False),
    _a("Config", "breadth_m", "Double", "m", "y range checked: +-breadth_m/2 (nan: none)", False),
)
#: The identifications, in publication order: crane, time and every `IDENTIFICATION_FIELDS`.
IDENTIFICATION_ARRAYS: tuple[ArraySpec, ...] = (
    _a("Identifications", "crane", "String", "-", "The publishing crane"),
    _a("Identifications", "time_s", "Double", "s", "When (service clock)"),
    *(
        _a(
            "Identifications",
            name,
            "UInt32" if name in FLAG_FIELDS else "Double",
            "-",
            f"{FLAG_FIELDS[name].__name__} bits"
            if name in FLAG_FIELDS
            else "IdentifiedShip field (nan: not learnt)",
        )
        for name in IDENTIFICATION_FIELDS
    ),
)
VARIABLES: tuple[ArraySpec, ...] = TRANSFER_ARRAYS + IDENTIFICATION_ARRAYS + _SCALARS
GROUPS: tuple[str, ...] = ("Transfers", "Identifications", "Diagnostics", "Config")


@dataclass(frozen=True)
class MethodSpec:
    """A method of ``ShipState``: its input arguments (name, type, array) and outputs."""

    name: str
    inputs: tuple[tuple[str, str, bool], ...]
    outputs: tuple[tuple[str, str, bool], ...]
    description: str


METHODS: dict[str, MethodSpec] = {
    m.name: m
    for m in (
        MethodSpec(
            "Announce",
            (
                ("crane", "String", False),
                ("start_s", "Double", False),
                ("duration_s", "Double", False),
                ("mass_kg", "Double", False),
                ("x_m", "Double", False),
                ("y_m", "Double", False),
                ("z_m", "Double", False),
                ("kind", "String", False),
            ),
            (("id", "UInt32", False),),
            "Announce a transfer; its id",
        ),
        MethodSpec("Withdraw", (("id", "UInt32", False),), (), "Withdraw an announced transfer"),
        MethodSpec(
            "Complete",
            (
                ("id", "UInt32", False),
                ("start_s", "Double", False),
                ("duration_s", "Double", False),
            ),
            (),
            "Mark a transfer worked (NaN start / duration: as announced)",
        ),
        MethodSpec(
            "PublishIdentification",
            (
                ("crane", "String", False),
                ("time_s", "Double", False),
                ("names", "String", True),
                ("values", "Double", True),
            ),
            (),
            "Record what a landing identified (IdentifiedShip fields by name)",
        ),
    )
}


def readme_table() -> str:
    """The Markdown tables of methods and variables in gateway/README.md."""
    rows = ["| Method | inputs | outputs | meaning |", "|---|---|---|---|"]

    def args(a: tuple[tuple[str, str, bool], ...]) -> str:
        return ", ".join(f"`{n}` {t}{'[]' if arr else ''}" for n, t, arr in a) or "-"

    for m in METHODS.values():
        rows.append(
            f"| `{ROOT_NAME}.{m.name}` | {args(m.inputs)} | {args(m.outputs)} | {m.description} |"
        )
    rows += ["", "| NodeId (`ns=<idx>;s=...`) | type | unit | meaning |", "|---|---|---|---|"]
    for v in VARIABLES:
        if v.group == "Identifications" and v.name in IDENTIFICATION_FIELDS[1:]:
            continue
        name = v.node_id if v.name != IDENTIFICATION_FIELDS[0] else "Identifications.<field>"
        text = (
            v.description
            if v.name != IDENTIFICATION_FIELDS[0]
            else (
                "One array per IdentifiedShip field "
                "(alarm, gm_rejection: UInt32 bits; the others Double)"
            )
        )
        dt = f"{v.data_type}[]" if v.array else v.data_type
        rows.append(f"| `{name}` | {dt} | {v.unit} | {text} |")
    return "\n".join(rows)


class _Refused(Exception):
    """A call refused with ``code``, ``argument`` the index of the bad input (or None)."""

    def __init__(self, code: int, message: str, argument: int | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.argument = argument


def _field_index(method: MethodSpec, message: str) -> int | None:
    """The input argument a `ConfigError` names (its message starts ``field: ...``)."""
    field = message.split(":", 1)[0].strip()
    for i, (name, _, _) in enumerate(method.inputs):
        if name == field:
            return i
    return None


def _checked_args(method: MethodSpec, args: Sequence[Any]) -> list[Any]:
    """The Python values of ``args`` (Variants), each of its declared type, or `_Refused`."""
    n, want = len(args), len(method.inputs)
    if n < want:
        raise _Refused(
            ua.StatusCodes.BadArgumentsMissing,
            f"{method.name}: {n} arguments, expected {want} "
            f"({', '.join(a[0] for a in method.inputs)})",
        )
    if n > want:
        raise _Refused(
            ua.StatusCodes.BadTooManyArguments, f"{method.name}: {n} arguments, expected {want}"
        )
    out = []
    for i, (arg, (name, dt, array)) in enumerate(zip(args, method.inputs, strict=True)):
        vt = getattr(ua.VariantType, dt)
        ok = isinstance(arg, ua.Variant) and arg.VariantType == vt
        value = arg.Value if isinstance(arg, ua.Variant) else None
        if ok and array:
            ok = value is None or isinstance(value, list)
            value = [] if value is None else value
        elif ok:
            ok = not isinstance(value, list)
        if ok and dt == "String" and not array and value is None:
            value = ""
        if not ok:
            got = arg.VariantType.name if isinstance(arg, ua.Variant) else type(arg).__name__
            shape = "array" if isinstance(value, list) else "scalar"
            raise _Refused(
                ua.StatusCodes.BadTypeMismatch,
                f"{method.name}.{name}: expected a {dt}{' array' if array else ''}, got a "
                f"{got} {shape}",
                i,
            )
        out.append(value)
    return out


class ShipStateServer:
    """An OPC UA server owning one `ShipStateService` (asyncio; module docstring).

    Parameters
    ----------
    service : ShipStateService, optional
        The service (default: one without position checks); `ShipStateService.for_ship`
        checks positions against the ship.
    endpoint : str
        ``opc.tcp://HOST:PORT``: loopback unless ``security`` is given
        (`gateway.server.check_endpoint`); port 0 = any free port.
    security : gateway.security.SecurityConfig, optional
        As a gateway's (the same policies, certificates, trust list, users).
    ship_name : str
        Reported in ``Config.ship``.

    Raises
    ------
    ConfigError
        On a bad endpoint or security configuration.
    """

    def __init__(
        self,
        service: ShipStateService | None = None,
        *,
        endpoint: str = DEFAULT_ENDPOINT,
        security: SecurityConfig | None = None,
        ship_name: str = "",
    ) -> None:
        if security is not None and not isinstance(security, SecurityConfig):
            raise ConfigError(
                f"ship_state.security: expected a SecurityConfig, got {type(security).__name__}"
            )
        check_endpoint(endpoint, secured=security is not None)
        self.service = ShipStateService() if service is None else service
        self.security = security
        self.ship_name = str(ship_name)
        self._endpoint = endpoint
        self._server: Server | None = None
        self._ids: dict[str, ua.NodeId] = {}
        self._revision = 0
        self._id_revision = 0
        self._counts = {"calls": 0, "refused_calls": 0}

    @property
    def endpoint(self) -> str:
        """The endpoint clients connect to (with the real port once started)."""
        return self._endpoint

    @property
    def revision(self) -> int:
        """``Transfers.revision``."""
        return self._revision

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Build the address space and listen (idempotent).

        Raises
        ------
        GantryMpcError
            If the endpoint cannot be bound.
        """
        if self._server is not None:
            return
        srv = Server()
        await srv.init()
        srv.set_endpoint(self._endpoint)
        srv.set_server_name("gantry-mpc ship state")
        if self.security is None:
            srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        else:
            await srv.set_application_uri(APPLICATION_URI)
            host = urlsplit(self._endpoint).hostname or "localhost"
            await configure_server(srv, self.security, host)
        srv.allow_remote_admin(False)
        idx = await srv.register_namespace(NAMESPACE_URI)
        root = await srv.nodes.objects.add_object(
            ua.NodeId(ROOT_NAME, idx), ua.QualifiedName(ROOT_NAME, idx)
        )
        groups = {
            g: await root.add_object(ua.NodeId(f"{ROOT_NAME}.{g}", idx), ua.QualifiedName(g, idx))
            for g in GROUPS
        }
        for spec in VARIABLES:
            vt = getattr(ua.VariantType, spec.data_type)
            initial: Any = [] if spec.array else ("" if spec.data_type == "String" else 0)
            nid = ua.NodeId(spec.node_id, idx)
            var = await groups[spec.group].add_variable(
                nid, ua.QualifiedName(spec.name, idx), ua.Variant(initial, vt, is_array=spec.array)
            )
            await var.write_attribute(
                ua.AttributeIds.Description,
                ua.DataValue(ua.Variant(ua.LocalizedText(spec.description))),
            )
            if spec.array:
                await var.write_value_rank(ua.ValueRank.OneDimension)
            self._ids[spec.node_id] = nid
        for m in METHODS.values():
            await root.add_method(
                ua.NodeId(f"{ROOT_NAME}.{m.name}", idx),
                ua.QualifiedName(m.name, idx),
                self._handler(m),
                [_argument(a) for a in m.inputs],
                [_argument(a) for a in m.outputs],
            )
        self._server = srv
        svc = self.service
        nan = math.nan
        await self._write("Config.layout_version", LAYOUT_VERSION)
        await self._write("Config.ship", self.ship_name)
        await self._write("Config.length_m", nan if svc.length_m is None else svc.length_m)
        await self._write("Config.breadth_m", nan if svc.breadth_m is None else svc.breadth_m)
        await self._publish_transfers()
        await self._publish_identifications()
        try:
            await srv.start()
        except OSError as exc:
            self._server = None
            raise GantryMpcError(f"ship state: cannot listen on {self._endpoint}: {exc}") from exc
        port = srv.bserver.port if srv.bserver is not None else None
        parts = urlsplit(self._endpoint)
        host = parts.netloc.rsplit(":", 1)[0]
        self._endpoint = urlunsplit(parts._replace(netloc=f"{host}:{port}"))
        logger.info("ship state listening on %s", self._endpoint)

    async def stop(self) -> None:
        """Stop the server (idempotent)."""
        srv, self._server = self._server, None
        if srv is not None:
            await srv.stop()

    async def __aenter__(self) -> ShipStateServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # ------------------------------------------------------------------ nodes
    async def _write(self, node_id: str, value: Any) -> None:
        srv = self._server
        if srv is None:
            return
        spec = _SPECS[node_id]
        vt = getattr(ua.VariantType, spec.data_type)
        await srv.write_attribute_value(
            self._ids[node_id], ua.DataValue(ua.Variant(value, vt, is_array=spec.array))
        )

    async def _publish_transfers(self) -> None:
        """Every transfer array, then ``Transfers.revision`` (last: a reader that sees the
        new revision sees the new arrays)."""
        trs = self.service.transfers()
        cols: dict[str, list[Any]] = {
            "id": [tr.id for tr in trs],
            "crane": [tr.crane for tr in trs],
            "kind": [tr.kind.value for tr in trs],
            "state": [tr.state.value for tr in trs],
        }
        for name in ("start_s", "duration_s", "mass_kg", "x_m", "y_m", "z_m"):
            cols[name] = [float(getattr(tr, name)) for tr in trs]
        for spec in TRANSFER_ARRAYS:
            await self._write(spec.node_id, cols[spec.name])
        await self._write("Transfers.revision", self._revision & _U32)

    async def _publish_identifications(self) -> None:
        recs = self.service.identifications()
        await self._write("Identifications.crane", [r.crane for r in recs])
        await self._write("Identifications.time_s", [float(r.time_s) for r in recs])
        for name in IDENTIFICATION_FIELDS:
            if name in FLAG_FIELDS:
                col: list[Any] = [int(getattr(r.identified, name, 0)) & _U32 for r in recs]
            else:
                col = [float(getattr(r.identified, name, math.nan)) for r in recs]
            await self._write(f"Identifications.{name}", col)
        await self._write("Identifications.revision", self._id_revision & _U32)

    async def _count(self, name: str) -> None:
        self._counts[name] += 1
        await self._write(f"Diagnostics.{name}", self._counts[name] & _U32)

    # ------------------------------------------------------------------ methods
    def _handler(self, method: MethodSpec) -> Any:
        async def call(_parent: ua.NodeId, *args: Any) -> ua.CallMethodResult:
            res = ua.CallMethodResult()
            n_in = len(args)
            try:
                values = _checked_args(method, args)
                try:
                    out = await self._dispatch(method, values)
                except ConfigError as exc:
                    code = _code_for(method, str(exc))
                    idx = _field_index(method, str(exc))
                    raise _Refused(code, f"{method.name}: {exc}", idx) from None
            except _Refused as r:
                return await self._refuse(res, r, n_in)
            except Exception as exc:  # never into the OPC UA stack
                logger.exception("ship state: %s failed", method.name)
                r = _Refused(ua.StatusCodes.BadInternalError, f"{method.name}: {exc}")
                return await self._refuse(res, r, n_in)
            res.OutputArguments = out
            res.InputArgumentResults = [ua.StatusCode() for _ in range(n_in)]
            await self._count("calls")
            return res

        return call

    async def _refuse(self, res: ua.CallMethodResult, r: _Refused, n_in: int) -> Any:
        res.StatusCode = ua.StatusCode(r.code)
        res.InputArgumentResults = [
            ua.StatusCode(r.code if i == r.argument else ua.StatusCodes.Good) for i in range(n_in)
        ]
        text = str(r)[:500]
        logger.info("ship state: refused %s", text)
        await self._write("Diagnostics.last_error", text)
        await self._count("refused_calls")
        return res

    async def _dispatch(self, method: MethodSpec, v: list[Any]) -> list[ua.Variant]:
        svc = self.service
        if method.name == "Announce":
            crane, start, duration, mass, x, y, z, kind = v
            tid = svc.announce(
                crane=crane,
                start_s=start,
                duration_s=duration,
                mass_kg=mass,
                x_m=x,
                y_m=y,
                z_m=z,
                kind=kind,
            )
            await self._changed()
            return [ua.Variant(tid & _U32, ua.VariantType.UInt32)]
        if method.name == "Withdraw":
            svc.withdraw(int(v[0]))
            await self._changed()
            return []
        if method.name == "Complete":
            tid, start, duration = v
            svc.complete(
                int(tid),
                start_s=None if math.isnan(start) else start,
                duration_s=None if math.isnan(duration) else duration,
            )
            await self._changed()
            return []
        crane, t, names, values = v
        svc.publish_identification(crane=crane, time_s=t, identified=_identified(names, values))
        self._id_revision += 1
        await self._publish_identifications()
        return []

    async def _changed(self) -> None:
        self._revision += 1
        await self._publish_transfers()


def _code_for(method: MethodSpec, message: str) -> int:
    """The status code of a `ConfigError` the service raised."""
    if "is not an announced transfer" in message:
        return ua.StatusCodes.BadNotFound
    if "cannot be withdrawn" in message:
        return ua.StatusCodes.BadInvalidState
    i = _field_index(method, message)
    if i is not None and method.inputs[i][1:] == ("Double", False):
        return ua.StatusCodes.BadOutOfRange
    return ua.StatusCodes.BadInvalidArgument


def _identified(names: Sequence[Any], values: Sequence[Any]) -> IdentifiedShip:
    """An `IdentifiedShip` from field names and values (`PublishIdentification`).

    Raises
    ------
    ConfigError
        On arrays of different lengths, an unknown or repeated name, or a bad alarm value.
    """
    if len(names) != len(values):
        raise ConfigError(f"values: {len(values)} values for {len(names)} names")
    fields: dict[str, Any] = {}
    for name, value in zip(names, values, strict=True):
        if name not in IDENTIFICATION_FIELDS:
            raise ConfigError(
                f"names: {name!r} is not an IdentifiedShip field "
                f"({', '.join(IDENTIFICATION_FIELDS)})"
            )
        if name in fields:
            raise ConfigError(f"names: {name!r} given twice")
        fields[name] = float(value)
    for name, flag in FLAG_FIELDS.items():
        if name in fields:
            a = fields[name]
            if not (math.isfinite(a) and a == int(a) and 0 <= a < 2**31):
                raise ConfigError(f"values: {name} = {a!r} is not a {flag.__name__}'s bits")
            fields[name] = flag(int(a))
    return IdentifiedShip(**fields)


def _argument(a: tuple[str, str, bool]) -> ua.Argument:
    name, dt, array = a
    arg = ua.Argument()
    arg.Name = name
    arg.DataType = ua.NodeId(getattr(ua.VariantType, dt).value)
    arg.ValueRank = ua.ValueRank.OneDimension if array else ua.ValueRank.Scalar
    if array:
        arg.ArrayDimensions = [0]
    return arg


_SPECS: dict[str, ArraySpec] = {v.node_id: v for v in VARIABLES}


class ShipStateThread(ServerThread):
    """A `ShipStateServer` in a background thread with its own event loop
    (`gateway.server.ServerThread`), for synchronous callers: the tests, a simulation that
    hosts the ship state.

    Parameters
    ----------
    server : ShipStateServer
    """

    def __init__(self, server: ShipStateServer) -> None:
        super().__init__(server, label="ship state")


# ---------------------------------------------------------------------------- the client
class RemoteShipState:
    """A crane's view of a `ShipStateServer`: the service's API over OPC UA (synchronous).

    It owns a private event loop that runs only during its calls (not for use inside a running
    loop). Reads (`transfers`, `moment_n_m`, `moment_schedule`) take one Read request and
    answer from a local replay of the server's transfers, bit-identical to the server's
    service (module docstring); writes are method calls.

    Parameters
    ----------
    endpoint : str
        The server's endpoint.
    security : gateway.security.ClientSecurity, optional
        As a PLC's (certificate, policy, user).
    request_timeout_s : float
        Timeout of each OPC UA request, s.

    Raises
    ------
    GantryMpcError
        At `connect`: unreachable, or not a ship-state server of this layout.
    """

    def __init__(
        self,
        endpoint: str,
        *,
        security: ClientSecurity | None = None,
        request_timeout_s: float = 10.0,
    ) -> None:
        self.endpoint = endpoint
        self.security = security
        self._timeout_s = float(request_timeout_s)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._client: Client | None = None
        self._ns = 0
        self._read_ids: list[ua.NodeId] = []
        self._mirror_revision: int | None = None
        self._mirror = ShipStateService()
        self._remote_ids: list[int] = []
        #: The server's ``Config.*`` values, read at `connect`.
        self.config: dict[str, Any] = {}

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> RemoteShipState:
        """Open the loop and the session (idempotent)."""
        if self._client is not None:
            return self
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._connect())
        except GantryMpcError:
            self._close_loop()
            raise
        except Exception as exc:
            self._close_loop()
            raise GantryMpcError(f"ship state: cannot connect to {self.endpoint}: {exc}") from exc
        return self

    async def _connect(self) -> None:
        client = Client(self.endpoint, timeout=self._timeout_s)
        if self.security is not None:
            await self.security.apply(client)
        await client.connect()
        try:
            ns = await client.get_namespace_index(NAMESPACE_URI)
        except (ValueError, ua.UaError) as exc:
            await client.disconnect()
            raise GantryMpcError(
                f"{self.endpoint}: no namespace {NAMESPACE_URI!r} (not a ship-state server)"
            ) from exc
        self._ns = ns
        self._client = client
        cfg = [s for s in _SCALARS if s.group == "Config"]
        vals = await self._read([s.node_id for s in cfg])
        self.config = {s.name: v for s, v in zip(cfg, vals, strict=True)}
        if self.config.get("layout_version") != LAYOUT_VERSION:
            await client.disconnect()
            self._client = None
            raise GantryMpcError(
                f"{self.endpoint}: ship-state layout version "
                f"{self.config.get('layout_version')!r}, this client speaks {LAYOUT_VERSION}"
            )
        self._read_ids = [
            ua.NodeId(s.node_id, ns) for s in (*TRANSFER_ARRAYS, _SPECS["Transfers.revision"])
        ]

    def _close_loop(self) -> None:
        if self._loop is not None:
            self._loop.close()
            self._loop = None

    def close(self) -> None:
        """Close the session and the loop (idempotent; errors are logged)."""
        if self._client is not None and self._loop is not None:
            try:
                self._loop.run_until_complete(self._client.disconnect())
            except Exception as exc:  # closing a dead connection
                logger.debug("ship state: disconnect: %s", exc)
        self._client = None
        self._close_loop()

    def __enter__(self) -> RemoteShipState:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _ensure(self) -> asyncio.AbstractEventLoop:
        if self._client is None or self._loop is None:
            self.connect()
        loop = self._loop
        if loop is None:  # pragma: no cover - connect() sets it
            raise GantryMpcError("ship state: not connected")
        return loop

    async def _read(self, node_ids: Sequence[str]) -> list[Any]:
        client = self._client
        if client is None:  # pragma: no cover
            raise GantryMpcError("ship state: not connected")
        dvs = await client.uaclient.read_attributes(
            [ua.NodeId(n, self._ns) for n in node_ids], ua.AttributeIds.Value
        )
        return [dv.Value.Value if dv.Value is not None else None for dv in dvs]

    # ------------------------------------------------------------------ calls
    def call(self, method: str, *args: ua.Variant) -> ua.CallMethodResult:
        """Call ``ShipState.<method>`` with raw Variants; the result, Bad or not (for tools
        and tests: a refusal, or a service fault such as ``BadUserAccessDenied``, is its
        status code, not an exception)."""
        loop = self._ensure()
        try:
            return loop.run_until_complete(self._call_raw(method, list(args)))
        except ua.UaStatusCodeError as exc:
            res = ua.CallMethodResult()
            res.StatusCode = ua.StatusCode(exc.code)
            return res

    async def _call_raw(self, method: str, args: list[ua.Variant]) -> ua.CallMethodResult:
        client = self._client
        if client is None:  # pragma: no cover
            raise GantryMpcError("ship state: not connected")
        req = ua.CallMethodRequest()
        req.ObjectId = ua.NodeId(ROOT_NAME, self._ns)
        req.MethodId = ua.NodeId(f"{ROOT_NAME}.{method}", self._ns)
        req.InputArguments = args
        (res,) = await client.uaclient.call([req])
        return res

    def _call(self, method: str, values: Sequence[Any]) -> list[Any]:
        spec = METHODS[method]
        args = [
            ua.Variant(v, getattr(ua.VariantType, dt), is_array=arr)
            for v, (_, dt, arr) in zip(values, spec.inputs, strict=True)
        ]
        res = self.call(method, *args)
        if res.StatusCode.is_good():
            return [v.Value for v in res.OutputArguments]
        bad = [
            spec.inputs[i][0]
            for i, c in enumerate(res.InputArgumentResults or [])
            if not c.is_good() and i < len(spec.inputs)
        ]
        name = res.StatusCode.name
        if res.StatusCode.value == ua.StatusCodes.BadUserAccessDenied:
            raise GantryMpcError(
                f"ShipState.{method} refused: {name} (this session may only read; "
                "authenticate as a user of the server's users file or user certificates)"
            )
        loop = self._ensure()
        (why,) = loop.run_until_complete(self._read(["Diagnostics.last_error"]))
        raise ConfigError(
            f"ShipState.{method} refused: {name}"
            + (f" (argument {', '.join(bad)})" if bad else "")
            + (f"; the server's last error: {why}" if why else "")
        )

    def announce(
        self,
        *,
        crane: str,
        start_s: float,
        duration_s: float,
        mass_kg: float,
        x_m: float,
        y_m: float,
        z_m: float,
        kind: TransferKind | str = TransferKind.LOAD,
    ) -> int:
        """`ShipStateService.announce` on the server; the server's id.

        Raises
        ------
        ConfigError
            If the server refused it (its status code, the argument and the message).
        GantryMpcError
            If the session may not call (``BadUserAccessDenied``: anonymous, read-only).
        """
        k = kind.value if isinstance(kind, TransferKind) else str(kind)
        vals = [crane, start_s, duration_s, mass_kg, x_m, y_m, z_m, k]
        vals[1:7] = [float(v) for v in vals[1:7]]
        (tid,) = self._call("Announce", vals)
        return int(tid)

    def withdraw(self, transfer_id: int) -> None:
        """`ShipStateService.withdraw` on the server (raises `ConfigError` if refused)."""
        self._call("Withdraw", [_u32("transfer_id", transfer_id)])

    def complete(
        self, transfer_id: int, *, start_s: float | None = None, duration_s: float | None = None
    ) -> None:
        """`ShipStateService.complete` on the server (raises `ConfigError` if refused)."""
        self._call(
            "Complete",
            [
                _u32("transfer_id", transfer_id),
                math.nan if start_s is None else float(start_s),
                math.nan if duration_s is None else float(duration_s),
            ],
        )

    def publish_identification(self, *, crane: str, time_s: float, identified: Any) -> None:
        """`ShipStateService.publish_identification` on the server: every `IdentifiedShip`
        field of ``identified`` by name (raises `ConfigError` if refused)."""
        if identified is None:
            raise ConfigError("identified: None (publish only what a landing identified)")
        names = [n for n in IDENTIFICATION_FIELDS if hasattr(identified, n)]
        values = [
            float(int(getattr(identified, n)) if n in FLAG_FIELDS else getattr(identified, n))
            for n in names
        ]
        self._call("PublishIdentification", [crane, float(time_s), names, values])

    # ------------------------------------------------------------------ reads
    def _sync(self) -> None:
        """Read the transfers (one request); replay them locally if the revision changed."""
        loop = self._ensure()
        for _ in range(5):
            *cols, rev = loop.run_until_complete(
                self._read([s.node_id for s in TRANSFER_ARRAYS] + ["Transfers.revision"])
            )
            cols = [[] if c is None else list(c) for c in cols]
            if len({len(c) for c in cols}) == 1:
                break
            time.sleep(0.001)  # pragma: no cover - a torn read: the arrays mid-update
        else:  # pragma: no cover
            raise GantryMpcError("ship state: the transfer arrays kept changing while read")
        if rev == self._mirror_revision:
            return
        table = dict(zip((s.name for s in TRANSFER_ARRAYS), cols, strict=True))
        mirror = ShipStateService()
        for i in range(len(table["id"])):
            mirror.announce(
                crane=table["crane"][i],
                start_s=table["start_s"][i],
                duration_s=table["duration_s"][i],
                mass_kg=table["mass_kg"][i],
                x_m=table["x_m"][i],
                y_m=table["y_m"][i],
                z_m=table["z_m"][i],
                kind=table["kind"][i],
            )
            if table["state"][i] == TransferState.COMPLETED.value:
                mirror.complete(i)
        self._mirror, self._remote_ids, self._mirror_revision = mirror, table["id"], rev

    @property
    def revision(self) -> int:
        """The server's ``Transfers.revision`` (reads it)."""
        self._sync()
        return int(self._mirror_revision or 0)

    def transfers(
        self,
        start_s: float = -math.inf,
        end_s: float = math.inf,
        *,
        exclude_crane: str | None = None,
    ) -> tuple[AnnouncedTransfer, ...]:
        """`ShipStateService.transfers` of the server's (with the server's ids)."""
        self._sync()
        trs = self._mirror.transfers(start_s, end_s, exclude_crane=exclude_crane)
        return tuple(dataclasses.replace(tr, id=int(self._remote_ids[tr.id])) for tr in trs)

    def moment_n_m(self, t_s: float, *, exclude_crane: str | None = None) -> float:
        """`ShipStateService.moment_n_m` of the server's."""
        self._sync()
        return self._mirror.moment_n_m(t_s, exclude_crane=exclude_crane)

    def moment_schedule(
        self,
        start_s: float,
        end_s: float,
        *,
        exclude_crane: str | None = None,
        time_offset_s: float = 0.0,
        deck_point: DeckPoint | None = None,
    ) -> MomentSchedule:
        """`ShipStateService.moment_schedule` of the server's (bit-identical)."""
        self._sync()
        return self._mirror.moment_schedule(
            start_s,
            end_s,
            exclude_crane=exclude_crane,
            time_offset_s=time_offset_s,
            deck_point=deck_point,
        )

    def identifications(self) -> tuple[IdentificationRecord, ...]:
        """Every identification the server holds, in publication order."""
        loop = self._ensure()
        names = ["Identifications.crane", "Identifications.time_s"] + [
            f"Identifications.{n}" for n in IDENTIFICATION_FIELDS
        ]
        crane, t, *cols = loop.run_until_complete(self._read(names))
        out = []
        for i in range(len(crane or [])):
            fields: dict[str, Any] = {
                n: c[i] for n, c in zip(IDENTIFICATION_FIELDS, cols, strict=True)
            }
            for name, flag in FLAG_FIELDS.items():
                fields[name] = flag(int(fields[name]))
            out.append(
                IdentificationRecord(
                    time_s=t[i], crane=crane[i], identified=IdentifiedShip(**fields)
                )
            )
        return tuple(out)

    def latest_identification(self, *, crane: str | None = None) -> IdentificationRecord | None:
        """The latest identification (by time, then by publication), of ``crane`` if given."""
        recs = [r for r in self.identifications() if crane is None or r.crane == crane]
        if not recs:
            return None
        return recs[max(range(len(recs)), key=lambda i: (recs[i].time_s, i))]


def _u32(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _U32:
        raise ConfigError(f"{name}: expected an id in [0, {_U32}], got {value!r}")
    return int(value)


# ---------------------------------------------------------------------------- CLI
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gateway.ship_state_server [--endpoint E] [--ship S] [security] [--run-for S]``:
    serve a ship state (prints the endpoint, then runs until stopped)."""
    from gateway.cli import add_security_options, security_from_args

    parser = argparse.ArgumentParser(
        prog="python -m gateway.ship_state_server",
        description="Serve the ship state the cranes share over OPC UA (gateway/README.md).",
    )
    parser.add_argument(
        "--endpoint", default=DEFAULT_ENDPOINT, help="opc.tcp://HOST:PORT (port 0: any free)"
    )
    parser.add_argument("--ship", help="bundled ship name or ship TOML: positions are checked")
    parser.add_argument("--run-for", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    add_security_options(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    if not args.verbose:
        logging.getLogger("asyncua").setLevel(logging.ERROR)
    try:
        if args.run_for is not None and not args.run_for >= 0.0:
            raise ConfigError(f"--run-for: {args.run_for!r} s must be >= 0")
        service, name = ShipStateService(), ""
        if args.ship:
            from ship_model.ship import load_ship

            ship = load_ship(args.ship)
            service, name = ShipStateService.for_ship(ship), str(getattr(ship, "name", ""))
        server = ShipStateServer(
            service, endpoint=args.endpoint, security=security_from_args(args), ship_name=name
        )
        return asyncio.run(_serve(server, args.run_for))
    except (ConfigError, GantryMpcError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


async def _serve(server: ShipStateServer, run_for_s: float | None) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError, ValueError):  # pragma: no cover - platform
            pass
    async with server:
        print(f"gantry-mpc ship state listening on {server.endpoint}", flush=True)
        try:
            await asyncio.wait_for(stop.wait(), timeout=run_for_s)
        except TimeoutError:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
