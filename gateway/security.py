"""OPC UA security of the gateway: policies, certificates, trust lists, users (gateway/README.md).

`SecurityConfig` says how a secured gateway runs: the message security policies it offers
(`POLICIES`: Basic256Sha256, Aes128Sha256RsaOaep and Aes256Sha256RsaPss, each with Sign or
SignAndEncrypt; no ``None`` endpoint), its application instance certificate (given by path, or
generated on first run into ``pki_dir`` with asyncua's `asyncua.crypto.cert_gen` and reused
after), the trust list of client application certificates (a directory, checked by asyncua's
`CertificateValidator` with a `TrustStore`: time range, application URI, key usage, trusted,
not revoked), and who may do what:

* a user named in ``users_file`` (scrypt-hashed passwords, `add_user`) or holding a user
  certificate from ``user_cert_dir`` may read, write the ``Measurement`` nodes and call
  ``Reset()`` (role ``User``);
* an anonymous session is refused (``anonymous = "refuse"``, the default: the identity token
  is not offered) or read-only (``"read"``: Read, Browse and subscriptions; Write and Call are
  refused with ``BadUserAccessDenied``).

Nobody is an administrator (no remote changes to the address space).

``python -m gateway.security add-user --users-file FILE NAME`` adds or replaces a user
(password from the terminal or ``--password-stdin``); ``python -m gateway.security cert
--out-dir DIR --uri URI`` makes a self-signed client certificate (for a PLC or a test).
"""

from __future__ import annotations

import argparse
import base64
import getpass
import hashlib
import hmac
import logging
import os
import re
import secrets
import socket
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ship_model.errors import ConfigError

__all__ = [
    "ANONYMOUS_MODES",
    "APPLICATION_URI",
    "POLICIES",
    "ClientSecurity",
    "PasswordFile",
    "SecurityConfig",
    "add_user",
    "hash_password",
    "main",
    "make_certificate",
]

logger = logging.getLogger(__name__)

#: The gateway's ApplicationUri (in its certificate's subjectAltName).
APPLICATION_URI = "urn:gantry-mpc:gateway:server"
#: Policy names accepted in `SecurityConfig.policies` (asyncua ``ua.SecurityPolicyType`` names).
POLICIES: tuple[str, ...] = (
    "Basic256Sha256_Sign",
    "Basic256Sha256_SignAndEncrypt",
    "Aes128Sha256RsaOaep_Sign",
    "Aes128Sha256RsaOaep_SignAndEncrypt",
    "Aes256Sha256RsaPss_Sign",
    "Aes256Sha256RsaPss_SignAndEncrypt",
)
ANONYMOUS_MODES = ("refuse", "read")
#: scrypt cost (RFC 7914): N = 2**14, r = 8, p = 1, 16 MiB and ~50 ms per check on one core.
_SCRYPT = {"n": 2**14, "r": 8, "p": 1}
_USERNAME = re.compile(r"^[A-Za-z0-9_.@-]{1,64}$")
_SERVER_CERT, _SERVER_KEY = "server_cert.der", "server_key.pem"


# ---------------------------------------------------------------------------- passwords
def hash_password(password: str, *, salt: bytes | None = None) -> str:
    """``scrypt$N$r$p$salt$hash`` (base64) for ``password``: what a users file stores."""
    salt = secrets.token_bytes(16) if salt is None else salt
    digest = hashlib.scrypt(password.encode("utf-8"), salt=salt, dklen=32, **_SCRYPT)
    b64 = base64.b64encode
    n, r, p = _SCRYPT["n"], _SCRYPT["r"], _SCRYPT["p"]
    return f"scrypt${n}${r}${p}${b64(salt).decode()}${b64(digest).decode()}"


def _check_hash(password: str, encoded: str) -> bool:
    kind, n, r, p, salt, digest = encoded.split("$")
    if kind != "scrypt":
        return False
    got = hashlib.scrypt(
        password.encode("utf-8"),
        salt=base64.b64decode(salt),
        n=int(n),
        r=int(r),
        p=int(p),
        dklen=len(base64.b64decode(digest)),
    )
    return hmac.compare_digest(got, base64.b64decode(digest))


class PasswordFile:
    """Users and their scrypt password hashes, one ``name:scrypt$...`` line each.

    Parameters
    ----------
    path : str or Path
        The file (``#`` comments and blank lines allowed).

    Raises
    ------
    ConfigError
        If the file cannot be read or a line is malformed (naming the file and the line).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._users: dict[str, str] = {}
        try:
            text = self.path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"security.users_file: cannot read {self.path}: {exc}") from exc
        for k, line in enumerate(text.splitlines(), start=1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            name, sep, encoded = line.partition(":")
            if not sep or not _USERNAME.match(name) or len(encoded.split("$")) != 6:
                raise ConfigError(
                    f"security.users_file: {self.path} line {k}: expected "
                    "NAME:scrypt$N$r$p$salt$hash "
                    "(write it with: python -m gateway.security add-user)"
                )
            self._users[name] = encoded
        self._dummy = hash_password(secrets.token_hex(8))

    @property
    def users(self) -> tuple[str, ...]:
        """The user names."""
        return tuple(self._users)

    def verify(self, username: str, password: str) -> bool:
        """Whether ``password`` is ``username``'s (the same work for an unknown user)."""
        encoded = self._users.get(username)
        try:
            ok = _check_hash(password, self._dummy if encoded is None else encoded)
        except (ValueError, TypeError):  # a corrupt hash never authenticates
            return False
        return ok and encoded is not None


def add_user(path: str | Path, username: str, password: str) -> None:
    """Add ``username`` (or replace its password) in the users file ``path`` (created 0600).

    Raises
    ------
    ConfigError
        On a bad user name (1-64 of ``A-Z a-z 0-9 _ . @ -``) or an empty password.
    """
    if not _USERNAME.match(username):
        raise ConfigError(f"username: {username!r} must be 1-64 characters of A-Z a-z 0-9 _ . @ -")
    if not password:
        raise ConfigError("password: must not be empty")
    p = Path(path)
    lines = p.read_text(encoding="utf-8").splitlines() if p.exists() else []
    kept = [ln for ln in lines if ln.partition(":")[0].strip() != username]
    kept.append(f"{username}:{hash_password(password)}")
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write("\n".join(kept) + "\n")


# ---------------------------------------------------------------------------- certificates
def make_certificate(
    out_dir: str | Path,
    *,
    application_uri: str,
    common_name: str,
    server: bool = False,
    hosts: Sequence[str] = (),
    days: int = 365,
    stem: str = "",
    key_dir: str | Path | None = None,
) -> tuple[Path, Path]:
    """A self-signed OPC UA application certificate (DER) and its RSA key (PEM, 0600).

    Parameters
    ----------
    out_dir : str or Path
        Directory for ``<stem>cert.der`` and ``<stem>key.pem`` (created if needed).
    application_uri : str
        The application's URI (subjectAltName; the peer checks it against the session's).
    common_name : str
        Subject CN.
    server : bool
        Server authentication use (else client).
    hosts : sequence of str
        Host names or IP addresses for the subjectAltName.
    days : int
        Validity, days.
    stem : str
        File name prefix (``"server_"`` -> ``server_cert.der``).
    key_dir : str or Path, optional
        Directory for the key (default ``out_dir``). A trust list directory must hold
        certificates only (asyncua's `TrustStore` reads every ``*.pem`` there as one).

    Returns
    -------
    (cert_path, key_path)
    """
    import ipaddress

    from asyncua.crypto import cert_gen
    from cryptography import x509
    from cryptography.hazmat.primitives.serialization import Encoding
    from cryptography.x509.oid import ExtendedKeyUsageOID

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    key = cert_gen.generate_private_key()
    sans: list[x509.GeneralName] = [x509.UniformResourceIdentifier(application_uri)]
    for h in dict.fromkeys([socket.gethostname(), *hosts]):
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    use = [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = cert_gen.generate_self_signed_app_certificate(
        key, common_name, {}, sans, extended=use, days=days
    )
    kdir = out if key_dir is None else Path(key_dir)
    kdir.mkdir(parents=True, exist_ok=True)
    cert_path, key_path = out / f"{stem}cert.der", kdir / f"{stem}key.pem"
    cert_path.write_bytes(cert.public_bytes(encoding=Encoding.DER))
    fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(cert_gen.dump_private_key_as_pem(key))
    return cert_path, key_path


# ---------------------------------------------------------------------------- configuration
def _dir(field: str, value: str | None) -> Path | None:
    if value is None:
        return None
    p = Path(value)
    if not p.is_dir():
        raise ConfigError(f"security.{field}: {value!r} is not a directory")
    return p


def _file(field: str, value: str | None) -> Path | None:
    if value is None:
        return None
    p = Path(value)
    if not p.is_file():
        raise ConfigError(f"security.{field}: {value!r} is not a file")
    return p


@dataclass(frozen=True)
class SecurityConfig:
    """How a secured gateway authenticates (see the module docstring).

    Parameters
    ----------
    trust_dir : str
        Directory of trusted client application certificates (DER or PEM; a CA certificate
        trusts what it signed). A client whose certificate is not there is refused
        (``BadCertificateUntrusted``).
    policies : tuple of str
        Offered message security policies, a non-empty subset of `POLICIES` (default all).
    pki_dir : str, optional
        Where the server's certificate and key are generated on first run
        (``server_cert.der``, ``server_key.pem``) and loaded from after. Required unless
        ``certificate`` and ``private_key`` are given.
    certificate, private_key : str, optional
        The server's certificate (DER or PEM) and key (PEM), both or neither.
    users_file : str, optional
        Users and scrypt password hashes (`add_user`).
    user_cert_dir : str, optional
        Trusted user certificates (X509 identity tokens).
    anonymous : str
        ``"refuse"`` (default) or ``"read"`` (read-only sessions).
    """

    trust_dir: str
    policies: tuple[str, ...] = POLICIES
    pki_dir: str | None = None
    certificate: str | None = None
    private_key: str | None = None
    users_file: str | None = None
    user_cert_dir: str | None = None
    anonymous: str = "refuse"

    def __post_init__(self) -> None:
        policies = tuple(self.policies)
        bad = [p for p in policies if p not in POLICIES]
        if not policies or bad:
            raise ConfigError(
                f"security.policies: {list(bad or policies)!r}; allowed: a non-empty subset of "
                f"{', '.join(POLICIES)}"
            )
        object.__setattr__(self, "policies", policies)
        _dir("trust_dir", self.trust_dir)
        _dir("user_cert_dir", self.user_cert_dir)
        _file("users_file", self.users_file)
        if (self.certificate is None) != (self.private_key is None):
            raise ConfigError("security.certificate, security.private_key: give both or neither")
        _file("certificate", self.certificate)
        _file("private_key", self.private_key)
        if self.certificate is None and self.pki_dir is None:
            raise ConfigError(
                "security.pki_dir: required when no certificate and private_key are given "
                "(the server's certificate is generated there on first run)"
            )
        if self.anonymous not in ANONYMOUS_MODES:
            raise ConfigError(
                f"security.anonymous: {self.anonymous!r}; allowed: {', '.join(ANONYMOUS_MODES)}"
            )
        if self.users_file is None and self.user_cert_dir is None:
            raise ConfigError(
                "security.users_file, security.user_cert_dir: give at least one "
                "(otherwise no session may write the measurements)"
            )

    def server_certificate_paths(self, host: str) -> tuple[Path, Path]:
        """The server's (certificate, key) paths, generating them in ``pki_dir`` if missing."""
        if self.certificate is not None and self.private_key is not None:
            return Path(self.certificate), Path(self.private_key)
        if self.pki_dir is None:  # pragma: no cover - __post_init__ requires one of the two
            raise ConfigError("security.pki_dir: required without certificate and private_key")
        pki = Path(self.pki_dir)
        cert, key = pki / _SERVER_CERT, pki / _SERVER_KEY
        if not (cert.is_file() and key.is_file()):
            make_certificate(
                pki,
                application_uri=APPLICATION_URI,
                common_name="gantry-mpc gateway",
                server=True,
                hosts=[host, "localhost"],
                stem="server_",
            )
            logger.info("gateway: generated the server certificate %s", cert)
        return cert, key


@dataclass(frozen=True)
class ClientSecurity:
    """How a client (the simulated PLC, a test) connects to a secured gateway.

    Parameters
    ----------
    certificate, private_key : str
        The client's application certificate (in the gateway's trust list) and key.
    application_uri : str
        The URI in that certificate's subjectAltName.
    policy : str
        One of `POLICIES`.
    server_certificate : str, optional
        The gateway's certificate to pin (else taken from its endpoint description).
    username, password : str, optional
        User authentication by password.
    user_certificate, user_private_key : str, optional
        User authentication by certificate (X509 identity token).
    """

    certificate: str
    private_key: str
    application_uri: str
    policy: str = "Basic256Sha256_SignAndEncrypt"
    server_certificate: str | None = None
    username: str | None = None
    password: str | None = None
    user_certificate: str | None = None
    user_private_key: str | None = None

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ConfigError(f"client.policy: {self.policy!r}; allowed: {', '.join(POLICIES)}")

    async def apply(self, client: Any) -> None:
        """Configure an asyncua ``Client`` (before ``connect``)."""
        from asyncua import ua
        from asyncua.crypto import security_policies

        policy_cls, mode, _ = security_policies.SECURITY_POLICY_TYPE_MAP[
            getattr(ua.SecurityPolicyType, self.policy)
        ]
        client.application_uri = self.application_uri
        await client.set_security(
            policy_cls,
            self.certificate,
            self.private_key,
            server_certificate=self.server_certificate,
            mode=mode,
        )
        if self.username is not None:
            client.set_user(self.username)
            client.set_password(self.password or "")
        if self.user_certificate is not None and self.user_private_key is not None:
            await client.load_client_certificate(self.user_certificate)
            await client.load_private_key(self.user_private_key)


# ---------------------------------------------------------------------------- asyncua glue
def build_user_manager(config: SecurityConfig, user_trust: Any) -> Any:
    """An asyncua user manager: password file, user certificates, anonymous per ``config``."""
    from asyncua.crypto.permission_rules import User, UserRole
    from asyncua.crypto.uacrypto import x509_from_der
    from asyncua.server.user_managers import UserManager

    passwords = PasswordFile(config.users_file) if config.users_file else None
    anonymous_read = config.anonymous == "read"

    class GatewayUserManager(UserManager):
        #: The certificate of an X509 identity token just verified (`configure_server`).
        #: asyncua passes the channel's client certificate to `get_user` for every token type,
        #: so this is what tells a user certificate from an anonymous session on a secure
        #: channel. Set and consumed within one synchronous ActivateSession (no await between).
        token_certificate: bytes | None = None

        def get_user(
            self,
            iserver: Any,
            username: str | None = None,
            password: str | None = None,
            certificate: Any = None,
        ) -> Any:
            token_cert, self.token_certificate = self.token_certificate, None
            if username is not None:
                if passwords is not None and passwords.verify(username, password or ""):
                    return User(role=UserRole.User, name=username)
                logger.warning(
                    "gateway: refused user %r (unknown user or wrong password)", username
                )
                return None
            if token_cert is not None:
                try:
                    cert = x509_from_der(token_cert)
                except Exception:  # a malformed token never authenticates
                    return None
                if user_trust is not None and user_trust.is_trusted(cert):
                    return User(role=UserRole.User, name=cert.subject.rfc4514_string())
                logger.warning("gateway: refused an untrusted user certificate")
                return None
            return User(role=UserRole.Anonymous) if anonymous_read else None

    return GatewayUserManager()


def build_ruleset(anonymous_read: bool) -> Any:
    """Users: read, write, call, subscribe; anonymous: the same without Write and Call."""
    from asyncua import ua
    from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, UserRole

    user = {ua.NodeId(t) for t in USER_TYPES}
    writes = {
        ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary),
        ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary),
    }
    allowed = {
        UserRole.User: frozenset(user),
        UserRole.Anonymous: frozenset(user - writes) if anonymous_read else frozenset(),
    }

    class GatewayRuleset(PermissionRuleset):
        def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
            return action_type_id in allowed.get(user.role, frozenset())

    return GatewayRuleset()


async def configure_server(srv: Any, config: SecurityConfig, host: str) -> None:
    """Certificates, policies, identity tokens, trust lists and users on an asyncua ``Server``
    (after ``init``, before ``start``)."""
    from asyncua import ua
    from asyncua.crypto.truststore import TrustStore
    from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

    cert, key = config.server_certificate_paths(host)
    await srv.load_certificate(str(cert))
    await srv.load_private_key(str(key))
    anonymous_read = config.anonymous == "read"
    srv.set_security_policy(
        [getattr(ua.SecurityPolicyType, p) for p in config.policies],
        permission_ruleset=build_ruleset(anonymous_read),
    )
    tokens: list[type] = []
    if anonymous_read:
        tokens.append(ua.AnonymousIdentityToken)
    if config.users_file is not None:
        tokens.append(ua.UserNameIdentityToken)
    if config.user_cert_dir is not None:
        tokens.append(ua.X509IdentityToken)
    srv.set_identity_tokens(tokens)
    trust = TrustStore([Path(config.trust_dir)], [])
    await trust.load()
    options = (
        CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_CLIENT
    )
    srv.set_certificate_validator(CertificateValidator(options, trust))
    user_trust = None
    if config.user_cert_dir is not None:
        user_trust = TrustStore([Path(config.user_cert_dir)], [])
        await user_trust.load()
    manager = build_user_manager(config, user_trust)
    srv.iserver.set_user_manager(manager)
    verify_token = srv.iserver.verify_x509_token

    def verify_and_note(isession: Any, token: Any, signature: Any) -> bytes:
        data: bytes = verify_token(isession, token, signature)  # raises on a bad signature
        manager.token_certificate = data
        return data

    srv.iserver.verify_x509_token = verify_and_note


# ---------------------------------------------------------------------------- CLI
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gateway.security add-user|cert ...``."""
    parser = argparse.ArgumentParser(prog="python -m gateway.security", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("add-user", help="add a user (or change its password) in a users file")
    p.add_argument("--users-file", required=True, help="the users file (created 0600)")
    p.add_argument("username")
    p.add_argument(
        "--password-stdin", action="store_true", help="read the password from stdin's first line"
    )
    c = sub.add_parser("cert", help="make a self-signed client (or server) certificate and key")
    c.add_argument("--out-dir", required=True, help="directory for cert.der (and key.pem)")
    c.add_argument("--key-dir", help="directory for key.pem (default: --out-dir)")
    c.add_argument("--uri", required=True, help="application URI (subjectAltName)")
    c.add_argument("--name", default="gantry-mpc client", help="subject CN (default %(default)s)")
    c.add_argument("--server", action="store_true", help="server authentication use")
    c.add_argument("--host", action="append", default=[], help="host name or IP (repeatable)")
    c.add_argument("--days", type=int, default=365, help="validity, days (default %(default)s)")
    args = parser.parse_args(argv)
    try:
        if args.command == "add-user":
            if args.password_stdin:
                password = sys.stdin.readline().rstrip("\n")
            else:
                password = getpass.getpass(f"password for {args.username}: ")
                if password != getpass.getpass("again: "):
                    print("error: the passwords differ", file=sys.stderr)
                    return 2
            add_user(args.users_file, args.username, password)
            print(f"user {args.username} written to {args.users_file}")
        else:
            cert, key = make_certificate(
                args.out_dir,
                application_uri=args.uri,
                common_name=args.name,
                server=args.server,
                hosts=args.host,
                days=args.days,
                key_dir=args.key_dir,
            )
            print(f"certificate {cert}\nprivate key {key}")
    except (ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
