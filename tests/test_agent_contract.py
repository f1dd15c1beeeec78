"""The contract every agent keeps (like Gymnasium's check_env), run over every agent.

Each agent, started alone with `team run`: announces itself (a liveliness token
and a status queryable), survives a flood of malformed samples on every key of
the team (dropped and counted, status still answering), and stops cleanly on
SIGINT with exit code 0 within the 2 s the design allows.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from team import codec, keys
from team.config import load_team_config
from team.messages import AgentStatus, Probe
from tests.conftest import FIXTURES, free_port
from tests.team.harness import plain_session

CONTRACT_TEAM = FIXTURES / "contract_team.toml"
AGENTS = sorted(load_team_config(CONTRACT_TEAM).agents)
STARTUP_TIMEOUT_S = 120.0


def malformed(topic: keys.Topic) -> list[bytes]:
    probe = msgpack.unpackb(codec.encode(Probe(1, 1.0, b"")))
    return [
        b"\x00\xff garbage",
        msgpack.packb({**probe, "_schema": topic.type.SCHEMA}),  # right schema, wrong fields
        msgpack.packb({"_schema": topic.type.SCHEMA, "_v": 999}),  # unknown version
        msgpack.packb({**probe, "sent_wall": float("nan")}),
    ]


class Started:
    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"no {text!r} line; output:\n" + "\n".join(self.lines[-40:]))


def query_status(session: zenoh.Session, team: str, name: str) -> AgentStatus:
    for reply in session.get(keys.agent_status(team, name), timeout=3.0):
        if reply.ok is not None:
            return codec.decode_as(AgentStatus, reply.ok.payload.to_bytes())
    raise AssertionError(f"{name}: no status reply")


@pytest.mark.parametrize("name", AGENTS)
def test_agent_contract(name: str, child_env: dict[str, str], tmp_path: Path) -> None:
    team = load_team_config(CONTRACT_TEAM)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "team.cli",
            "run",
            name,
            "--config",
            str(CONTRACT_TEAM),
            "--listen",
            endpoint,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=child_env,
        cwd=tmp_path,
        start_new_session=True,
    )
    agent = Started(proc)
    try:
        agent.wait_line(f"agent {name} (", STARTUP_TIMEOUT_S)
        session = plain_session(endpoint)
        try:
            alive = [
                str(r.ok.key_expr)
                for r in session.liveliness().get(keys.agent_token(team.team, name), timeout=3.0)
                if r.ok is not None
            ]
            assert alive == [keys.agent_token(team.team, name)]
            assert query_status(session, team.team, name).state == "running"

            for topic in keys.ALL_TOPICS:
                publisher = session.declare_publisher(
                    keys.key(team.team, topic), congestion_control=zenoh.CongestionControl.BLOCK
                )
                for payload in malformed(topic) * 5:
                    publisher.put(payload)
                publisher.undeclare()
            time.sleep(1.0)
            status = query_status(session, team.team, name)
            assert status.state == "running"
            assert status.counters.get("step_errors", 0) == 0, status
            # an agent subscribed to any team topic got the bad payloads and must count them
            flooded = {f"in:{topic.suffix}" for topic in keys.ALL_TOPICS}
            if flooded & set(status.rates_hz) or status.counters.get("dropped"):
                assert status.counters.get("dropped_malformed", 0) > 0, status.counters
        finally:
            session.close()
        assert proc.poll() is None, "the agent died under bad input"
        started_stop = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=10)
        stop_s = time.monotonic() - started_stop
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        agent.reader.join(timeout=5)
        if proc.stdout is not None:
            proc.stdout.close()
    assert code == 0, "\n".join(agent.lines[-30:])
    assert stop_s < 2.5, f"stopping took {stop_s:.2f} s"
    assert any(f"agent {name} stopped" in line for line in agent.lines)
