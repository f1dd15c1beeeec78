"""The first episode waits for the team file's monitors (`hold_until_monitors`).

The simulator runs alone (`team run worker_sim`), over real Zenoh; the test plays the
monitor's part by declaring its liveliness token, as the wide view does once it is set up.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from team import codec, keys
from team.config import load_team_config
from team.launcher import Launcher
from team.messages import SimClock
from tests.team.harness import TeamProcess, plain_session

CONFIG = Path(__file__).with_name("hold_team.toml")
TEAM = "holdtest"


def _run_sim(tmp_path: Path, port: int, env: dict[str, str], *extra: str) -> TeamProcess:
    endpoint = f"tcp/127.0.0.1:{port}"
    args = ["worker_sim", "--config", str(CONFIG), "--listen", endpoint, *extra]
    return TeamProcess(args, env, cwd=tmp_path, endpoint=endpoint, command="run")


class Clock:
    """The latest sim time heard on P/sim/clock, and when it first passed zero."""

    def __init__(self) -> None:
        self.latest = -1.0
        self.started_wall: float | None = None
        self.lock = threading.Lock()

    def on_sample(self, sample: object) -> None:
        clock = codec.decode_as(SimClock, sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self.lock:
            self.latest = clock.stamp
            if clock.stamp > 0 and self.started_wall is None:
                self.started_wall = time.monotonic()


def test_the_first_episode_waits_until_the_monitors_announce(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    sim = _run_sim(
        tmp_path, port, child_env, "--set", "agents.worker_sim.settings.hold_until_monitors=true"
    )
    session = None
    try:
        sim.wait_for("agent worker_sim (worker_sim) running", timeout=90)
        session = plain_session(sim.endpoint)
        clock = Clock()
        sub = session.declare_subscriber(keys.key(TEAM, keys.SIM_CLOCK), clock.on_sample)
        time.sleep(2.0)
        assert clock.started_wall is None, "the episode started before its monitor announced"
        announced = time.monotonic()
        token = session.liveliness().declare_token(keys.agent_token(TEAM, "wide_view"))
        deadline = time.monotonic() + 15
        while clock.started_wall is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert clock.started_wall is not None, "the episode never started"
        assert clock.started_wall - announced < 5.0
        token.undeclare()
        sub.undeclare()
        assert sim.stop() == 0
        assert "every monitor announced itself" in sim.output()
    finally:
        if session is not None:
            session.close()
        sim.stop()


def test_a_simulator_run_alone_does_not_wait(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    sim = _run_sim(tmp_path, port, child_env)
    session = None
    try:
        sim.wait_for("agent worker_sim (worker_sim) running", timeout=90)
        session = plain_session(sim.endpoint)
        clock = Clock()
        sub = session.declare_subscriber(keys.key(TEAM, keys.SIM_CLOCK), clock.on_sample)
        deadline = time.monotonic() + 15
        while clock.started_wall is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert clock.started_wall is not None, "a simulator alone must play at once"
        sub.undeclare()
    finally:
        if session is not None:
            session.close()
        sim.stop()


def test_team_up_turns_the_hold_on_for_the_simulator_only() -> None:
    team = load_team_config(CONFIG)
    launcher = Launcher(team, config_path=str(CONFIG), run_dir=Path("unused"))
    hold = "agents.worker_sim.settings.hold_until_monitors=true"
    assert hold in launcher._command(team.agents["worker_sim"])
    assert not any("hold_until" in arg for arg in launcher._command(team.agents["wide_view"]))
