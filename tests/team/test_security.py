"""`team certs` and the access rules generated from the key-space table (DESIGN §10).

The rules are judged here the way Zenoh judges them (zenoh 1.x `PolicyEnforcer`):
a deny rule whose key expression includes the message's key wins, then an allow
rule that includes it, else the default, deny. The multi-process tests in
test_security_mtls.py show the same rules at work between real sessions.
"""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from team import keys
from team.config import DEFAULT_CONFIG, ConfigError, load_team_config
from team.security import (
    CA_CERT,
    access_control,
    certificate_paths,
    grants,
    make_certificates,
    member_names,
    members,
    session_security,
)

MTLS = ['zenoh.security="mtls"']


def _load(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _common_name(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_certificates_name_every_member_chain_to_the_team_ca_and_are_owner_only(
    tmp_path: Path,
) -> None:
    team = load_team_config(DEFAULT_CONFIG)
    names = member_names(team)
    assert names == [
        *("worker_sim", "operator", "wide_view", "local_view", "console"),
        *("teleop", "cli", "launcher", "evaluation"),
    ]
    directory = tmp_path / "certs"
    report = make_certificates(directory, names, team=team.team)
    assert report.ca_created and report.issued == tuple(names) and report.kept == ()
    assert stat.S_IMODE(directory.stat().st_mode) == 0o700
    ca = _load(directory / CA_CERT)
    for name in names:
        cert_path, key_path = certificate_paths(directory, name)
        for path in (cert_path, key_path):
            assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
        cert = _load(cert_path)
        assert _common_name(cert) == name
        cert.verify_directly_issued_by(ca)  # raises if another key signed it
        usages = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        # peers both dial and accept: one certificate serves as client and as server
        assert set(usages) == {ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH}

    # Again: the CA and every certificate stay; a new member is signed by the same CA.
    ca_bytes = (directory / CA_CERT).read_bytes()
    console_bytes = certificate_paths(directory, "console")[0].read_bytes()
    again = make_certificates(directory, [*names, "local2"], team=team.team)
    assert not again.ca_created and again.issued == ("local2",) and again.kept == tuple(names)
    assert (directory / CA_CERT).read_bytes() == ca_bytes
    assert certificate_paths(directory, "console")[0].read_bytes() == console_bytes
    _load(certificate_paths(directory, "local2")[0]).verify_directly_issued_by(ca)

    # Told to: a new CA, and every certificate re-issued under it.
    fresh = make_certificates(directory, names, team=team.team, new_ca=True)
    assert fresh.ca_created and fresh.issued == tuple(names)
    new_ca = _load(directory / CA_CERT)
    assert new_ca.public_key() != ca.public_key()
    _load(certificate_paths(directory, "console")[0]).verify_directly_issued_by(new_ca)
    with pytest.raises(InvalidSignature):
        _load(certificate_paths(directory, "local2")[0]).verify_directly_issued_by(new_ca)


def test_team_certs_command_writes_them_where_the_config_says(
    tmp_path: Path, child_env: dict[str, str], team_cmd: list[str]
) -> None:
    import subprocess

    target = tmp_path / "site-certs"
    args = [*team_cmd, "certs", "--set", f'zenoh.certs_dir="{target}"']
    first = subprocess.run(args, capture_output=True, text=True, env=child_env, timeout=60)
    assert first.returncode == 0, first.stderr
    assert "a new team CA; issued worker_sim, operator" in first.stdout
    second = subprocess.run(args, capture_output=True, text=True, env=child_env, timeout=60)
    assert "the team CA kept; issued none; kept worker_sim" in second.stdout
    assert (target / "launcher.pem").is_file() and (target / "cli.key").is_file()


class Rules:
    """Zenoh's decision for one neighbour, flow, message and key under these rules."""

    def __init__(self, config: dict[str, object]) -> None:
        self.by_name: dict[str, list[dict[str, object]]] = {}
        rules = {r["id"]: r for r in config["rules"]}  # type: ignore[attr-defined, index]
        subjects = {s["id"]: s for s in config["subjects"]}  # type: ignore[attr-defined, index]
        for policy in config["policies"]:  # type: ignore[attr-defined]
            for subject_id in policy["subjects"]:
                for name in subjects[subject_id]["cert_common_names"]:
                    self.by_name.setdefault(name, []).extend(rules[r] for r in policy["rules"])
        assert config["default_permission"] == "deny"

    def allows(self, name: str, flow: str, message: str, key: str) -> bool:
        def matches(permission: str) -> bool:
            return any(
                rule["permission"] == permission
                and flow in rule["flows"]  # type: ignore[operator]
                and message in rule["messages"]  # type: ignore[operator]
                and any(zenoh.KeyExpr(k).includes(key) for k in rule["key_exprs"])  # type: ignore[attr-defined]
                for rule in self.by_name.get(name, [])
            )

        return not matches("deny") and matches("allow")


def _team(*extra: str):  # type: ignore[no-untyped-def]
    return load_team_config(DEFAULT_CONFIG, [*MTLS, *extra])


def test_only_the_table_s_senders_may_put_each_key() -> None:
    rules = Rules(access_control(_team()))
    everyone = {m.name for m in members(_team())}
    P = "team/default"

    def putters(suffix: str) -> set[str]:
        # what a session accepts from each neighbour: the launcher relays, so it may put all
        allowed = {n for n in everyone if rules.allows(n, "ingress", "put", f"{P}/{suffix}")}
        assert "launcher" in allowed
        return allowed - {"launcher"}

    assert putters("worker/cmd") == {"operator", "teleop"}
    assert putters("local/base/cmd") == {"local_view", "operator", "teleop"}
    for simulator_key in ("sim/clock", "sim/truth", "cam/wide/rgbd", "cam/local/rgbd"):
        assert putters(simulator_key) == {"worker_sim"}, simulator_key
    assert putters("warning") == {"wide_view"}
    assert putters("local/roi") == {"local_view"}
    assert putters("agents/console") == set()  # a liveliness token is no put
    # the console, the evaluation and the read-only tools put nothing at all
    for reader in ("console", "evaluation", "cli"):
        assert not rules.allows(reader, "ingress", "put", f"{P}/**")
    # a member of another CA's team, or a name of no member, matches no subject
    assert not rules.allows("intruder", "ingress", "put", f"{P}/worker/cmd")


def test_only_the_console_and_the_evaluation_receive_the_ground_truth() -> None:
    team = _team()
    rules = Rules(access_control(team))
    truth = keys.key(team.team, keys.SIM_TRUTH)
    names = {m.name for m in members(team)}
    sent_to = {n for n in names if rules.allows(n, "egress", "put", truth)}
    assert sent_to == {"console", "evaluation", "launcher"}
    may_subscribe = {n for n in names if rules.allows(n, "ingress", "declare_subscriber", truth)}
    assert may_subscribe == {"console", "evaluation", "launcher"}
    # The tools subscribe with wildcards and see the rest of the key space, not the truth.
    assert rules.allows("cli", "ingress", "declare_subscriber", "team/default/**")
    assert rules.allows("cli", "egress", "put", keys.key(team.team, keys.WARNING))
    assert not rules.allows("cli", "egress", "put", truth)


def test_every_agent_may_declare_what_it_uses_and_announce_only_itself() -> None:
    team = _team()
    rules = Rules(access_control(team))
    P = "team/default"
    # subscriptions the agents declare (agents/*/agent.py): each allowed in
    uses = {
        "wide_view": ["cam/wide/rgbd", "local/roi", "local/base/odom"],
        "local_view": ["cam/local/rgbd", "local/base/odom", "wide/roi", "wide/objects"],
        "worker_sim": ["worker/cmd", "local/base/cmd", "wide/objects"],
        "operator": ["worker/state", "sim/clock"],
        "teleop": ["worker/state", "warning"],
        "console": ["cam/wide/rgbd", "wide/relations", "sim/truth", "local/viewpoint"],
        "launcher": ["warning", "wide/roi"],
    }
    for name, suffixes in uses.items():
        for suffix in suffixes:
            key = f"{P}/{suffix}"
            assert rules.allows(name, "ingress", "declare_subscriber", key), (name, key)
    assert not rules.allows("wide_view", "ingress", "declare_subscriber", f"{P}/cam/local/rgbd")
    # the wide view serves the latest ROI; the local view asks for it
    assert rules.allows("wide_view", "ingress", "declare_queryable", f"{P}/wide/roi")
    assert rules.allows("local_view", "ingress", "query", f"{P}/wide/roi")
    assert rules.allows("wide_view", "ingress", "reply", f"{P}/wide/roi")
    assert not rules.allows("console", "ingress", "declare_queryable", f"{P}/wide/roi")
    for member in members(team):
        name = member.name
        token, status = keys.agent_token(team.team, name), keys.agent_status(team.team, name)
        assert rules.allows(name, "ingress", "liveliness_token", token)
        assert rules.allows(name, "ingress", "declare_queryable", status)
        assert rules.allows(name, "ingress", "reply", status)
        # everyone may see who is there and ask for their status (team status, the launcher)
        assert rules.allows(name, "ingress", "liveliness_query", f"{P}/agents/*")
        assert rules.allows(name, "ingress", "query", f"{P}/agents/*/status")
        assert rules.allows(name, "egress", "reply", keys.agent_status(team.team, "wide_view"))
        if name != "launcher":
            other = "console" if name != "console" else "wide_view"
            assert not rules.allows(name, "ingress", "liveliness_token", f"{P}/agents/{other}")
            assert not rules.allows(name, "ingress", "reply", f"{P}/agents/{other}/status")


def test_a_subscription_is_told_only_to_members_that_may_put_on_it() -> None:
    # So a member's publisher matches no one where it may not put: Zenoh sends nothing.
    rules = Rules(access_control(_team()))
    cmd = "team/default/worker/cmd"
    assert rules.allows("operator", "egress", "declare_subscriber", cmd)
    assert not rules.allows("console", "egress", "declare_subscriber", cmd)
    assert not rules.allows("wide_view", "egress", "declare_subscriber", cmd)
    # a wildcard subscription (a tool's) goes to everyone
    assert rules.allows("worker_sim", "egress", "declare_subscriber", "team/default/**")


def test_with_two_monitors_each_drives_only_its_own_base() -> None:
    team = _team("agents.local2.kind=local_view")
    assert [(m.name, m.monitor) for m in members(team) if m.monitor] == [
        ("local_view", "local"),
        ("local2", "local2"),
    ]
    rules = Rules(access_control(team))
    P = "team/default"
    assert rules.allows("local_view", "ingress", "put", f"{P}/local/base/cmd")
    assert not rules.allows("local_view", "ingress", "put", f"{P}/local2/base/cmd")
    assert rules.allows("local2", "ingress", "put", f"{P}/local2/base/cmd")
    assert not rules.allows("local2", "ingress", "put", f"{P}/local/base/cmd")
    assert rules.allows("local2", "egress", "put", f"{P}/cam/local2/rgbd")
    assert not rules.allows("local2", "egress", "put", f"{P}/cam/local/rgbd")
    # monitors hear each other's ROI and coverage
    assert rules.allows("local2", "egress", "put", f"{P}/local/coverage")
    assert rules.allows("local_view", "egress", "put", f"{P}/local2/roi")


def test_grants_come_from_the_rows_an_agent_class_brings() -> None:
    team = load_team_config(Path(__file__).parents[1] / "fixtures" / "test_team.toml", MTLS)
    g = grants(team.team, members(team))
    assert g["pinger"].allow[("ingress", "put")] == {"team/test/test/ping"}
    assert g["echo"].allow[("ingress", "put")] == {"team/test/test/pong"}


def test_mtls_settings_are_checked_with_the_key_and_the_fix(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"zenoh.*udp/127.0.0.1:7447.*tls/host:port"):
        load_team_config(DEFAULT_CONFIG, [*MTLS, 'zenoh.listen=["udp/127.0.0.1:7447"]'])
    with pytest.raises(ConfigError, match="security.*'off', 'mtls'"):
        load_team_config(DEFAULT_CONFIG, ['zenoh.security="tls"'])
    team = _team(f'zenoh.certs_dir="{tmp_path}"')
    with pytest.raises(ConfigError, match=rf"{tmp_path}/ca.pem is missing.*team certs {tmp_path}"):
        session_security(team, "console")
    make_certificates(tmp_path, member_names(team), team=team.team)
    assert session_security(team, "console") is not None
    with pytest.raises(ConfigError, match="'stranger' is no member of team 'default'"):
        session_security(team, "stranger")
    assert session_security(load_team_config(DEFAULT_CONFIG), "console") is None  # off


def test_an_agent_named_like_a_tool_is_refused_for_its_certificate_would_be_ambiguous() -> None:
    with pytest.raises(ConfigError, match="agent 'cli' has the name of a tool's certificate"):
        members(_team("agents.cli.kind=console"))


def test_every_topic_of_the_key_space_has_its_row_of_access() -> None:
    # A key with no row is denied to everyone under mtls: adding a Topic needs its row.
    from team import access

    rows = {row.key for row in access.KEY_SPACE}
    for topic in keys.ALL_TOPICS:
        suffix = topic.suffix
        if suffix.startswith("local/"):
            suffix = suffix.replace("local/", "<m>/", 1)
        suffix = suffix.replace("cam/local/", "cam/<m>/")
        assert suffix in rows, f"{topic.suffix}: no row in team/access.py KEY_SPACE"
