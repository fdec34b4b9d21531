"""The ship state over OPC UA (`gateway.ship_state_server`): cranes in separate processes share
one `ShipStateService`; what a crane reads is bit-identical to the service fed the same calls
in process; bad input is refused with a status and never crashes the server.

Processes: the server (``python -m gateway.ship_state_server``), crane A (a child Python
announcing, completing and withdrawing) and crane B (this test process, reading).
"""

from __future__ import annotations

import json
import math
import select
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("asyncua")

from asyncua import ua  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from controller.identification import ConsistencyAlarm, IdentifiedShip  # noqa: E402
from controller.ship_state import ShipStateService  # noqa: E402
from gateway.security import ClientSecurity, SecurityConfig, add_user, make_certificate  # noqa: E402
from gateway.ship_state_server import (  # noqa: E402
    METHODS,
    RemoteShipState,
    ShipStateServer,
    ShipStateThread,
    readme_table,
)
from ship_model.constants import G_M_S2  # noqa: E402
from ship_model.errors import ConfigError, GantryMpcError  # noqa: E402
from ship_model.ship import load_ship  # noqa: E402

B354 = load_ship("b354")
S = ua.StatusCodes

#: Crane A's calls, in order: (method, keyword arguments).
CRANE_A_CALLS: list[tuple[str, dict[str, Any]]] = [
    ("announce", dict(crane="A", start_s=12.0, duration_s=3.5, mass_kg=36e3, x_m=70.0,
                      y_m=8.8, z_m=14.2)),
    ("announce", dict(crane="A", start_s=13.25, duration_s=0.0, mass_kg=21.7e3, x_m=48.3,
                      y_m=-6.1, z_m=12.9, kind="discharge")),
    ("announce", dict(crane="C", start_s=14.1, duration_s=2.2, mass_kg=30.5e3, x_m=90.0,
                      y_m=-8.8, z_m=16.8)),
    ("announce", dict(crane="B", start_s=15.0, duration_s=3.0, mass_kg=25e3, x_m=60.0,
                      y_m=4.4, z_m=14.2)),
    ("announce", dict(crane="A", start_s=40.0, duration_s=4.0, mass_kg=28e3, x_m=30.0,
                      y_m=2.2, z_m=15.5)),
    ("complete", dict(transfer_id=0, start_s=12.4, duration_s=3.1)),
]  # fmt: skip

_CRANE_A = """
import json, sys
from gateway.ship_state_server import RemoteShipState
calls = json.loads(sys.argv[2])
with RemoteShipState(sys.argv[1]) as ss:
    out = []
    for method, kw in calls:
        if method == "complete":
            ss.complete(kw.pop("transfer_id"), **kw)
            out.append(None)
        elif method == "withdraw":
            ss.withdraw(kw["transfer_id"])
            out.append(None)
        else:
            out.append(ss.announce(**kw))
print(json.dumps(out), flush=True)
"""


def _in_process(calls: list[tuple[str, dict[str, Any]]], service: ShipStateService) -> None:
    for method, kw in calls:
        kw = dict(kw)
        if method == "complete":
            service.complete(kw.pop("transfer_id"), **kw)
        elif method == "withdraw":
            service.withdraw(kw["transfer_id"])
        else:
            service.announce(**kw)


def _crane_a(endpoint: str, calls: list[tuple[str, dict[str, Any]]]) -> list[Any]:
    out = subprocess.run(
        [sys.executable, "-c", _CRANE_A, endpoint, json.dumps(calls)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def server_process() -> Iterator[str]:
    """A ship-state server for B-354 in its own process; its endpoint."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway.ship_state_server", "--endpoint",
         "opc.tcp://127.0.0.1:0", "--ship", "b354", "--run-for", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        line = proc.stdout.readline() if ready else ""
        assert "listening on" in line, (line, proc.poll())
        yield line.rsplit(" ", 1)[-1].strip()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def _same_bits(a: Any, b: Any) -> bool:
    return a.time_s.tobytes() == b.time_s.tobytes() and a.moment_n_m.tobytes() == (
        b.moment_n_m.tobytes()
    )


def test_two_cranes_in_separate_processes_share_one_ship_state(server_process: str) -> None:
    """Crane A announces (another process), crane B's schedules equal those of a service fed
    the same calls in process, bit for bit; A's withdrawal reaches B."""
    ids = _crane_a(server_process, CRANE_A_CALLS)
    assert ids == [0, 1, 2, 3, 4, None]
    oracle = ShipStateService.for_ship(B354)
    _in_process(CRANE_A_CALLS, oracle)
    windows = [(0.0, 60.0, "B", 0.0), (13.0, 16.0, "B", 13.0), (0.0, 60.0, None, 2.5),
               (14.5, 41.0, "A", -1.0)]  # fmt: skip
    with RemoteShipState(server_process) as b:
        assert b.config["ship"] == "B-354" and b.config["breadth_m"] == B354.breadth_m
        for lo, hi, excl, off in windows:
            got = b.moment_schedule(lo, hi, exclude_crane=excl, time_offset_s=off)
            want = oracle.moment_schedule(lo, hi, exclude_crane=excl, time_offset_s=off)
            assert _same_bits(got, want), (lo, hi, excl)
        assert not b.moment_schedule(0.0, 60.0, exclude_crane="B").is_zero
        assert b.moment_n_m(15.0, exclude_crane="B") == oracle.moment_n_m(15.0, exclude_crane="B")
        assert b.transfers() == oracle.transfers()
        rev = b.revision
        m30 = b.moment_n_m(30.0, exclude_crane="B")
        withdraw = [("withdraw", dict(transfer_id=2))]
        _crane_a(server_process, withdraw)
        _in_process(withdraw, oracle)
        assert b.revision == rev + 1
        assert [tr.id for tr in b.transfers()] == [0, 1, 3, 4]
        got = b.moment_schedule(0.0, 60.0, exclude_crane="B")
        assert _same_bits(got, oracle.moment_schedule(0.0, 60.0, exclude_crane="B"))
        # crane C's transfer (done by 30 s) left: its whole moment -m*g*y with it
        c_moment = -30.5e3 * G_M_S2 * -8.8
        assert math.isclose(m30 - b.moment_n_m(30.0, exclude_crane="B"), c_moment, rel_tol=1e-12)


def test_refused_calls_name_the_argument_and_change_nothing(server_process: str) -> None:
    """Each malformed call over the wire gets its status (and the argument's), the schedule's
    revision does not move, and the server answers the next call."""
    d = lambda v: ua.Variant(v, ua.VariantType.Double)  # noqa: E731
    s = lambda v: ua.Variant(v, ua.VariantType.String)  # noqa: E731
    u = lambda v: ua.Variant(v, ua.VariantType.UInt32)  # noqa: E731
    sa = lambda v: ua.Variant(v, ua.VariantType.String, is_array=True)  # noqa: E731
    da = lambda v: ua.Variant(v, ua.VariantType.Double, is_array=True)  # noqa: E731
    good = [s("A"), d(5.0), d(2.0), d(30e3), d(70.0), d(5.5), d(14.0), s("load")]
    cases = [
        ("Announce", good[:7], S.BadArgumentsMissing, None),
        ("Announce", [*good, d(1.0)], S.BadTooManyArguments, None),
        ("Announce", [good[0], ua.Variant(5.0, ua.VariantType.Float), *good[2:]],
         S.BadTypeMismatch, 1),
        ("Announce", [*good[:3], ua.Variant([1.0, 2.0], ua.VariantType.Double), *good[4:]],
         S.BadTypeMismatch, 3),
        ("Announce", [*good[:3], d(360e3), *good[4:]], S.BadOutOfRange, 3),
        ("Announce", [good[0], d(math.nan), *good[2:]], S.BadOutOfRange, 1),
        ("Announce", [*good[:5], d(11.5), *good[6:]], S.BadOutOfRange, 5),  # off the breadth
        ("Announce", [*good[:7], s("drop")], S.BadInvalidArgument, 7),
        ("Announce", [s(""), *good[1:]], S.BadInvalidArgument, 0),
        ("Withdraw", [u(9999)], S.BadNotFound, None),
        ("Withdraw", [ua.Variant(0, ua.VariantType.Int64)], S.BadTypeMismatch, 0),
        ("Withdraw", [u(0)], S.BadInvalidState, None),  # completed by crane A
        ("Complete", [u(1), d(-math.inf), d(1.0)], S.BadOutOfRange, 1),
        ("PublishIdentification",
         [s("A"), d(1.0), sa(["gm_m"]), da([])],
         S.BadInvalidArgument, 3),
        ("PublishIdentification",
         [s("A"), d(1.0), sa(["gm"]), da([1.0])],
         S.BadInvalidArgument, 2),
    ]  # fmt: skip
    with RemoteShipState(server_process) as c:
        if not c.transfers():  # run alone: crane A's transfers first
            _crane_a(server_process, CRANE_A_CALLS)
        rev = c.revision
        for method, args, code, arg in cases:
            res = c.call(method, *args)
            assert res.StatusCode.value == code, (method, args, res.StatusCode)
            bad = [i for i, r in enumerate(res.InputArgumentResults) if not r.is_good()]
            assert bad == ([] if arg is None else [arg]), (method, bad)
        assert c.revision == rev
        with pytest.raises(ConfigError, match=r"BadOutOfRange \(argument mass_kg\).*80000"):
            c.announce(crane="A", start_s=1.0, duration_s=1.0, mass_kg=1e6, x_m=1, y_m=0, z_m=9)
        tid = c.announce(crane="Z", start_s=50.0, duration_s=1.0, mass_kg=1e3, x_m=1.0,
                         y_m=0.0, z_m=9.0)  # fmt: skip
        assert c.revision == rev + 1
        c.withdraw(tid)


@settings(max_examples=30, deadline=None)
@given(
    method=st.sampled_from(sorted(METHODS)),
    values=st.lists(
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(
                lambda v: ua.Variant(v, ua.VariantType.Double)
            ),
            st.text(max_size=8).map(lambda v: ua.Variant(v, ua.VariantType.String)),
            st.integers(0, 2**32 - 1).map(lambda v: ua.Variant(v, ua.VariantType.UInt32)),
            st.booleans().map(lambda v: ua.Variant(v, ua.VariantType.Boolean)),
            st.lists(st.floats(), max_size=3).map(
                lambda v: ua.Variant(v, ua.VariantType.Double, is_array=True)
            ),
        ),
        max_size=9,
    ),
)
def test_fuzzed_calls_get_a_status_never_an_internal_error(
    fuzz_client: RemoteShipState, method: str, values: list[ua.Variant]
) -> None:
    res = fuzz_client.call(method, *values)
    code = res.StatusCode.value
    assert code not in (S.BadInternalError, S.BadUnexpectedError), (method, values)
    if res.StatusCode.is_good():  # accepted: every argument of its declared type
        assert [v.VariantType.name for v in values] == [a[1] for a in METHODS[method].inputs]


@pytest.fixture(scope="module")
def fuzz_client(server_process: str) -> Iterator[RemoteShipState]:
    """A client of the server process (after the tests above: the calls it accepts add to
    the state)."""
    with RemoteShipState(server_process) as c:
        yield c


def test_identifications_round_trip(fuzz_client: RemoteShipState) -> None:
    alarm = ConsistencyAlarm.PERIOD | ConsistencyAlarm.STATIC_HEEL
    ident = IdentifiedShip(gm_m=1.234, gm_std_m=0.01, natural_period_s=14.5, alarm=alarm)
    fuzz_client.publish_identification(crane="Q1", time_s=321.5, identified=ident)
    rec = fuzz_client.latest_identification(crane="Q1")
    assert rec is not None and rec.time_s == 321.5 and rec.crane == "Q1"
    got, want = rec.identified, ident
    for name in ("gm_m", "gm_std_m", "natural_period_s", "alarm"):
        assert getattr(got, name) == getattr(want, name)
    assert math.isnan(got.kg_shift_m)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("ship_state_pki")
    uri = "urn:gantry-mpc:test:crane"
    cert, key = make_certificate(
        root / "trusted", application_uri=uri, common_name="crane", key_dir=root / "keys"
    )
    add_user(root / "users.txt", "crane", "pw-of-the-crane")
    cfg = SecurityConfig(
        trust_dir=str(root / "trusted"),
        pki_dir=str(root / "pki"),
        users_file=str(root / "users.txt"),
        anonymous="read",
        policies=("Basic256Sha256_SignAndEncrypt",),
    )
    return {"config": cfg, "cert": str(cert), "key": str(key), "uri": uri}


def test_secured_as_the_gateway(pki: dict[str, Any]) -> None:
    """A user announces over an encrypted channel; an anonymous (read-only) session reads the
    same schedule and is refused the call; unsecured, the server binds loopback only."""
    base = dict(certificate=pki["cert"], private_key=pki["key"], application_uri=pki["uri"])
    user = ClientSecurity(**base, username="crane", password="pw-of-the-crane")
    anon = ClientSecurity(**base)
    srv = ShipStateServer(endpoint="opc.tcp://127.0.0.1:0", security=pki["config"])
    with ShipStateThread(srv) as th:
        with RemoteShipState(th.endpoint, security=user) as a:
            a.announce(crane="A", start_s=1.0, duration_s=2.0, mass_kg=36e3, x_m=70.0,
                       y_m=8.8, z_m=14.0)  # fmt: skip
        with RemoteShipState(th.endpoint, security=anon) as r:
            got = r.moment_schedule(0.0, 10.0)
            assert _same_bits(got, srv.service.moment_schedule(0.0, 10.0))
            res = r.call("Withdraw", ua.Variant(0, ua.VariantType.UInt32))
            assert res.StatusCode.value == S.BadUserAccessDenied
            with pytest.raises(GantryMpcError, match="may only read"):
                r.withdraw(0)
        assert len(srv.service.transfers()) == 1
    with pytest.raises(ConfigError, match="not a loopback address"):
        ShipStateServer(endpoint="opc.tcp://0.0.0.0:4841")


def test_readme_documents_the_layout() -> None:
    text = (Path(__file__).parents[2] / "gateway" / "README.md").read_text(encoding="utf-8")
    assert readme_table() in text
    assert np.all([m in text for m in METHODS])
