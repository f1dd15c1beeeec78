"""A bad start is refused at once: checked before any agent starts, or stopped at once.

Everything `team up` can check before it starts anything (the scenario, every
agent's settings, the model files) is refused in one paragraph with exit 2,
starting no agent. An agent that refuses to start for a reason a restart cannot
fix (a configuration fault, exit code 3) stops the team at once, its reason the
last line.

The time is checked as CPU time of the refusing process (what the check costs,
whatever else loads the machine) against the 2 s budget, and as wall time
loosely.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from team.agent import EXIT_CONFIG_ERROR
from tests.conftest import FIXTURES, free_port
from tests.team.harness import start_team

BUDGET_S = 2.0


def team_up(tmp_path: Path, env: dict[str, str], *args: str) -> tuple[int, str, float, float]:
    """`team up` of the default team with `args`: exit code, output, CPU s, wall s."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "team.cli",
            "up",
            "--set",
            f'zenoh.listen=["tcp/127.0.0.1:{free_port()}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path / "runs"}"',
            "--duration",
            "5",
            *args,
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return proc.returncode, proc.stdout + proc.stderr, cpu, wall


def assert_refused_before_starting(
    code: int, output: str, cpu: float, wall: float, tmp_path: Path
) -> None:
    assert code == 2, output
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output  # one paragraph
    assert "[team] started" not in output
    assert not list((tmp_path / "runs").glob("*/logs/*.log"))  # no agent ever ran
    assert cpu < BUDGET_S, f"the refusal cost {cpu:.2f} s of CPU"
    assert wall < 5 * BUDGET_S, f"the refusal took {wall:.1f} s"


def test_an_unknown_scenario_is_refused_before_any_agent_starts(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    code, output, cpu, wall = team_up(tmp_path, child_env, "--scenario", "nosuch")
    assert_refused_before_starting(code, output, cpu, wall, tmp_path)
    assert "nosuch.toml: no such scenario file (known: avoidance" in output
    assert "worker_sim:" in output and "operator:" in output  # both agents that play it


def test_a_bad_agent_setting_is_refused_before_any_agent_starts(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    code, output, cpu, wall = team_up(
        tmp_path, child_env, "--set", "agents.local_view.settings.rate_hz=-1"
    )
    assert_refused_before_starting(code, output, cpu, wall, tmp_path)
    assert "agents.local_view.settings" in output and "rate_hz" in output


def test_a_missing_model_file_is_refused_before_any_agent_starts(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    models = tmp_path / "models"
    models.mkdir()
    (models / "classifier.pt").write_bytes(b"")
    (models / "classifier.json").write_text("{}")
    code, output, cpu, wall = team_up(
        tmp_path, child_env, "--set", f'agents.wide_view.settings.model_dir="{models}"'
    )
    assert_refused_before_starting(code, output, cpu, wall, tmp_path)
    assert f"wide_view: model file missing: {models / 'detector.pt'}" in output
    assert "team train detector" in output and "team train situation" in output
    assert str(models / "classifier.pt") not in output  # only what is missing is named


def test_an_agent_refusing_for_a_configuration_fault_stops_the_team_at_once(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    team = start_team(FIXTURES / "refusing_team.toml", tmp_path, free_port(), child_env)
    try:
        code = team.proc.wait(timeout=60)
    finally:
        team.stop()
    output = team.output()
    assert code == 2, output
    assert f"refuser exited with code {EXIT_CONFIG_ERROR}" in output
    assert "restarting refuser" not in output  # a restart would refuse again
    assert team.lines[-1] == (
        "[team] refuser refused to start: no such gizmo 'nosuch' (known: left, right)"
    ), output
    assert "not announced after the ready timeout" not in output


@pytest.mark.parametrize("exc", ["ConfigError", "RuntimeError"])
def test_a_refusal_s_exit_code_says_whether_a_restart_can_fix_it(exc: str) -> None:
    from team.agent import EXIT_REFUSED, refusal_exit_code
    from team.config import ConfigError

    error = ConfigError("bad") if exc == "ConfigError" else RuntimeError("port busy")
    expected = EXIT_CONFIG_ERROR if exc == "ConfigError" else EXIT_REFUSED
    assert refusal_exit_code(error) == expected
