"""PLC gateway prototype: an OPC UA server exposing a hoist controller, and a simulated PLC.

Needs the optional dependency ``asyncua`` (extra ``opcua``). See gateway/README.md for the node
layout and the handshake. Import direction: ``gateway -> sim -> controller -> ship_model``.
"""

from gateway.nodes import LAYOUT_VERSION, NAMESPACE_URI, NODES, NodeSpec
from gateway.plc import (
    Exchange,
    GatewayRun,
    PlcClient,
    PlcTiming,
    RemoteController,
    simulate_landing,
)
from gateway.server import (
    DEFAULT_ENDPOINT,
    CommandRecord,
    GatewayConfig,
    GatewayServer,
    GatewayStats,
    GatewayThread,
    check_endpoint,
)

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
    "check_endpoint",
    "simulate_landing",
]
