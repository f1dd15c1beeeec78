"""Outside tools see the whole team at once through the endpoint the team gives out.

A plain zenoh-python session, in its default peer mode or in client mode,
connects to the launcher's endpoint and asks at once: it gets every agent's
liveliness token and status. The launcher's session is a Zenoh router, so it
answers for every agent connected to it; a peer alone only sees the peers
gossip has connected it to by the time it asks.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from team import codec, keys
from team.messages import AgentStatus
from tests.conftest import FIXTURES, free_port
from tests.team.harness import TeamProcess, start_team

CONFIG = FIXTURES / "test_team.toml"
AGENTS = {"pinger", "echo"}
FRESH_TRIES = 5


@pytest.fixture(scope="module")
def running_team(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[TeamProcess]:
    import os

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    repo = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [repo, env.get("PYTHONPATH")]))
    team = start_team(CONFIG, tmp_path_factory.mktemp("outside"), free_port(), env)
    try:
        team.wait_for("all 2 agents announced themselves")
        yield team
    finally:
        assert team.stop() == 0, team.output()


def outside_session(endpoint: str, mode: str) -> zenoh.Session:
    """A session as a tool would open one: its defaults, one endpoint to connect to."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


@pytest.mark.parametrize("mode", ["peer", "client"])
def test_a_fresh_session_sees_every_agent_and_its_status_at_once(
    running_team: TeamProcess, mode: str
) -> None:
    for _ in range(FRESH_TRIES):
        with outside_session(running_team.endpoint, mode) as session:
            tokens = {
                str(r.ok.key_expr)
                for r in session.liveliness().get(keys.agent_token("test", "*"), timeout=1.0)
                if r.ok is not None
            }
            statuses = {
                codec.decode_as(AgentStatus, r.ok.payload.to_bytes()).name
                for r in session.get(f"{keys.prefix('test')}/agents/*/status", timeout=1.0)
                if r.ok is not None
            }
        assert tokens == {keys.agent_token("test", n) for n in AGENTS}, mode
        assert statuses == AGENTS, mode
