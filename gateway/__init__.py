"""PLC gateway prototype: an OPC UA server exposing a hoist controller, and a simulated PLC.

Needs the optional dependency ``asyncua`` (extra ``opcua``) for the server, the PLC client and
the ship-state server (`gateway.ship_state_server`: the ship state the cranes share);
`gateway.nodes` (the layout) and `gateway.cli.add_serve_parser` import without it, so the
names below load on first use. See gateway/README.md for the node layout and the handshake.
Import direction: ``gateway -> sim -> controller -> ship_model``.
"""

from __future__ import annotations

from gateway.nodes import DEFAULT_ENDPOINT, LAYOUT_VERSION, NAMESPACE_URI, NODES, NodeSpec
from ship_model._lazy import lazy_exports as _lazy_exports

__all__ = [
    "DEFAULT_ENDPOINT",
    "LAYOUT_VERSION",
    "NAMESPACE_URI",
    "NODES",
    "CommandRecord",
    "Exchange",
    "GatewayConfig",
    "GatewayRun",
    "GatewayServer",
    "GatewayStats",
    "GatewayThread",
    "NodeSpec",
    "PlcClient",
    "PlcTiming",
    "RemoteController",
    "RemoteShipState",
    "ShipStateServer",
    "ShipStateThread",
    "check_endpoint",
    "simulate_landing",
]

#: Names that need asyncua -> the module that defines them (imported on first access).
_LAZY = {
    "CommandRecord": "gateway.server",
    "GatewayConfig": "gateway.server",
    "GatewayServer": "gateway.server",
    "GatewayStats": "gateway.server",
    "GatewayThread": "gateway.server",
    "check_endpoint": "gateway.server",
    "Exchange": "gateway.plc",
    "GatewayRun": "gateway.plc",
    "PlcClient": "gateway.plc",
    "PlcTiming": "gateway.plc",
    "RemoteController": "gateway.plc",
    "simulate_landing": "gateway.plc",
    "RemoteShipState": "gateway.ship_state_server",
    "ShipStateServer": "gateway.ship_state_server",
    "ShipStateThread": "gateway.ship_state_server",
}

__getattr__, __dir__ = _lazy_exports(__name__, _LAZY, globals(), __all__)
