"""Faults the launcher must ride out (DESIGN §10): a stray SIGTERM, a takeover by a standby,
and a restart budget that a long healthy run earns back."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from team.agent import EXIT_TERMINATED
from team.config import AgentSpec, load_team_config
from team.launcher import Child, Launcher
from tests.conftest import FIXTURES
from tests.team.harness import TeamProcess
from tests.team.test_team_up import wait_status

CONFIG = FIXTURES / "test_team.toml"


def _team(tmp_path: Path, port: int, env: dict[str, str], *extra: str) -> TeamProcess:
    endpoint = f"tcp/127.0.0.1:{port}"
    args = ["--config", str(CONFIG), "--set", f'zenoh.listen=["{endpoint}"]']
    args += ["--set", f'launcher.runs_dir="{tmp_path / "runs"}"', *extra]
    proc = TeamProcess(args, env, cwd=tmp_path)
    proc.endpoint = endpoint  # type: ignore[attr-defined]
    return proc


def _echo_pid(team: TeamProcess, env: dict[str, str], cwd: Path, not_pid: int = 0) -> int:
    status = wait_status(
        team,
        env,
        cwd,
        lambda s: "echo" in s and int(s["echo"]["pid"]) != not_pid,  # type: ignore[call-overload]
        timeout=60,
    )
    return int(status["echo"]["pid"])  # type: ignore[call-overload]


def test_an_agent_stopped_by_a_stray_sigterm_is_restarted(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = _team(tmp_path, port, child_env)
    try:
        team.wait_for("all 2 agents announced themselves")
        old = _echo_pid(team, child_env, tmp_path)
        os.kill(old, signal.SIGTERM)  # the launcher stops with SIGINT: this came from elsewhere
        team.wait_for(f"echo exited with code {EXIT_TERMINATED}")
        team.wait_for("restarting echo")
        assert _echo_pid(team, child_env, tmp_path, not_pid=old) != old
        assert team.stop() == 0, team.output()[-3000:]
    finally:
        team.stop()


def test_a_standby_takes_over_a_killed_agent_and_a_new_standby_follows(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = _team(tmp_path, port, child_env, "--set", "launcher.standby=true")
    try:
        team.wait_for("all 2 agents announced themselves")
        team.wait_for("echo | agent echo standby ready", timeout=90)
        old = _echo_pid(team, child_env, tmp_path)
        os.kill(old, signal.SIGKILL)
        at = team.wait_for("echo: its standby takes over")
        team.wait_for("agent echo standby taking over", start=at)
        assert _echo_pid(team, child_env, tmp_path, not_pid=old) != old
        team.wait_for("echo | agent echo standby ready", start=at + 1, timeout=90)
        assert team.stop() == 0, team.output()[-3000:]
    finally:
        team.stop()


def test_a_long_healthy_run_earns_back_the_restart_budget_and_the_backoff() -> None:
    team = load_team_config(CONFIG, ["launcher.max_restarts=1", "launcher.healthy_after_s=30"])
    launcher = Launcher(team, config_path=str(CONFIG), run_dir=Path("/nonexistent"))
    launcher.say = lambda text: None  # type: ignore[method-assign]
    child = Child(AgentSpec("echo", "x"), Path("/dev/null"))

    class Died:  # a process that exited with -9
        def poll(self) -> int:
            return -9

    def crash(after_s: float, now: float) -> None:
        child.started_at = now - after_s
        child.process = Died()  # type: ignore[assignment]
        launcher._supervise(child, now)

    crash(after_s=1.0, now=100.0)  # a crash right after start: one restart of one allowed
    assert (child.restarts, child.failed_for_good) == (1, False)
    crash(after_s=60.0, now=200.0)  # a minute healthy: a new fault, not a crash loop
    assert (child.restarts, child.failures_in_row, child.failed_for_good) == (1, 1, False)
    assert child.next_start == 200.0 + team.launcher.backoff_s  # the first backoff again
    crash(after_s=1.0, now=300.0)  # and now a loop: the budget is spent
    assert child.failed_for_good
