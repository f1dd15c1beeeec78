"""A clean stop stays clean on a busy machine: every agent exits 0, promptly.

The machine is loaded with one busy-loop process per core beside the team, as
a laptop running other work would be. An agent that has closed cleanly ends
its process at once (team.agent.exit_promptly) instead of paying the
interpreter's teardown, which under load outlived the stop deadline and
turned every normal stop into exit 1.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from team.config import DEFAULT_CONFIG
from tests.conftest import FIXTURES, free_port
from tests.team.harness import start_team

BUSY_LOOP = "while True: pass"


@pytest.fixture
def cpu_load() -> Iterator[list[subprocess.Popen[bytes]]]:
    """One busy-loop process per core, for as long as the test runs."""
    hogs = [
        subprocess.Popen([sys.executable, "-c", BUSY_LOOP], start_new_session=True)
        for _ in range(os.cpu_count() or 1)
    ]
    yield hogs
    for hog in hogs:
        os.killpg(hog.pid, signal.SIGKILL)
        hog.wait()


def stop_once(config: Path, tmp_path: Path, env: dict[str, str], agents: int) -> None:
    """`team up`, every agent announced, Ctrl-C: the launcher and every agent exit 0."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    # The load slows the start too (torch, the models, WordNet at a fraction of a core):
    # the ready timeout must not end the run before the stop it is about.
    team = start_team(config, tmp_path, free_port(), env, "--set", "launcher.ready_timeout_s=400")
    try:
        team.wait_for(f"all {agents} agents announced themselves", timeout=420)
        team.wait_for("[status]", start=len(team.lines))  # the team ran a status period
        code = team.stop(timeout=30)
    finally:
        team.stop()
    output = team.output()
    assert code == 0, output[-4000:]
    assert "all agents stopped cleanly" in output
    assert "Timeout" not in output  # no stop watchdog fired
    for name in _agent_names(config):
        assert f"| agent {name} stopped" in output, output[-4000:]


def _agent_names(config: Path) -> list[str]:
    from team.config import load_team_config

    return [n for n, spec in load_team_config(config).agents.items() if spec.enabled]


def test_the_test_team_stops_cleanly_under_cpu_load(
    cpu_load: list[subprocess.Popen[bytes]], tmp_path: Path, child_env: dict[str, str]
) -> None:
    for round_ in range(3):
        stop_once(FIXTURES / "test_team.toml", tmp_path / str(round_), child_env, agents=2)


@pytest.mark.slow  # ten starts of the whole team on a loaded machine: several minutes
def test_the_default_team_stops_cleanly_under_cpu_load_ten_times_in_a_row(
    cpu_load: list[subprocess.Popen[bytes]], tmp_path: Path, child_env: dict[str, str]
) -> None:
    agents = len(_agent_names(DEFAULT_CONFIG))
    for round_ in range(10):
        stop_once(DEFAULT_CONFIG, tmp_path / str(round_), child_env, agents=agents)
