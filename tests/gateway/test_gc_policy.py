"""The gateway's garbage-collector policy (`GatewayConfig.gc_policy`, `gateway.gc_policy`):
validation, the cyclic GC off during a landing's steps and back on at its end (release, reset,
a step that raised, the watchdog, the server stopping), and the process's GC as found after stop.

The controller below records ``gc.isenabled()`` inside each step, so the state is observed where
the policy matters, through a real OPC UA client."""

from __future__ import annotations

import asyncio
import gc
import math
import time
from collections.abc import Iterator
from typing import Any

import pytest

pytest.importorskip("asyncua")

from controller.interface import Command, Measurement, Phase, Status  # noqa: E402
from gateway import nodes as N  # noqa: E402
from gateway.plc import PlcClient  # noqa: E402
from gateway.server import GatewayConfig, GatewayThread  # noqa: E402
from ship_model.errors import ConfigError  # noqa: E402

#: Reference cycles the probe makes in each step of a landing (collected at its end).
CYCLES_PER_STEP = 50


class GcProbe:
    """A controller that holds the hoist, records whether the cyclic GC was on in each step
    and makes `CYCLES_PER_STEP` reference cycles; ``phase`` is the phase it reports,
    ``raise_next`` makes the next step raise."""

    def __init__(self) -> None:
        self.phase = Phase.APPROACH
        self.raise_next = False
        self.gc_enabled: list[bool] = []

    def reset(self) -> None:
        self.phase = Phase.APPROACH

    def step(self, measurement: Measurement) -> Command:
        self.gc_enabled.append(gc.isenabled())
        for _ in range(CYCLES_PER_STEP):
            loop: list[Any] = []
            loop.append(loop)
        if self.raise_next:
            self.raise_next = False
            raise RuntimeError("boom: injected controller failure")
        return Command(0.0, self.phase, Status.OK)


def _meas(k: int) -> Measurement:
    return Measurement(0.05 * k, 14.0, 20.0, 0.0, math.nan)


@pytest.fixture
def gc_as_found() -> Iterator[None]:
    """Every test starts and ends with the GC enabled and nothing frozen (checked at the end:
    the servers must have restored it)."""
    gc.enable()
    assert gc.get_freeze_count() == 0
    yield
    enabled, frozen = gc.isenabled(), gc.get_freeze_count()
    gc.enable()
    gc.unfreeze()
    assert enabled and frozen == 0, "a gateway left the process's GC changed"


def _gateway(paper_short: Any, helpers: Any, probe: GcProbe, **changes: Any) -> GatewayThread:
    return GatewayThread(probe, helpers.gateway_config(paper_short, **changes))


# ---------------------------------------------------------------------------- configuration


@pytest.mark.parametrize("value", ["off", "", "Landing", None, 1])
def test_bad_gc_policy_names_the_field_and_the_values(value: Any) -> None:
    with pytest.raises(ConfigError, match=r"gateway\.gc_policy: .*allowed: python, landing"):
        GatewayConfig(gc_policy=value)


def test_gc_policy_default_is_landing() -> None:
    assert GatewayConfig().gc_policy == "landing"


# ---------------------------------------------------------------------------- landing


@pytest.fixture(scope="class")
def landing_gateway(paper_short: Any, helpers: Any) -> Iterator[tuple[GatewayThread, GcProbe]]:
    """One "landing" gateway for the class's tests (each starts with a Reset()); the GC as
    found (enabled, nothing frozen) after its stop."""
    gc.enable()
    assert gc.get_freeze_count() == 0
    probe = GcProbe()
    with _gateway(paper_short, helpers, probe) as gw:
        assert gc.isenabled() and gc.get_freeze_count() > 0  # collected and frozen at start
        yield gw, probe
    assert gc.isenabled() and gc.get_freeze_count() == 0


class TestLandingPolicy:
    def test_the_gc_is_off_from_the_first_step_to_release(
        self, landing_gateway: Any, helpers: Any
    ) -> None:
        gw, probe = landing_gateway
        probe.gc_enabled.clear()

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                assert plc.config["gc_policy"] == "landing"
                await plc.reset()
                assert gc.isenabled()  # armed, not yet landing
                for k in range(1, 6):
                    await plc.exchange(_meas(k))
                assert probe.gc_enabled == [False] * 5
                assert not gc.isenabled()  # between the steps of a landing as well
                probe.phase = Phase.RELEASED
                await plc.exchange(_meas(6))
                assert gc.isenabled()  # the landing's end: collected, the GC on again
                diag = await plc.read_group(N.DIAGNOSTICS)
                # the probe's cycles of the six steps, none collected before the end
                assert diag["gc_unreachable"] >= 6 * CYCLES_PER_STEP
                # After the release, the GC stays on until the next Reset().
                await plc.exchange(_meas(7))
                assert probe.gc_enabled[-1] is True and gc.isenabled()

        helpers.run_async(body())

    def test_a_reset_ends_a_landing_and_arms_the_next(
        self, landing_gateway: Any, helpers: Any
    ) -> None:
        gw, probe = landing_gateway
        probe.gc_enabled.clear()

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                await plc.reset()
                await plc.exchange(_meas(1))
                assert not gc.isenabled()
                await plc.reset()  # during the landing
                assert gc.isenabled()
                await plc.exchange(_meas(2))
                assert probe.gc_enabled == [False, False]
                await plc.reset()

        helpers.run_async(body())

    def test_observe_only_ticks_do_not_start_a_landing(
        self, landing_gateway: Any, helpers: Any
    ) -> None:
        gw, probe = landing_gateway
        probe.gc_enabled.clear()

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                await plc.reset()
                for k in range(1, 4):
                    await plc.exchange(_meas(k), observe_only=True)
                    assert gc.isenabled()
                await plc.exchange(_meas(4))  # the descent's first step
                assert probe.gc_enabled == [False]
                await plc.reset()

        helpers.run_async(body())

    def test_a_step_that_raises_ends_the_landing(self, landing_gateway: Any, helpers: Any) -> None:
        gw, probe = landing_gateway
        probe.gc_enabled.clear()

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                await plc.reset()
                await plc.exchange(_meas(1))
                assert not gc.isenabled()
                probe.raise_next = True
                ex = await plc.exchange(_meas(2))
                assert ex.command.fallback  # the gateway's safe command
                assert gc.isenabled()
                await plc.exchange(_meas(3))  # not re-disabled before a Reset()
                assert probe.gc_enabled == [False, False, True]

        helpers.run_async(body())


# ---------------------------------------------------------------------------- start and stop


def test_the_watchdog_trip_ends_the_landing(
    paper_short: Any, helpers: Any, gc_as_found: None
) -> None:
    probe = GcProbe()
    with _gateway(paper_short, helpers, probe, watchdog_timeout_s=0.2) as gw:

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                await plc.reset()
                await plc.exchange(_meas(1))
                assert not gc.isenabled()
                deadline = time.monotonic() + 30.0
                while not gc.isenabled():  # the PLC stalls
                    assert time.monotonic() < deadline, "the watchdog did not end the landing"
                    await asyncio.sleep(0.02)
                assert gw.server.stats.watchdog_tripped

        helpers.run_async(body())


def test_a_gc_found_disabled_stays_disabled(
    paper_short: Any, helpers: Any, gc_as_found: None
) -> None:
    gc.disable()
    probe = GcProbe()
    try:
        with _gateway(paper_short, helpers, probe) as gw:

            async def body() -> None:
                async with PlcClient(gw.endpoint) as plc:
                    await plc.reset()
                    probe.phase = Phase.RELEASED
                    await plc.exchange(_meas(1))
                    # the landing's collection ran, and the GC is left as found
                    diag = await plc.read_group(N.DIAGNOSTICS)
                    assert diag["gc_unreachable"] >= CYCLES_PER_STEP
                    assert not gc.isenabled()

            helpers.run_async(body())
        assert not gc.isenabled() and gc.get_freeze_count() == 0
    finally:
        gc.enable()


def test_two_gateways_share_the_process_gc(
    paper_short: Any, helpers: Any, gc_as_found: None
) -> None:
    """The GC is one per process: off while either gateway's landing runs, as found once the
    last one stops, whatever the order."""
    a, b = GcProbe(), GcProbe()
    with _gateway(paper_short, helpers, a) as gw_a:

        async def land(gw: GatewayThread, probe: GcProbe, phase: Phase) -> None:
            async with PlcClient(gw.endpoint) as plc:
                await plc.reset()
                probe.phase = phase
                await plc.exchange(_meas(1))

        helpers.run_async(land(gw_a, a, Phase.APPROACH))  # a's landing runs ...
        with _gateway(paper_short, helpers, b) as gw_b:  # ... when b starts
            helpers.run_async(land(gw_b, b, Phase.APPROACH))
            helpers.run_async(land(gw_a, a, Phase.RELEASED))  # a's ends, b's still runs
            assert a.gc_enabled == [False, False] and not gc.isenabled()
        assert gc.isenabled()  # b's stop ended its landing
        assert gc.get_freeze_count() > 0  # a still runs
        helpers.run_async(land(gw_a, a, Phase.APPROACH))
        assert not gc.isenabled()
    # a stopped during its landing: the GC as found
    assert gc.isenabled() and gc.get_freeze_count() == 0


# ---------------------------------------------------------------------------- python


def test_python_policy_leaves_the_gc_alone(
    paper_short: Any, helpers: Any, gc_as_found: None
) -> None:
    probe = GcProbe()
    with _gateway(paper_short, helpers, probe, gc_policy="python") as gw:
        assert gc.get_freeze_count() == 0

        async def body() -> None:
            async with PlcClient(gw.endpoint) as plc:
                assert plc.config["gc_policy"] == "python"
                await plc.reset()
                for k in range(1, 4):
                    await plc.exchange(_meas(k))
                probe.phase = Phase.RELEASED
                await plc.exchange(_meas(4))
                assert (await plc.read_group(N.DIAGNOSTICS))["gc_unreachable"] == 0

        helpers.run_async(body())
        assert probe.gc_enabled == [True] * 4
        assert gc.get_freeze_count() == 0
