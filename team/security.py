"""Mutual TLS and access control for the team's Zenoh sessions (DESIGN §10).

`make_certificates` writes a team CA and one key and certificate per member
(the agents of the team file and the tools), the member's name as the common
name. `session_security` gives one process what `team.bus.zenoh_config` needs
when `zenoh.security = "mtls"`: its certificate, the CA, and the access rules
generated from `team.access.KEY_SPACE` for the whole team.

How the rules apply: every session checks each neighbour by the common name of
the neighbour's certificate, on the way in (what the neighbour may put,
declare, query, reply) and on the way out (what the neighbour may be sent).
Every process builds the same rules from the same team file, so whichever pair
of peers a sample travels between, it is checked at both ends of that link.
Nothing here reads a private key for anything but writing or re-signing it.
"""

from __future__ import annotations

import datetime
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from team import access, keys
from team.config import ConfigError, TeamConfig, import_object

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
# Long enough for a site's lifetime between re-issues; `team certs --new-ca` starts over.
CA_VALID_DAYS = 3650
MEMBER_VALID_DAYS = 825
# Every message kind Zenoh's access control knows (zenoh 1.x); "delete" has no use here.
ALL_MESSAGES = (
    "put",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


# --- certificates ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CertificatesReport:
    """What `make_certificates` did, for the command to print."""

    directory: Path
    ca_created: bool
    issued: tuple[str, ...]
    kept: tuple[str, ...]


def member_names(team: TeamConfig) -> list[str]:
    """Who gets a certificate: every agent of the team file, then the tools."""
    return [*team.agents, *access.TOOL_ROLES]


def certificate_paths(directory: Path, name: str) -> tuple[Path, Path]:
    return directory / f"{name}.pem", directory / f"{name}.key"


def make_certificates(
    directory: Path, names: Sequence[str], *, team: str, new_ca: bool = False
) -> CertificatesReport:
    """The team CA (kept unless `new_ca`) and a key and certificate for every name.

    A member's existing certificate is kept when the current CA signed it; a new
    CA re-issues them all. Files are owner-only (0600) in an owner-only directory.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    directory.mkdir(parents=True, exist_ok=True)
    directory.chmod(0o700)
    ca_cert_path, ca_key_path = directory / CA_CERT, directory / CA_KEY
    ca_created = new_ca or not (ca_cert_path.exists() and ca_key_path.exists())
    if ca_created:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_cert = _build_certificate(
            f"gestalt-team {team} CA", ca_key.public_key(), ca_key, None, is_ca=True
        )
        _write_private(ca_key_path, _key_pem(ca_key))
        _write_private(ca_cert_path, ca_cert.public_bytes(serialization.Encoding.PEM))
    else:
        loaded = serialization.load_pem_private_key(ca_key_path.read_bytes(), password=None)
        if not isinstance(loaded, ec.EllipticCurvePrivateKey):
            raise ConfigError(f"{ca_key_path}: not the EC key `team certs` writes")
        ca_key = loaded
        ca_cert = x509.load_pem_x509_certificate(ca_cert_path.read_bytes())
    issued, kept = [], []
    for name in names:
        cert_path, key_path = certificate_paths(directory, name)
        if not ca_created and _signed_by(cert_path, ca_cert) and key_path.exists():
            kept.append(name)
            continue
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _build_certificate(name, key.public_key(), ca_key, ca_cert, is_ca=False)
        _write_private(key_path, _key_pem(key))
        _write_private(cert_path, cert.public_bytes(serialization.Encoding.PEM))
        issued.append(name)
    return CertificatesReport(directory, ca_created, tuple(issued), tuple(kept))


def _build_certificate(
    common_name: str, public_key: Any, signer_key: Any, issuer: Any, *, is_ca: bool
) -> Any:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
    now = datetime.datetime.now(datetime.UTC)
    days = CA_VALID_DAYS if is_ca else MEMBER_VALID_DAYS
    builder = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject if issuer is None else issuer.subject)
        .public_key(public_key)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))  # clocks a little apart
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=is_ca, path_length=0 if is_ca else None), True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=not is_ca,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=is_ca,
                crl_sign=is_ca,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public_key), critical=False)
    )
    if not is_ca:
        # Every member both listens (server) and connects (client): peers dial each other.
        builder = builder.add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        ).add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(issuer.public_key()),
            critical=False,
        )
    return builder.sign(signer_key, hashes.SHA256())


def _signed_by(cert_path: Path, ca_cert: Any) -> bool:
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature

    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        cert.verify_directly_issued_by(ca_cert)
    except (OSError, ValueError, TypeError, InvalidSignature):
        return False
    return True


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    pem: bytes = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    return pem


def _write_private(path: Path, data: bytes) -> None:
    """Write `data` readable by the owner only, from the first byte on."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    path.chmod(0o600)  # an older file kept its mode through O_TRUNC


# --- who is who ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Member:
    """One certificate's holder: its common name, role and (for a monitor) its m."""

    name: str
    role: str
    monitor: str | None = None
    own_rows: tuple[access.KeyAccess, ...] = ()


def members(team: TeamConfig) -> list[Member]:
    """Every member of the team file and every tool, with its role.

    DESIGN §2: the first local monitor is `local`, the others go by their names.
    """
    found: list[Member] = []
    monitors = 0
    for spec in team.agents.values():
        if spec.name in access.TOOL_ROLES:
            raise ConfigError(
                f"{team.source}: agent {spec.name!r} has the name of a tool's certificate "
                f"({', '.join(access.TOOL_ROLES)}): rename it"
            )
        role = access.ROLE_OF_KIND.get(spec.kind)
        rows: tuple[access.KeyAccess, ...] = ()
        if role is None:
            role, rows = _custom_role(spec.name, spec.kind)
        monitor = None
        if role == access.MONITORS:
            monitor = "local" if monitors == 0 else spec.name
            monitors += 1
        found.append(Member(spec.name, role, monitor, rows))
    found += [Member(name, role) for name, role in access.TOOL_ROLES.items()]
    return found


def _custom_role(name: str, kind: str) -> tuple[str, tuple[access.KeyAccess, ...]]:
    """A kind outside `agents/` names its role and its keys on its class."""
    try:
        cls = import_object(kind)
    except LookupError as exc:
        raise ConfigError(f"agent {name!r}: kind {kind!r}: {exc}") from None
    role = getattr(cls, "ROLE", None)
    if not isinstance(role, str):
        raise ConfigError(
            f"agent {name!r}: kind {kind!r} has no role for the access rules "
            f"(built-in kinds: {', '.join(sorted(access.ROLE_OF_KIND))}; "
            "a class of its own sets ROLE and KEY_ACCESS)"
        )
    return role, tuple(getattr(cls, "KEY_ACCESS", ()))


# --- access control --------------------------------------------------------------------------


@dataclass
class Grants:
    """Key expressions one member is allowed, by (flow, message); and denied."""

    allow: dict[tuple[str, str], set[str]] = field(default_factory=lambda: defaultdict(set))
    deny: dict[tuple[str, str], set[str]] = field(default_factory=lambda: defaultdict(set))

    def add(self, flow: str, messages: Iterable[str], key_exprs: Iterable[str]) -> None:
        exprs = set(key_exprs)
        for message in messages:
            self.allow[(flow, message)] |= exprs


def _expand(
    row: access.KeyAccess, team: str, monitors: Sequence[Member]
) -> list[tuple[str, access.KeyAccess, str | None]]:
    """(full key, row, m) for every local monitor m of a `<m>` row; once otherwise."""
    prefix = keys.prefix(team)
    if access.MONITOR_PLACEHOLDER not in row.key:
        return [(f"{prefix}/{row.key}", row, None)]
    expanded: list[tuple[str, access.KeyAccess, str | None]] = []
    for monitor in monitors:
        m = monitor.monitor or monitor.name
        expanded.append((f"{prefix}/{row.key.replace(access.MONITOR_PLACEHOLDER, m)}", row, m))
    return expanded


def _holds(roles: Sequence[str], member: Member, monitor_of_key: str | None) -> bool:
    """Whether `member` is one of `roles` for a key of monitor `monitor_of_key`."""
    if member.role in roles:
        return True
    return (
        access.MONITOR_SELF in roles
        and member.role == access.MONITORS
        and member.monitor == monitor_of_key
    )


def grants(
    team: str, everyone: Sequence[Member], table: Sequence[access.KeyAccess] = access.KEY_SPACE
) -> dict[str, Grants]:
    """Per member (by common name), what it may send us and what we may send it.

    `table` is the key space; members bring their own rows on top of it.
    """
    monitors = [m for m in everyone if m.role == access.MONITORS]
    rows = list(table)
    for member in everyone:
        rows += [r for r in member.own_rows if r not in rows]
    expanded = [e for row in rows for e in _expand(row, team, monitors)]
    table_keys = {k for k, _row, _m in expanded}
    prefix = keys.prefix(team)
    team_keys = f"{prefix}/**"
    presence = f"{prefix}/agents/**"
    any_status = keys.agent_status(team, "*")
    result: dict[str, Grants] = {}
    for member in everyone:
        g = Grants()
        result[member.name] = g
        if member.role == access.LAUNCHER:
            g.add("ingress", ALL_MESSAGES, [team_keys])
            g.add("egress", ALL_MESSAGES, [team_keys])
            continue
        puts, receives, serves, queries = set(), set(), set(), set()
        for full_key, row, m in expanded:
            if _holds(row.put, member, m):
                puts.add(full_key)
            if _holds(row.receive, member, m):
                receives.add(full_key)
            if _holds(row.serve, member, m):
                serves.add(full_key)
            if _holds(row.query, member, m):
                queries.add(full_key)
        own_status = keys.agent_status(team, member.name)
        serves.add(own_status)
        queries.add(any_status)
        # What the member may send this session.
        g.add("ingress", ["put"], puts)
        g.add("ingress", ["declare_queryable", "reply"], serves)
        g.add("ingress", ["query"], queries)
        g.add("ingress", ["liveliness_token"], [keys.agent_token(team, member.name)])
        g.add("ingress", ["declare_liveliness_subscriber", "liveliness_query"], [presence])
        # What this session may send the member. A subscription on a key of the table
        # is told only to a member that may put there, a queryable only to one that may
        # query it: a member's publisher then matches no one where it may not put, Zenoh
        # sends nothing, and the Bus counts the put as unheard. Wildcard subscriptions
        # (the tools') are told to all. Queries and presence go to all; the member's
        # answers are judged by the rules above.
        g.add("egress", ["reply"], queries)
        g.add(
            "egress",
            [
                "declare_subscriber",
                "declare_queryable",
                "liveliness_token",
                "query",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            [team_keys],
        )
        g.deny[("egress", "declare_subscriber")] |= table_keys - puts
        g.deny[("egress", "declare_queryable")] |= table_keys - queries
        if member.role in access.WILDCARD_READERS:
            # Any subscription under P, but samples of keys the table keeps from it stay here.
            g.add("ingress", ["declare_subscriber"], [team_keys])
            g.add("egress", ["put"], [team_keys])
            g.deny[("egress", "put")] |= table_keys - receives
            g.deny[("ingress", "declare_subscriber")] |= table_keys - receives
        else:
            g.add("ingress", ["declare_subscriber"], receives)
            g.add("egress", ["put"], receives)
    return result


def access_control(team: TeamConfig) -> dict[str, Any]:
    """Zenoh's `access_control` config for this team (zenoh 1.x schema), default deny."""
    return access_control_from(grants(team.team, members(team)))


def access_control_from(by_member: dict[str, Grants]) -> dict[str, Any]:
    """The `access_control` config of these grants: one subject per common name."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for name, g in by_member.items():
        subjects.append({"id": f"cn:{name}", "cert_common_names": [name]})
        ids = []
        for permission, table in (("allow", g.allow), ("deny", g.deny)):
            for (flow, message), exprs in sorted(table.items()):
                if not exprs:
                    continue
                rule_id = f"{name}:{permission}:{flow}:{message}"
                rules.append(
                    {
                        "id": rule_id,
                        "messages": [message],
                        "flows": [flow],
                        "permission": permission,
                        "key_exprs": sorted(exprs),
                    }
                )
                ids.append(rule_id)
        if ids:
            policies.append({"id": f"policy:{name}", "rules": ids, "subjects": [f"cn:{name}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# --- one session's share ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SessionSecurity:
    """What one process's session needs for mutual TLS: who it is and the rules."""

    name: str
    ca_certificate: Path
    certificate: Path
    private_key: Path
    access_control: dict[str, Any]


def session_security(team: TeamConfig, name: str) -> SessionSecurity | None:
    """The security of member `name`'s session; None when `zenoh.security` is off.

    Raises ConfigError, naming the file and the fix, when a certificate is missing.
    """
    if team.zenoh.security == "off":
        return None
    known = {m.name for m in members(team)}
    if name not in known:
        raise ConfigError(
            f"{name!r} is no member of team {team.team!r} (members: {', '.join(sorted(known))})"
        )
    directory = Path(team.zenoh.certs_dir)
    cert, key = certificate_paths(directory, name)
    ca = directory / CA_CERT
    for path in (ca, cert, key):
        if not path.is_file():
            raise ConfigError(
                f'zenoh.security = "mtls" but {path} is missing: make the team\'s '
                f"certificates with `team certs {directory}` (key zenoh.certs_dir)"
            )
    return SessionSecurity(name, ca, cert, key, access_control(team))


def secure_endpoint(endpoint: str) -> str:
    """A `tcp/` endpoint as the `tls/` one on the same address; `tls/` as it is."""
    proto, _, address = endpoint.partition("/")
    return f"tls/{address}" if proto == "tcp" else endpoint
