"""Fixtures for the gateway tests: a short paper scenario, a switchable controller, servers.

Every server binds 127.0.0.1 on a free port (port 0) and runs in a background thread
(`GatewayThread`); every loop in these tests is bounded by a count and a deadline.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Awaitable, Callable, Coroutine
from typing import Any

import pytest

pytest.importorskip("asyncua")

from controller.interface import Command, Measurement, Phase, Status  # noqa: E402
from gateway.plc import PlcClient  # noqa: E402
from gateway.server import GatewayConfig, GatewayThread  # noqa: E402
from sim.baselines import ReactiveBaseline  # noqa: E402
from sim.scenario import Scenario, load_scenario  # noqa: E402

#: Generous deadline for any single asyncio test body, s (a loaded 2-core machine).
BODY_TIMEOUT_S = 120.0


def run_async(coro: Coroutine[Any, Any, Any]) -> Any:
    """Run a test body on a fresh event loop with a deadline."""

    async def bounded() -> Any:
        return await asyncio.wait_for(coro, BODY_TIMEOUT_S)

    return asyncio.run(bounded())


@pytest.fixture(scope="session")
def paper_short() -> Scenario:
    """The bundled paper scenario, 25 s (the reactive baseline lands at ~17 s)."""
    sc = load_scenario("paper")
    return sc.replace(sim=dataclasses.replace(sc.sim, duration_s=25.0))


class SwitchableController:
    """A reactive baseline whose `step` can be made to misbehave (``mode``); records inputs."""

    def __init__(self, inner: ReactiveBaseline) -> None:
        self.inner = inner
        self.mode = "ok"
        self.fixed_u_m_s = 0.0
        self.fixed_command: Command | None = None
        self.received: list[Measurement] = []

    def reset(self) -> None:
        self.inner.reset()
        self.received.clear()

    def step(self, measurement: Measurement) -> Any:
        self.received.append(measurement)
        if self.mode == "raise":
            raise RuntimeError("boom: injected controller failure")
        if self.mode == "nan":
            return Command(math.nan, Phase.APPROACH, Status.OK)
        if self.mode == "garbage":
            return "not a command"
        if self.mode == "too_fast":
            return Command(-5.0, Phase.APPROACH, Status.OK)
        if self.mode == "hold":  # ignores the time stamp: keeps lowering at a fixed speed
            return Command(self.fixed_u_m_s, Phase.APPROACH, Status.OK)
        if self.mode == "fixed":
            return self.fixed_command
        return self.inner.step(measurement)


def plc_session(
    gw: GatewayThread, ctrl: SwitchableController, body: Callable[[PlcClient], Awaitable[None]]
) -> None:
    """Run ``body(plc)`` on a PLC session with the gateway's controller reset and nominal."""

    async def main() -> None:
        async with PlcClient(gw.endpoint) as plc:
            ctrl.mode = "ok"
            await plc.reset()
            await body(plc)

    run_async(main())


def gateway_config(scenario: Scenario, **changes: Any) -> GatewayConfig:
    base: dict[str, Any] = {
        "endpoint": "opc.tcp://127.0.0.1:0",
        "controller_name": "reactive",
        "scenario_name": scenario.name,
        "watchdog_timeout_s": 60.0,
        "watchdog_period_s": 0.02,
        "history_size": 10_000,
    }
    base.update(changes)
    return GatewayConfig.from_task(scenario.task(), **base)


@pytest.fixture(scope="session")
def helpers() -> Any:
    """``helpers.run_async``, ``.SwitchableController``, ``.gateway_config``, ``.plc_session``."""

    class Helpers:
        pass

    h = Helpers()
    h.run_async = run_async  # type: ignore[attr-defined]
    h.SwitchableController = SwitchableController  # type: ignore[attr-defined]
    h.gateway_config = gateway_config  # type: ignore[attr-defined]
    h.plc_session = plc_session  # type: ignore[attr-defined]
    return h


@pytest.fixture(scope="module")
def switchable_gateway(paper_short: Scenario) -> Any:
    """One gateway for a module's tests (watchdog 60 s: it never trips here)."""
    ctrl = SwitchableController(ReactiveBaseline(paper_short.task()))
    with GatewayThread(ctrl, gateway_config(paper_short)) as gw:
        yield gw, ctrl
