"""The write handler fuzzed through a real asyncua client: a seeded loop of 12,000 write items.

Wrong types, NaN and inf, Bad status codes, out-of-order, repeated and wrapping sequence numbers,
measurements split across Write requests, and two clients writing at once. Oracles:

* nothing escapes: every Write request gets a response, ``internal_errors`` stays 0 and the
  gateway answers a clean cycle afterwards with status OK;
* every command written (the gateway's history, 20,000 deep) is finite, within the speed
  limit, and within ``max_accel_m_s2 * control_period_s`` of the one before;
* the diagnostics count what was refused: for one client, a mirror of the handshake rules
  (fields written since the last step; a sequence equal to the last is a duplicate; a step with
  a required field missing or malformed, or an optional one malformed, is a bad input; a
  sequence with a Bad status code is a bad input) gives ``steps``, ``duplicate_sequences`` and
  ``bad_inputs`` exactly; for two clients at once (the interleaving unknown) their sum over
  accepted sequence writes.

About 2,600 Write requests; ~15 s on a loaded 2-core machine.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import random
from typing import Any

import pytest

pytest.importorskip("asyncua")

from asyncua import ua  # noqa: E402

from controller.interface import Command, Measurement, Phase, Status  # noqa: E402
from gateway import nodes as N  # noqa: E402
from gateway.plc import PlcClient  # noqa: E402
from gateway.server import GatewayThread  # noqa: E402
from sim.baselines import ReactiveBaseline  # noqa: E402

#: The fields fuzzed: the laser, encoder, load cell and inclinometer (the deck scan's nodes,
#: optional and unwritten here: tests/gateway/test_server.py).
FIELDS = [
    n
    for n in N.MEASUREMENT_WRITE_ORDER
    if n not in ("sequence", "observe_only") and not n.startswith("scan_")
]
REQUIRED = {"time_s", "gap_m", "hoist_position_m", "hoist_speed_m_s"}
SINGLE_ITEMS = 8_000
DUAL_ITEMS_EACH = 2_000
_U32 = 0xFFFFFFFF
_SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0]
_WRONG = [
    lambda r: ua.Variant(float(r.uniform(-10, 10)), ua.VariantType.Float),
    lambda r: ua.Variant(int(r.integers(-100, 100)), ua.VariantType.Int32),
    lambda r: ua.Variant(int(r.integers(0, 100)), ua.VariantType.UInt32),
    lambda r: ua.Variant("12.5", ua.VariantType.String),
    lambda r: ua.Variant(bool(r.integers(0, 2)), ua.VariantType.Boolean),
    lambda r: ua.Variant(int(r.integers(-(2**40), 2**40)), ua.VariantType.Int64),
]
_UINT32 = 2  # the index of the UInt32 writer in _WRONG


@dataclasses.dataclass
class Item:
    """One write item: node name, what was sent, and what the server will see if it accepts."""

    name: str
    value: Any
    good_value: bool  # a Double with a Good status (field) / a UInt32 with a Good status (seq)
    seq: int | None = None


def _double(rng: Any, name: str, k: int) -> float:
    base = {
        "time_s": 0.05 * k,
        "gap_m": 14.0 - 0.01 * (k % 1000),
        "hoist_position_m": 20.0,
        "hoist_speed_m_s": float(rng.normal(0.0, 0.3)),
        "rope_force_n": 353_000.0,
        "heel_rad": float(rng.normal(0.0, 0.02)),
        "heel_rate_rad_s": float(rng.normal(0.0, 0.01)),
    }[name]
    if rng.random() < 0.1:
        return float(rng.choice(_SPECIAL))
    if name == "time_s" and rng.random() < 0.1:
        return 0.05 * (k - int(rng.integers(0, 20)))  # repeated or going back
    return base


def _field_item(rng: Any, name: str, k: int) -> Item:
    u = rng.random()
    if u < 0.06:
        return Item(name, _WRONG[int(rng.integers(0, len(_WRONG)))](rng), False)
    if u < 0.09:
        dv = ua.DataValue(
            ua.Variant(_double(rng, name, k), ua.VariantType.Double),
            StatusCode=ua.StatusCode(ua.StatusCodes.BadSensorFailure),
        )
        return Item(name, dv, False)
    return Item(name, _double(rng, name, k), True)


class Writer:
    """A seeded generator of Write requests for one client; its own sequence counter."""

    def __init__(self, seed: int, seq0: int) -> None:
        import numpy as np

        self.rng = np.random.default_rng(seed)
        self.py = random.Random(seed)
        self.seq = seq0
        self.k = 0

    def _seq_item(self) -> Item:
        r = self.rng.random()
        if r < 0.05:  # a wrong type (UInt32 is the right one for the sequence)
            wrong = [w for i, w in enumerate(_WRONG) if i != _UINT32]
            return Item("sequence", wrong[int(self.rng.integers(0, len(wrong)))](self.rng), False)
        if r < 0.08:
            dv = ua.DataValue(
                ua.Variant(self.seq + 1, ua.VariantType.UInt32),
                StatusCode=ua.StatusCode(ua.StatusCodes.BadCommunicationError),
            )
            return Item("sequence", dv, False)
        if r < 0.18:
            s = self.seq  # a retry: the same sequence again
        elif r < 0.25:
            s = (self.seq - int(self.rng.integers(1, 50))) & _U32  # out of order
        elif r < 0.27:
            s = _U32 if self.rng.random() < 0.5 else 0  # wrap
        else:
            s = (self.seq + 1) & _U32
        self.seq = s
        return Item("sequence", ua.Variant(s, ua.VariantType.UInt32), True, seq=s)

    def request(self) -> list[Item]:
        """One Write request's items."""
        self.k += 1
        k, rng = self.k, self.rng
        r = rng.random()
        if r < 0.45:  # a whole cycle, fields possibly damaged
            return [*(_field_item(rng, n, k) for n in FIELDS), self._seq_item()]
        if r < 0.65:  # split: some fields now, in any order; the sequence in a later request
            names = self.py.sample(FIELDS, int(rng.integers(1, len(FIELDS) + 1)))
            return [_field_item(rng, n, k) for n in names]
        if r < 0.85:  # the sequence alone (after a split, or a bare retry)
            return [self._seq_item()]
        # garbage: any nodes, any order, repeated names, sequence anywhere
        names = [self.py.choice([*FIELDS, "sequence"]) for _ in range(int(rng.integers(1, 12)))]
        return [self._seq_item() if n == "sequence" else _field_item(rng, n, k) for n in names]


class Mirror:
    """The handshake's counting rules, replayed on the items the server accepted (one client)."""

    def __init__(self, last_seq: int | None) -> None:
        self.last_seq = last_seq
        self.fresh: dict[str, bool] = {}  # field -> its last accepted write was a good Double
        self.steps = self.duplicates = self.bad_inputs = 0
        self.stepped: list[int] = []

    def apply(self, item: Item) -> None:
        if item.name != "sequence":
            self.fresh[item.name] = item.good_value
            return
        fresh, self.fresh = self.fresh, {}
        if not item.good_value:
            self.bad_inputs += 1
            return
        if item.seq == self.last_seq:
            self.duplicates += 1
            return
        self.last_seq = item.seq
        self.steps += 1
        self.stepped.append(int(item.seq or 0))
        bad = any(fresh.get(n) is not True for n in REQUIRED)
        bad |= any(ok is False for n, ok in fresh.items() if n not in REQUIRED)
        self.bad_inputs += int(bad)


async def _send(plc: PlcClient, items: list[Item]) -> list[ua.StatusCode]:
    codes = await plc.write_values([(it.name, it.value) for it in items])
    assert len(codes) == len(items)
    for it, code in zip(items, codes, strict=True):
        if not code.is_good():
            # Only a wrong type is refused by the stack; everything else reaches the handler.
            assert code.value == ua.StatusCodes.BadTypeMismatch, (it, code)
            assert isinstance(it.value, ua.Variant) and it.value.VariantType != (
                ua.VariantType.UInt32 if it.name == "sequence" else ua.VariantType.Double
            )
    return codes


def _accepted(items: list[Item], codes: list[ua.StatusCode]) -> list[Item]:
    return [it for it, c in zip(items, codes, strict=True) if c.is_good()]


class FuzzController:
    """The reactive baseline, except that a seeded 20 % of its steps raise, return NaN, return
    garbage or ask for 5 m/s; counts what it injected."""

    def __init__(self, inner: ReactiveBaseline, seed: int) -> None:
        self.inner = inner
        self.rng = random.Random(seed)
        self.errors = 0  # steps that must become internal errors
        self.too_fast = 0  # steps that must be clipped

    def reset(self) -> None:
        self.inner.reset()

    def step(self, m: Measurement) -> Any:
        r = self.rng.random()
        if r < 0.05:
            self.errors += 1
            raise RuntimeError("injected")
        if r < 0.10:
            self.errors += 1
            return Command(math.nan, Phase.APPROACH, Status.OK)
        if r < 0.15:
            self.errors += 1
            return "garbage"
        if r < 0.20:
            self.too_fast += 1
            return Command(self.rng.choice([-5.0, 5.0]), Phase.APPROACH, Status.OK)
        return self.inner.step(m)


@pytest.fixture(scope="module")
def fuzz_gateway(paper_short: Any, helpers: Any) -> Any:
    ctrl = FuzzController(ReactiveBaseline(paper_short.task()), seed=7)
    cfg = helpers.gateway_config(paper_short, watchdog_timeout_s=3600.0, history_size=20_000)
    with GatewayThread(ctrl, cfg) as gw:
        yield gw, ctrl


def _check_commands(gw: Any, records: Any) -> None:
    """Finite, within the speed limit, and one limiter step from the previous command (no
    Reset among ``records``: it restarts the limiter from the measured speed)."""
    cfg = gw.server.config
    dv = cfg.max_accel_m_s2 * cfg.control_period_s
    us = [r.command.hoist_speed_ref_m_s for r in records]
    assert len(us) > 500
    assert all(math.isfinite(u) and abs(u) <= cfg.max_speed_m_s for u in us)
    assert max(abs(b - a) for a, b in zip(us, us[1:], strict=False)) <= dv * (1 + 1e-9)


def test_fuzzed_writes_from_one_client(fuzz_gateway: Any, helpers: Any) -> None:
    gw, ctrl = fuzz_gateway
    errors0, fast0 = ctrl.errors, ctrl.too_fast

    async def body() -> Mirror:
        async with PlcClient(gw.endpoint) as plc:
            s0 = gw.server.stats
            mirror = Mirror(s0.last_sequence)
            writer = Writer(seed=20, seq0=(s0.last_sequence or 0))
            n_items = 0
            while n_items < SINGLE_ITEMS:
                items = writer.request()
                codes = await _send(plc, items)
                for it in _accepted(items, codes):
                    mirror.apply(it)
                n_items += len(items)
            s1 = gw.server.stats
            assert s1.steps - s0.steps == mirror.steps
            assert s1.duplicate_sequences - s0.duplicate_sequences == mirror.duplicates
            assert s1.bad_inputs - s0.bad_inputs == mirror.bad_inputs
            # Every injected controller failure was caught, none more; every 5 m/s clipped.
            assert s1.internal_errors - s0.internal_errors == ctrl.errors - errors0 > 50
            assert s1.limited_commands - s0.limited_commands >= ctrl.too_fast - fast0 > 20
            assert mirror.steps > 500 and mirror.duplicates > 50 and mirror.bad_inputs > 300
            got, cmd, _ = await plc.read_command()
            assert got == mirror.stepped[-1]
            assert math.isfinite(cmd.hoist_speed_ref_m_s)
            diag = await plc.read_group(N.DIAGNOSTICS)
            assert diag["bad_inputs"] == s1.bad_inputs & _U32
            assert diag["duplicate_sequences"] == s1.duplicate_sequences & _U32
            _check_commands(gw, gw.server.history[n0:])
            # Still a working gateway.
            ctrl.rng.seed(0)  # the next draw (0.84) lets the baseline step
            await plc.reset()
            ex = await plc.exchange(Measurement(1e6, 14.0, 20.0, 0.0, 353_000.0))
            assert ex.command.status in (Status.OK, Status.COMMAND_LIMITED)
            return mirror

    n0 = len(gw.server.history)
    helpers.run_async(body())


def test_fuzzed_writes_from_two_clients_at_once(fuzz_gateway: Any, helpers: Any) -> None:
    gw, ctrl = fuzz_gateway
    errors0 = ctrl.errors

    async def one(seed: int, seq0: int) -> tuple[int, int]:
        good_seq = bad_seq = 0
        async with PlcClient(gw.endpoint) as plc:
            writer = Writer(seed=seed, seq0=seq0)
            n_items = 0
            while n_items < DUAL_ITEMS_EACH:
                items = writer.request()
                codes = await _send(plc, items)
                for it in _accepted(items, codes):
                    if it.name == "sequence":
                        good_seq += int(it.good_value)
                        bad_seq += int(not it.good_value)
                n_items += len(items)
                await asyncio.sleep(0)
        return good_seq, bad_seq

    async def body() -> None:
        s0 = gw.server.stats
        (g1, b1), (g2, b2) = await asyncio.gather(one(31, 10_000), one(32, 900_000))
        s1 = gw.server.stats
        steps = s1.steps - s0.steps
        dups = s1.duplicate_sequences - s0.duplicate_sequences
        assert steps + dups == g1 + g2
        assert s1.bad_inputs - s0.bad_inputs >= b1 + b2
        assert s1.internal_errors - s0.internal_errors == ctrl.errors - errors0
        assert steps > 300

    n0 = len(gw.server.history)
    helpers.run_async(body())
    _check_commands(gw, gw.server.history[n0:])
