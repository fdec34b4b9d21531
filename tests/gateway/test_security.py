"""OPC UA security through a real asyncua client: trust list, passwords, user certificates,
anonymous access, every offered policy, and a secured lock-step landing bit-identical to the
in-process one.

The PKI is made per module in a temporary directory: the server's certificate generated on
first run into ``pki``; client certificates in ``trusted`` (the gateway's trust list) and
``untrusted``; a user certificate in ``users``; a users file with one scrypt-hashed password.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("asyncua")

from asyncua import ua  # noqa: E402

from controller.interface import Measurement, Status  # noqa: E402
from gateway import nodes as N  # noqa: E402
from gateway.plc import PlcClient, simulate_landing  # noqa: E402
from gateway.security import (  # noqa: E402
    POLICIES,
    ClientSecurity,
    PasswordFile,
    SecurityConfig,
    add_user,
    hash_password,
    main,
    make_certificate,
)
from gateway.server import GatewayConfig, GatewayThread  # noqa: E402
from ship_model.errors import ConfigError  # noqa: E402
from sim.baselines import ReactiveBaseline  # noqa: E402
from sim.closed_loop import make_controller, run  # noqa: E402

PLC_URI = "urn:gantry-mpc:test:plc"
PASSWORD = "correct horse battery staple"


@dataclasses.dataclass(frozen=True)
class Pki:
    root: Path
    config: SecurityConfig
    trusted: tuple[Path, Path]
    untrusted: tuple[Path, Path]
    user: tuple[Path, Path]
    stranger: tuple[Path, Path]

    def client(self, **changes: Any) -> ClientSecurity:
        cert, key = self.trusted
        base: dict[str, Any] = {
            "certificate": str(cert),
            "private_key": str(key),
            "application_uri": PLC_URI,
            "username": "plc",
            "password": PASSWORD,
        }
        base.update(changes)
        return ClientSecurity(**base)


def _make_pki(root: Path, anonymous: str) -> Pki:
    trust = root / "trusted"
    keys = root / "keys"  # not in a trust list: TrustStore reads every *.pem as a certificate
    trusted = make_certificate(
        trust, application_uri=PLC_URI, common_name="plc", stem="plc_", key_dir=keys
    )
    untrusted = make_certificate(root / "untrusted", application_uri=PLC_URI, common_name="rogue")
    users = root / "users"
    user = make_certificate(
        users, application_uri="urn:op", common_name="operator", stem="op_", key_dir=keys
    )
    stranger = make_certificate(root / "stranger", application_uri="urn:x", common_name="x")
    users_file = root / "users.txt"
    add_user(users_file, "plc", PASSWORD)
    cfg = SecurityConfig(
        trust_dir=str(trust),
        pki_dir=str(root / "pki"),
        users_file=str(users_file),
        user_cert_dir=str(users),
        anonymous=anonymous,
    )
    return Pki(root, cfg, trusted, untrusted, user, stranger)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    return _make_pki(tmp_path_factory.mktemp("pki"), anonymous="read")


@pytest.fixture(scope="module")
def secured(pki: Pki, paper_short: Any, helpers: Any) -> Any:
    ctrl = helpers.SwitchableController(ReactiveBaseline(paper_short.task()))
    cfg = helpers.gateway_config(paper_short, security=pki.config)
    with GatewayThread(ctrl, cfg) as gw:
        yield gw, ctrl


def _meas(k: int) -> Measurement:
    return Measurement(0.05 * k, 14.0, 20.0, 0.0, 36_000.0 * 9.81)


async def _cycle(gw: Any, security: ClientSecurity) -> Status:
    async with PlcClient(gw.endpoint, security=security) as plc:
        await plc.reset()
        ex = await plc.exchange(_meas(1))
        return ex.command.status


# ---------------------------------------------------------------------------- configuration


def test_unsecured_gateway_refuses_a_non_loopback_bind() -> None:
    with pytest.raises(ConfigError, match="without OPC UA security"):
        GatewayConfig(endpoint="opc.tcp://0.0.0.0:4840")


def test_secured_gateway_may_bind_any_address(pki: Pki) -> None:
    cfg = GatewayConfig(endpoint="opc.tcp://0.0.0.0:4840", security=pki.config)
    assert cfg.security is pki.config


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"policies": ("None",)}, "policies"),
        ({"policies": ()}, "policies"),
        ({"trust_dir": "/nonexistent/trust"}, "trust_dir"),
        ({"anonymous": "write"}, "anonymous"),
        ({"users_file": None, "user_cert_dir": None}, "users_file"),
        ({"pki_dir": None}, "pki_dir"),
        ({"certificate": "x.der"}, "private_key"),
    ],
)
def test_bad_security_config_names_the_field(pki: Pki, changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(pki.config, **changes)


def test_password_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "users"
    add_user(path, "alice", "s3cret")
    add_user(path, "bob", "hunter2")
    add_user(path, "alice", "n3w")  # replaces
    assert (path.stat().st_mode & 0o777) == 0o600
    pw = PasswordFile(path)
    assert sorted(pw.users) == ["alice", "bob"]
    assert pw.verify("alice", "n3w") and not pw.verify("alice", "s3cret")
    assert pw.verify("bob", "hunter2") and not pw.verify("bob", "")
    assert not pw.verify("mallory", "n3w")
    assert "n3w" not in path.read_text()
    # Same password, different salt -> different hashes.
    assert hash_password("x") != hash_password("x")
    with pytest.raises(ConfigError, match="username"):
        add_user(path, "a b", "x")
    (tmp_path / "bad").write_text("alice:plaintext\n")
    with pytest.raises(ConfigError, match="line 1"):
        PasswordFile(tmp_path / "bad")


def test_add_user_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO("pa55word\n"))
    path = tmp_path / "users"
    assert main(["add-user", "--users-file", str(path), "--password-stdin", "plc"]) == 0
    assert PasswordFile(path).verify("plc", "pa55word")


def test_server_certificate_generated_once(pki: Pki, secured: Any) -> None:
    cert, key = pki.config.server_certificate_paths("127.0.0.1")
    assert cert.is_file() and key.is_file() and (key.stat().st_mode & 0o777) == 0o600
    before = cert.read_bytes()
    assert pki.config.server_certificate_paths("127.0.0.1")[0].read_bytes() == before


# ---------------------------------------------------------------------------- sessions


def test_endpoints_offer_only_secure_policies(secured: Any, pki: Pki, helpers: Any) -> None:
    gw, _ = secured

    async def body() -> None:
        from asyncua import Client

        client = Client(gw.endpoint)
        eps = await client.connect_and_get_server_endpoints()
        modes = {(e.SecurityPolicyUri.rsplit("#", 1)[1], int(e.SecurityMode)) for e in eps}
        assert len(modes) == len(POLICIES)
        assert all(int(e.SecurityMode) != int(ua.MessageSecurityMode.None_) for e in eps)

    helpers.run_async(body())


@pytest.mark.parametrize("policy", POLICIES)
def test_every_policy_with_a_password_steps(
    secured: Any, pki: Pki, policy: str, helpers: Any
) -> None:
    gw, _ = secured
    status = helpers.run_async(_cycle(gw, pki.client(policy=policy)))
    assert status == Status.OK


def test_no_security_client_is_refused(secured: Any, helpers: Any) -> None:
    gw, _ = secured

    async def body() -> None:
        async with PlcClient(gw.endpoint):
            pass

    with pytest.raises(Exception) as info:  # noqa: PT011 - asyncua raises several types
        helpers.run_async(body())
    assert not isinstance(info.value, AssertionError)


def test_untrusted_client_certificate_is_refused(secured: Any, pki: Pki, helpers: Any) -> None:
    gw, _ = secured
    cert, key = pki.untrusted
    sec = pki.client(certificate=str(cert), private_key=str(key))
    with pytest.raises(ua.UaStatusCodeError) as info:
        helpers.run_async(_cycle(gw, sec))
    assert info.value.code == ua.StatusCodes.BadCertificateUntrusted


def test_wrong_password_is_refused(secured: Any, pki: Pki, helpers: Any) -> None:
    gw, _ = secured
    for name, password in (("plc", "wrong"), ("nobody", PASSWORD)):
        with pytest.raises(ua.UaStatusCodeError) as info:
            helpers.run_async(_cycle(gw, pki.client(username=name, password=password)))
        assert info.value.code == ua.StatusCodes.BadUserAccessDenied


def test_user_certificate_authenticates(secured: Any, pki: Pki, helpers: Any) -> None:
    gw, _ = secured
    ucert, ukey = pki.user
    sec = pki.client(
        username=None, password=None, user_certificate=str(ucert), user_private_key=str(ukey)
    )
    assert helpers.run_async(_cycle(gw, sec)) == Status.OK
    scert, skey = pki.stranger
    sec = dataclasses.replace(sec, user_certificate=str(scert), user_private_key=str(skey))
    with pytest.raises(ua.UaStatusCodeError) as info:
        helpers.run_async(_cycle(gw, sec))
    assert info.value.code == ua.StatusCodes.BadUserAccessDenied


def test_anonymous_session_reads_but_cannot_write(secured: Any, pki: Pki, helpers: Any) -> None:
    gw, _ = secured
    steps0 = gw.server.stats.steps

    async def body() -> None:
        async with PlcClient(gw.endpoint, security=pki.client(username=None)) as plc:
            assert plc.config["layout_version"] == N.LAYOUT_VERSION  # reads work
            got, _, _ = await plc.read_command()
            with pytest.raises(ua.UaStatusCodeError) as info:
                await plc.write_measurement(got + 1, _meas(1))
            assert info.value.code == ua.StatusCodes.BadUserAccessDenied
            with pytest.raises(ua.UaStatusCodeError) as info:
                await plc.reset()
            assert info.value.code == ua.StatusCodes.BadUserAccessDenied
            assert (await plc.read_command())[0] == got

    helpers.run_async(body())
    assert gw.server.stats.steps == steps0


def test_anonymous_refused_when_configured(tmp_path: Path, paper_short: Any, helpers: Any) -> None:
    pki = _make_pki(tmp_path, anonymous="refuse")
    cfg = helpers.gateway_config(paper_short, security=pki.config)
    with GatewayThread(ReactiveBaseline(paper_short.task()), cfg) as gw:
        with pytest.raises(ua.UaStatusCodeError) as info:
            helpers.run_async(_cycle(gw, pki.client(username=None)))
        assert info.value.code in (
            ua.StatusCodes.BadIdentityTokenRejected,
            ua.StatusCodes.BadIdentityTokenInvalid,
        )
        assert helpers.run_async(_cycle(gw, pki.client())) == Status.OK


# ---------------------------------------------------------------------------- the landing


def test_secured_lockstep_landing_equals_in_process(pki: Pki, paper_short: Any) -> None:
    from tests.gateway.test_plc import _assert_same_run

    sc = paper_short
    r0 = run(sc, make_controller("reactive", sc), controller_name="reactive")
    out = simulate_landing(
        sc,
        "reactive",
        response_timeout_s=30.0,
        watchdog_timeout_s=30.0,
        security=pki.config,
        client_security=pki.client(policy="Aes256Sha256RsaPss_SignAndEncrypt"),
    )
    assert r0.metrics.landed and r0.metrics.transferred
    _assert_same_run(r0, out.result)
    assert out.timing.failures == 0
    assert out.stats is not None and out.stats.steps == r0.ticks["step"].size
    assert math.isfinite(out.result.metrics.touchdown_rel_velocity_m_s)
