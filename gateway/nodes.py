"""The gateway's OPC UA node layout: one table shared by the server, the simulated PLC and the docs.

Every variable lives in the namespace `NAMESPACE_URI` (clients look its index up by URI; it is
not fixed) under the object ``Objects/GantryMpc``, in four groups (child objects):

``Measurement``
    Written by the PLC every cycle (the only client-writable nodes).
``Command``
    Written by the gateway: the answer to one measurement (``Command.sequence`` echoes it).
``Diagnostics``
    Written by the gateway: heartbeat, watchdog, counters.
``Config``
    Written once at start: what the gateway was configured with (read-only).

A variable's NodeId is the string ``"<group>.<name>"`` (``ns=<idx>;s=Measurement.gap_m``); its
BrowseName is ``name`` (the Python field name, units in the name as in the rest of the project)
and it carries an ``EngineeringUnits`` property (UNECE code) when it has a unit. The method
``GantryMpc.Reset()`` resets the controller for a new landing. See gateway/README.md for the
handshake.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from controller.measurement import MAX_SCAN_POINTS

__all__ = [
    "COMMAND",
    "DEFAULT_ENDPOINT",
    "CONFIG",
    "DIAGNOSTICS",
    "GROUPS",
    "LAYOUT_VERSION",
    "MEASUREMENT",
    "MEASUREMENT_WRITE_ORDER",
    "NAMESPACE_URI",
    "NODES",
    "RESET_METHOD",
    "ROOT_NAME",
    "UNECE_UNITS",
    "NodeSpec",
    "node",
    "readme_table",
]

#: Default server endpoint (loopback: a gateway without OPC UA security binds nowhere else).
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"
#: Namespace of every gateway node (clients resolve its index with ``get_namespace_index``).
NAMESPACE_URI = "urn:gantry-mpc:gateway"
#: BrowseName (and NodeId string) of the gateway's object under ``Objects``.
ROOT_NAME = "GantryMpc"
#: NodeId string of the reset method (a child of the root object).
RESET_METHOD = "GantryMpc.Reset"
#: Bumped when a node is added, renamed, removed, retyped or changes meaning
#: (``Config.layout_version``). 3: the deck scan's nodes; 4: ``Measurement.observe_only``;
#: 5: ``Config.gc_policy`` and ``Diagnostics.gc_unreachable``.
LAYOUT_VERSION = 5

MEASUREMENT = "Measurement"
COMMAND = "Command"
DIAGNOSTICS = "Diagnostics"
CONFIG = "Config"
GROUPS: tuple[str, ...] = (MEASUREMENT, COMMAND, DIAGNOSTICS, CONFIG)

#: Units used by the nodes -> (UNECE common code, description) for ``EngineeringUnits``.
UNECE_UNITS: dict[str, tuple[str, str]] = {
    "m": ("MTR", "metre"),
    "s": ("SEC", "second"),
    "m/s": ("MTS", "metre per second"),
    "m/s^2": ("MSK", "metre per second squared"),
    "N": ("NEW", "newton"),
    "rad": ("C81", "radian"),
    "rad/s": ("2A", "radian per second"),
    "kg": ("KGM", "kilogram"),
}

#: OPC UA built-in types used by the layout (the names of ``asyncua.ua.VariantType`` members).
_TYPES = ("Double", "UInt32", "UInt64", "Int32", "Boolean", "String")


@dataclass(frozen=True)
class NodeSpec:
    """One variable of the layout.

    Parameters
    ----------
    group : str
        One of `GROUPS`.
    name : str
        BrowseName (the Python field name, with its unit).
    data_type : str
        OPC UA built-in type: ``"Double"``, ``"UInt32"``, ``"Int32"``, ``"Boolean"`` or
        ``"String"``. Writes of another type are refused by the server (``BadTypeMismatch``).
    unit : str
        Unit (a key of `UNECE_UNITS`), or ``""`` for none.
    writable : bool
        Whether an OPC UA client may write it (only the measurement nodes).
    initial : Any
        Value at start.
    description : str
        One line, also the node's Description attribute.
    max_length : int
        0 for a scalar; else the node is a one-dimensional array of at most this many
        elements (``ValueRank`` 1, ``ArrayDimensions`` ``[max_length]``), in [0, 100000].
    """

    group: str
    name: str
    data_type: str
    unit: str
    writable: bool
    initial: Any
    description: str
    max_length: int = 0

    def __post_init__(self) -> None:
        # The layout is a module constant: a bad entry is a programming error, caught by the
        # tests at import (ValueError, not assert, so that it survives ``python -O``).
        if self.group not in GROUPS:
            raise ValueError(f"NodeSpec.group: {self.group!r} is not one of {GROUPS}")
        if self.data_type not in _TYPES:
            raise ValueError(f"NodeSpec.data_type: {self.data_type!r} is not one of {_TYPES}")
        if self.unit and self.unit not in UNECE_UNITS:
            raise ValueError(f"NodeSpec.unit: {self.unit!r} is not one of {sorted(UNECE_UNITS)}")
        if not (isinstance(self.max_length, int) and 0 <= self.max_length <= 100_000):
            raise ValueError(f"NodeSpec.max_length: {self.max_length!r} is not in [0, 100000]")

    @property
    def is_array(self) -> bool:
        """Whether the node holds a one-dimensional array (``max_length`` > 0)."""
        return self.max_length > 0

    @property
    def node_id(self) -> str:
        """String identifier of the NodeId, ``"<group>.<name>"``."""
        return f"{self.group}.{self.name}"


def _m(
    name: str, data_type: str, unit: str, initial: Any, description: str, max_length: int = 0
) -> NodeSpec:
    return NodeSpec(MEASUREMENT, name, data_type, unit, True, initial, description, max_length)


def _c(name: str, data_type: str, unit: str, initial: Any, description: str) -> NodeSpec:
    return NodeSpec(COMMAND, name, data_type, unit, False, initial, description)


def _d(name: str, data_type: str, unit: str, initial: Any, description: str) -> NodeSpec:
    return NodeSpec(DIAGNOSTICS, name, data_type, unit, False, initial, description)


def _g(name: str, data_type: str, unit: str, initial: Any, description: str) -> NodeSpec:
    return NodeSpec(CONFIG, name, data_type, unit, False, initial, description)


_NAN = math.nan

#: The whole layout, in documentation order.
NODES: tuple[NodeSpec, ...] = (
    # Measurement: the PLC writes these every cycle, ``sequence`` last.
    _m("sequence", "UInt32", "", 0, "Cycle counter, written LAST; a new value = one step"),
    _m("time_s", "Double", "s", _NAN, "Time stamp of the sample, PLC clock (monotonic)"),
    _m("gap_m", "Double", "m", _NAN, "Laser gap to the landing surface; NaN = dropout"),
    _m("hoist_position_m", "Double", "m", _NAN, "Container bottom above the gantry base"),
    _m("hoist_speed_m_s", "Double", "m/s", _NAN, "Container vertical speed (encoder), + up"),
    _m("rope_force_n", "Double", "N", _NAN, "Rope force (load cell); optional, NaN = none"),
    _m("heel_rad", "Double", "rad", _NAN, "Ship heel (inclinometer); optional, NaN = none"),
    _m("heel_rate_rad_s", "Double", "rad/s", _NAN, "Roll rate (gyro); optional, NaN = none"),
    _m(
        "scan_y_m",
        "Double",
        "m",
        [],
        "Deck scan: the points' y (crane frame); optional, empty = none",
        MAX_SCAN_POINTS,
    ),
    _m(
        "scan_z_m",
        "Double",
        "m",
        [],
        "Deck scan: the points' z, as many as scan_y_m; optional",
        MAX_SCAN_POINTS,
    ),
    _m("scan_time_s", "Double", "s", _NAN, "Deck scan: acquisition time, PLC clock; optional"),
    _m(
        "observe_only",
        "Boolean",
        "",
        False,
        "Hoist held by the drive before the descent: watch the ship, command 0 (held value)",
    ),
    # Command: the gateway's answer, ``sequence`` written last.
    _c("sequence", "UInt32", "", 0, "The Measurement.sequence answered; written LAST"),
    _c("hoist_speed_ref_m_s", "Double", "m/s", 0.0, "Hoist speed reference, + up"),
    _c("phase", "Int32", "", 0, "controller.interface.Phase"),
    _c("status", "Int32", "", 4, "controller.interface.Status (4 = STALE before any step)"),
    _c("fallback", "Boolean", "", True, "The command is a safe fallback, not a plan"),
    _c("flags", "UInt64", "", 0, "controller.interface.StepFlag bits (40 used)"),
    _c("solve_time_s", "Double", "s", 0.0, "QP solve time of this step"),
    _c("step_time_s", "Double", "s", 0.0, "Controller step time"),
    _c("iterations", "UInt32", "", 0, "Solver iterations of this step"),
    _c("slack_m", "Double", "m", 0.0, "Largest soft-constraint violation of the plan"),
    _c("touchdown_time_s", "Double", "s", _NAN, "Predicted time to touchdown; NaN = none"),
    _c("touchdown_rel_velocity_m_s", "Double", "m/s", _NAN, "Predicted touchdown rel. velocity"),
    # Diagnostics: written by the gateway.
    _d("heartbeat", "UInt32", "", 0, "Incremented every heartbeat_period_s (wraps)"),
    _d("server_time_s", "Double", "s", 0.0, "Gateway monotonic clock since start"),
    _d("measurement_age_s", "Double", "s", _NAN, "Age of the last fresh measurement"),
    _d("watchdog_tripped", "Boolean", "", False, "The watchdog is commanding the stop"),
    _d("watchdog_trips", "UInt32", "", 0, "Times the watchdog tripped"),
    _d("steps", "UInt32", "", 0, "Controller steps taken"),
    _d("duplicate_sequences", "UInt32", "", 0, "Sequence writes ignored (unchanged value)"),
    _d("bad_inputs", "UInt32", "", 0, "Steps with a missing or malformed input"),
    _d("internal_errors", "UInt32", "", 0, "Controller exceptions / malformed commands"),
    _d("limited_commands", "UInt32", "", 0, "Commands clipped by the gateway's limiter"),
    _d("last_error", "String", "", "", "Last internal error (empty if none)"),
    _d(
        "gc_unreachable",
        "UInt32",
        "",
        0,
        "Unreachable objects the last landing's gc.collect() found (gc_policy landing)",
    ),
    # Config: written once at start.
    _g("layout_version", "UInt32", "", LAYOUT_VERSION, "Version of this node layout"),
    _g("controller", "String", "", "", "Controller name (mpc, static, reactive, ...)"),
    _g("scenario", "String", "", "", "Scenario the configuration was built from"),
    _g("ship", "String", "", "", "Ship name"),
    _g("container_mass_kg", "Double", "kg", _NAN, "Mass of the container being landed"),
    _g("landing_x_m", "Double", "m", _NAN, "Landing point x (from the AP, ship axes)"),
    _g("landing_y_m", "Double", "m", _NAN, "Landing point y (to port, ship axes)"),
    _g("landing_surface_height_m", "Double", "m", _NAN, "Landing surface above the keel"),
    _g("control_period_s", "Double", "s", _NAN, "Controller period the PLC cycles at"),
    _g("max_speed_m_s", "Double", "m/s", _NAN, "Hoist speed limit enforced"),
    _g("max_accel_m_s2", "Double", "m/s^2", _NAN, "Hoist acceleration limit enforced"),
    _g("watchdog_timeout_s", "Double", "s", _NAN, "Measurement age that trips the watchdog"),
    _g("heartbeat_period_s", "Double", "s", _NAN, "Period of Diagnostics.heartbeat"),
    _g("gc_policy", "String", "", "", "Garbage-collector policy (python, landing)"),
)

_BY_ID: dict[str, NodeSpec] = {n.node_id: n for n in NODES}
if len(_BY_ID) != len(NODES):  # pragma: no cover - layout typo
    raise ValueError("gateway.nodes: duplicate node ids in NODES")

#: The order in which the PLC writes its measurement nodes in one Write request (sequence last).
MEASUREMENT_WRITE_ORDER: tuple[str, ...] = (
    "time_s",
    "gap_m",
    "hoist_position_m",
    "hoist_speed_m_s",
    "rope_force_n",
    "heel_rad",
    "heel_rate_rad_s",
    "scan_y_m",
    "scan_z_m",
    "scan_time_s",
    "observe_only",
    "sequence",
)


def node(group: str, name: str) -> NodeSpec:
    """The `NodeSpec` of ``group.name``.

    Raises
    ------
    KeyError
        If the layout has no such node.
    """
    return _BY_ID[f"{group}.{name}"]


def readme_table() -> str:
    """The node layout as a Markdown table (the README's section is generated from it)."""
    lines = [
        "| NodeId (`ns=<idx>;s=...`) | type | unit | access | meaning |",
        "|---|---|---|---|---|",
    ]
    for n in NODES:
        access = "PLC writes" if n.writable else "read"
        kind = f"{n.data_type}[≤{n.max_length}]" if n.is_array else n.data_type
        lines.append(f"| `{n.node_id}` | {kind} | {n.unit or '-'} | {access} | {n.description} |")
    return "\n".join(lines)
