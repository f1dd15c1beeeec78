"""Mutual TLS and the access rules between real processes over Zenoh (DESIGN §10).

Each test makes its team's certificates in its own tmp dir (`team certs`), runs
`team up` with `zenoh.security = "mtls"` and talks to the team as its members
and as strangers would: with no certificate, with one from another CA, with one
of the team's CA for a name that is no member, and with the certificates of
members that may or may not do what they try.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh

from team import codec, keys
from team.access import CLI
from team.bus import Bus, UnreachableError, zenoh_config
from team.config import DEFAULT_CONFIG, TeamConfig, ZenohConfig, load_team_config
from team.messages import LocalBaseCommand, SimTruth, WorkerCommand, WorkerState
from team.security import SessionSecurity, make_certificates, session_security
from tests.conftest import FIXTURES
from tests.team.harness import (
    TeamProcess,
    make_team_certs,
    member_session,
    mtls_overrides,
    start_team,
    team_status,
)

TEST_TEAM = FIXTURES / "test_team.toml"
SECURE_TEAM = FIXTURES / "secure_team.toml"


def _wait(check: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = check()
        if result:
            return result
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}")


def _status(team: TeamProcess, certs: Path, env: dict[str, str], cwd: Path) -> dict[str, Any]:
    return team_status(TEST_TEAM, team.endpoint, env, cwd, *mtls_overrides(certs))


def _stranger_config(endpoint: str, how: str, certs: Path, other: Path) -> zenoh.Config:
    """A session that tries to join the team without a certificate of its CA."""
    address = endpoint.partition("/")[2]
    if how == "no TLS":
        return zenoh_config(ZenohConfig(shared_memory=False), connect=(endpoint,))
    if how == "TLS, no certificate":
        conf = zenoh_config(ZenohConfig(shared_memory=False), connect=(f"tls/{address}",))
        conf.insert_json5(
            "transport/link/tls/root_ca_certificate", json.dumps(str(certs / "ca.pem"))
        )
        return conf
    assert how == "another CA's certificate"
    settings = ZenohConfig(shared_memory=False, security="mtls")
    security = SessionSecurity(CLI, other / "ca.pem", other / "cli.pem", other / "cli.key", {})
    return zenoh_config(settings, connect=(endpoint,), security=security)


def test_the_test_team_runs_under_mtls_and_refuses_who_has_no_team_certificate(
    tmp_path: Path, port: int, child_env: dict[str, str], team_cmd: list[str]
) -> None:
    certs, other = tmp_path / "certs", tmp_path / "other-ca"
    made = subprocess.run(
        [*team_cmd, "certs", str(certs), "--config", str(TEST_TEAM)],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=60,
    )
    assert made.returncode == 0, made.stderr
    make_certificates(other, ["cli", "pinger"], team="test")  # the same names, another CA
    make_certificates(certs, ["intruder"], team="test")  # the team's CA, no member's name
    team = start_team(TEST_TEAM, tmp_path, port, child_env, *mtls_overrides(certs))
    strangers: list[zenoh.Session] = []
    tools: list[subprocess.Popen[str]] = []
    try:
        team.wait_for("all 2 agents announced themselves")
        status = _wait(
            lambda: (
                (s := _status(team, certs, child_env, tmp_path))
                and int(s.get("pinger", {}).get("info", {}).get("pongs", 0)) > 10
                and s
            ),
            30,
            "pongs under mtls",
        )
        assert int(status["echo"]["info"]["echoed"]) > 10

        # A stranger's own tool says it cannot join, in one line; an agent of another CA
        # keeps trying and says so once. (Run side by side: each waits out a timeout.)
        def team_cli(*args: str) -> subprocess.Popen[str]:
            tool = subprocess.Popen(
                [*team_cmd, *args, "--config", str(TEST_TEAM), "--connect", team.endpoint],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env,
            )  # fmt: skip
            tools.append(tool)
            return tool

        refused = team_cli("status")
        other_ca = team_cli("status", *mtls_overrides(other))
        outsider = team_cli("run", "pinger", "--duration", "7", *mtls_overrides(other))
        tls_endpoint = team.endpoint.replace("tcp/", "tls/")

        # Strangers that keep trying: what they publish reaches no agent, they hear nothing.
        heard: list[str] = []
        hows = ("no TLS", "TLS, no certificate", "another CA's certificate")
        for how in hows:
            strangers.append(zenoh.open(_stranger_config(team.endpoint, how, certs, other)))
        intruder = SessionSecurity(
            "intruder", certs / "ca.pem", certs / "intruder.pem", certs / "intruder.key", {}
        )
        settings = ZenohConfig(shared_memory=False, security="mtls")
        strangers.append(
            zenoh.open(zenoh_config(settings, connect=(team.endpoint,), security=intruder))
        )
        for session in strangers:
            session.declare_subscriber(
                "team/**",
                lambda s: heard.append(str(s.key_expr)),
                allowed_origin=zenoh.Locality.REMOTE,  # not its own puts
            )
        time.sleep(1.0)
        for _ in range(20):
            for session in strangers:
                session.put("team/test/test/ping", b"\x93not a probe")
                session.put("team/test/test/pong", b"\x93not a probe")
            time.sleep(0.05)
        time.sleep(1.0)
        status = _status(team, certs, child_env, tmp_path)
        for name in ("pinger", "echo"):
            assert status[name]["counters"].get("dropped", 0) == 0, status[name]["counters"]
        assert heard == []
        # the first three never got a link; the intruder did (the team's CA signed its
        # certificate) but no rule names it: default deny
        # (the launcher is a router: a link to it shows among the routers)
        linked = [len(s.info.peers_zid()) + len(s.info.routers_zid()) > 0 for s in strangers]
        assert linked == [False, False, False, True]

        _out, err = refused.communicate(timeout=60)
        assert refused.returncode == 1
        assert err.strip().splitlines() == [
            f"team status: cannot join the team at {team.endpoint}: no team there, "
            'or it runs with zenoh.security = "mtls" (ZError)'
        ]
        _out, err = other_ca.communicate(timeout=60)
        assert other_ca.returncode == 1
        assert f"cannot join the team at {tls_endpoint}: no team there, or it refused" in err
        _out, err = outsider.communicate(timeout=60)
        assert outsider.returncode == 0, err
        assert (
            f"cannot join the team at {tls_endpoint}: no team there, or it refused "
            f"{other / 'pinger.pem'} (a certificate of another CA, or the team runs "
            "without mtls); still trying"
        ) in err

        # The team's own tools, with their certificate: `team echo` through a wildcard.
        echoed = subprocess.run(
            [
                *team_cmd, "echo", "test/**", "--count", "4", "--timeout", "20",
                "--config", str(TEST_TEAM), "--connect", team.endpoint, *mtls_overrides(certs),
            ],
            capture_output=True, text=True, env=child_env, timeout=60,
        )  # fmt: skip
        assert echoed.returncode == 0, echoed.stderr
        assert {json.loads(line)["key"] for line in echoed.stdout.splitlines()} == {
            "team/test/test/ping",
            "team/test/test/pong",
        }
    finally:
        for session in strangers:
            session.close()
        for tool in tools:
            if tool.poll() is None:
                tool.kill()
                tool.communicate()
        code = team.stop()
    assert code == 0, team.output()[-3000:]
    assert "all agents stopped cleanly" in team.output()


class TruthWatch:
    """The ground truth, as the evaluation's certificate lets it be read."""

    def __init__(self, team: TeamConfig, endpoint: str) -> None:
        self.session = member_session(team, "evaluation", endpoint)
        self.lock = threading.Lock()
        self.latest: SimTruth | None = None
        key = keys.key(team.team, keys.SIM_TRUTH)
        self.sub = self.session.declare_subscriber(key, self._on_truth)

    def _on_truth(self, sample: zenoh.Sample) -> None:
        truth = codec.decode_as(SimTruth, sample.payload.to_bytes())
        with self.lock:
            self.latest = truth

    def poses(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        with self.lock:
            assert self.latest is not None, "no ground truth"
            return self.latest.robot_pose, self.latest.local_pose

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def _drive(team: TeamConfig, name: str, endpoint: str, seconds: float) -> dict[str, int]:
    """Member `name` puts motion commands on P/worker/cmd and P/local/base/cmd for a while."""
    security = session_security(team, name)
    with Bus(team.team, team.zenoh, connect=(endpoint,), security=security) as bus:
        worker = bus.publisher(keys.WORKER_CMD)
        base = bus.publisher(keys.LOCAL_BASE_CMD)
        time.sleep(1.0)  # meet the peers gossip names
        end, seq = time.monotonic() + seconds, 0
        while time.monotonic() < end:
            seq += 1
            worker.put(WorkerCommand(seq, time.time(), 0.3, 0.0, [], 0.0, source=name))
            base.put(LocalBaseCommand(seq, time.time(), "twist", (0.3, 0.0, 0.0), source=name))
            time.sleep(0.03)
        return bus.stats.snapshot()[1]


def _moved(before: tuple[float, float, float], after: tuple[float, float, float]) -> float:
    return math.hypot(after[0] - before[0], after[1] - before[1])


def test_only_the_operators_certificate_moves_the_working_robot(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    certs = tmp_path / "certs"
    team_config = make_team_certs(SECURE_TEAM, certs)
    endpoint = f"tcp/127.0.0.1:{port}"
    team = start_team(SECURE_TEAM, tmp_path, port, child_env, *mtls_overrides(certs))
    watch: TruthWatch | None = None
    try:
        team.wait_for("all 1 agents announced themselves", timeout=90)
        watch = TruthWatch(team_config, endpoint)
        _wait(lambda: watch.latest is not None, 20, "the ground truth")  # type: ignore[union-attr]
        robot, local = watch.poses()
        # The console may read the truth but not drive: its puts match no subscriber
        # (the simulator tells its subscription only to who may put there).
        counters = _drive(team_config, "console", endpoint, 2.0)
        assert counters["puts_unheard"] == counters["published"] > 50
        time.sleep(0.5)
        robot_after, local_after = watch.poses()
        assert _moved(robot, robot_after) < 0.005 and _moved(local, local_after) < 0.005
        # The operator's certificate, the same commands: the working robot drives.
        counters = _drive(team_config, "operator", endpoint, 2.0)
        assert counters.get("puts_unheard", 0) < 10  # the first, before the peers met
        time.sleep(0.3)
        moved = _moved(robot_after, watch.poses()[0])
        assert moved > 0.2, moved  # 0.3 m/s for about 2 s
    finally:
        if watch is not None:
            watch.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]


def test_a_session_drops_what_a_neighbour_may_not_put_even_when_it_listens_to_everything(
    tmp_path: Path, port: int
) -> None:
    # The second layer. A peer controls its own config: these two show their team
    # certificates but apply no rules of their own, and the simulator's session
    # subscribes to the whole key space (a wildcard is told to everyone), so the
    # console's publisher matches and sends. The simulator's ingress rules must still
    # drop what the console may not put.
    team = make_team_certs(DEFAULT_CONFIG, tmp_path / "certs")
    endpoint = f"tcp/127.0.0.1:{port}"
    settings = dataclasses.replace(team.zenoh, shared_memory=False)
    simulator = zenoh.open(
        zenoh_config(settings, listen=(endpoint,), security=session_security(team, "worker_sim"))
    )
    got: list[tuple[str, bytes]] = []
    simulator.declare_subscriber(
        "team/default/**",
        lambda s: got.append((str(s.key_expr), s.payload.to_bytes())),
        allowed_origin=zenoh.Locality.REMOTE,
    )
    console, operator = (
        zenoh.open(
            zenoh_config(
                settings,
                connect=(endpoint,),
                security=dataclasses.replace(
                    session_security(team, name),  # type: ignore[arg-type]
                    access_control={},
                ),
            )
        )
        for name in ("console", "operator")
    )
    try:
        publishers = {
            (who, suffix): session.declare_publisher(f"team/default/{suffix}")
            for who, session in (("console", console), ("operator", operator))
            for suffix in ("worker/cmd", "local/base/cmd", "sim/truth")
        }
        _wait(lambda: all(_matching(p) for p in publishers.values()), 10, "matching")
        for (who, suffix), publisher in publishers.items():
            publisher.put(f"{who} {suffix}".encode())
        time.sleep(1.0)
        assert sorted(payload.decode() for _key, payload in got) == [
            "operator local/base/cmd",  # the operator's override (DESIGN §2)
            "operator worker/cmd",
        ]
    finally:
        for session in (console, operator, simulator):
            session.close()


def _matching(publisher: zenoh.Publisher) -> bool:
    return bool(publisher.matching_status.matching)  # type: ignore[attr-defined]


@pytest.mark.slow
def test_the_default_team_runs_under_mtls_every_agent_gets_its_inputs_and_stops_cleanly(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    certs = tmp_path / "certs"
    make_team_certs(DEFAULT_CONFIG, certs)
    team = start_team(DEFAULT_CONFIG, tmp_path, port, child_env, *mtls_overrides(certs))
    try:
        team.wait_for("all 5 agents announced themselves", timeout=180)
        team.wait_for("warning GREEN", timeout=120)
        first_roi = team.wait_for("| ROI #", timeout=60)

        def fed() -> dict[str, Any] | None:
            status = team_status(
                DEFAULT_CONFIG, team.endpoint, child_env, tmp_path, *mtls_overrides(certs)
            )
            if set(status) != {"worker_sim", "operator", "wide_view", "local_view", "console"}:
                return None
            published = {
                k[4:] for s in status.values() for k, v in s["rates_hz"].items() if k[:4] == "out:"
            }
            # every subscription an agent declared, on a key some agent publishes, is fed
            starved = [
                (name, k)
                for name, s in status.items()
                for k, v in s["rates_hz"].items()
                if k.startswith("in:") and k[3:] in published and v <= 0
            ]
            return None if starved else status

        status = _wait(fed, 60, "every agent's inputs flowing under mtls")
        assert status["local_view"]["info"]["mode"] == "merged"  # the wide view's ROI arrived
        assert status["console"]["rates_hz"]["in:sim/truth"] > 0
        assert "in:sim/truth" not in status["wide_view"]["rates_hz"]
        team.wait_for("| ROI #", start=first_roi + 1, timeout=30)
    finally:
        code = team.stop(timeout=30)
    assert code == 0, team.output()[-3000:]
    assert "all agents stopped cleanly" in team.output()


def test_a_tool_with_no_certificate_for_mtls_says_how_to_make_one(
    tmp_path: Path, child_env: dict[str, str], team_cmd: list[str]
) -> None:
    proc = subprocess.run(
        [*team_cmd, "status", "--config", str(TEST_TEAM), *mtls_overrides(tmp_path / "none")],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "ca.pem is missing: make the team's certificates with `team certs" in proc.stderr


def test_a_bus_under_mtls_that_nobody_lets_in_raises_one_clear_error(tmp_path: Path) -> None:
    team = make_team_certs(TEST_TEAM, tmp_path / "certs")
    from tests.conftest import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(UnreachableError, match=r"cannot join the team at tls/127\.0\.0\.1:"):
        Bus(
            team.team,
            team.zenoh,
            connect=(endpoint,),
            security=session_security(team, CLI),
            connect_timeout_s=1.0,
        )


def test_the_bus_bench_runs_its_cases_through_mtls(tmp_path: Path) -> None:
    from lab.bench import bus as bench

    make_certificates(tmp_path, [bench.BENCH_SENDER, bench.BENCH_RECEIVER], team="bench")
    report = bench._run_pair("4KB", 40, False, tmp_path)
    for kind in ("raw", "typed"):
        # every spaced sample and the burst arrived, through TLS and the bench's own rules
        assert report[kind]["received"] == bench.WARMUP + 40 + 40, report
        assert report[kind]["p50_us"] > 0
    assert report["receiver_counters"].get("dropped", 0) == 0


def test_team_teleop_drives_the_worker_with_its_own_certificate(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    from tests.teleop.test_terminal import TEAM, PtyTeleop

    certs = tmp_path / "certs"
    make_team_certs(DEFAULT_CONFIG, certs)
    site = load_team_config(DEFAULT_CONFIG, [f'team="{TEAM}"', *mtls_overrides(certs)[1::2]])
    endpoint = f"tcp/127.0.0.1:{port}"
    settings = dataclasses.replace(site.zenoh, shared_memory=False)
    simulator = Bus(
        TEAM, settings, listen=(endpoint,), security=session_security(site, "worker_sim")
    )
    commands: list[WorkerCommand] = []
    simulator.subscribe(keys.WORKER_CMD, on_message=commands.append)
    states = simulator.publisher(keys.WORKER_STATE)
    teleop = PtyTeleop(endpoint, child_env, *mtls_overrides(certs))
    try:
        teleop.wait_output("teleop ready", timeout=60)

        def fed() -> bool:  # the teleop drives once it has heard the robot's state
            states.put(
                WorkerState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), [0.0] * 4, 0.0, False, False)
            )
            return len(commands) > 5

        _wait(fed, 20, "the teleop's commands under mtls")
        assert {c.source for c in commands} == {"teleop"}
        teleop.type(b"q")
        assert teleop.proc.wait(timeout=20) == 0, teleop.output.decode(errors="replace")
    finally:
        teleop.close()
        simulator.close()
