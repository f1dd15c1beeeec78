"""`team up` with the test team: real processes over Zenoh peer mode on loopback."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import msgpack
import pytest

from tests.conftest import FIXTURES
from tests.team.harness import TeamProcess, pid_alive, plain_session, team_status

CONFIG = FIXTURES / "test_team.toml"


@pytest.fixture
def team(tmp_path: Path, port: int, child_env: dict[str, str]):  # type: ignore[no-untyped-def]
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = TeamProcess(
        [
            "--config",
            str(CONFIG),
            "--set",
            f'zenoh.listen=["{endpoint}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path / "runs"}"',
        ],
        child_env,
        cwd=tmp_path,
    )
    proc.endpoint = endpoint  # type: ignore[attr-defined]
    yield proc
    proc.stop()


def wait_status(team: TeamProcess, env: dict[str, str], cwd: Path, ok, timeout: float = 30.0):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    status = {}
    while time.monotonic() < deadline:
        status = team_status(CONFIG, team.endpoint, env, cwd)  # type: ignore[attr-defined]
        if ok(status):
            return status
        time.sleep(0.5)
    raise AssertionError(f"status never satisfied the check: {status}")


def test_agents_start_exchange_messages_report_status_and_stop_on_sigint(
    team: TeamProcess, child_env: dict[str, str], tmp_path: Path
) -> None:
    team.wait_for("all 2 agents announced themselves")
    status = wait_status(
        team,
        child_env,
        tmp_path,
        lambda s: (
            {"pinger", "echo"} <= set(s)
            and int(s["pinger"]["info"]["pongs"]) > 10  # type: ignore[index]
            and int(s["echo"]["info"]["echoed"]) > 10
        ),  # type: ignore[index]
    )
    pids = [int(status[n]["pid"]) for n in ("pinger", "echo")]  # type: ignore[call-overload]
    assert status["pinger"]["rates_hz"]["out:test/ping"] > 5  # type: ignore[index]
    assert status["echo"]["counters"]["received"] > 10  # type: ignore[index]

    # A plain zenoh-python subscriber sees the team's samples; plain msgpack decodes them.
    session = plain_session(team.endpoint)  # type: ignore[attr-defined]
    samples: list[bytes] = []
    sub = session.declare_subscriber("team/test/**", lambda s: samples.append(s.payload.to_bytes()))
    time.sleep(1.5)
    sub.undeclare()
    session.close()
    assert len(samples) > 10
    schemas = {msgpack.unpackb(p)["_schema"] for p in samples}
    assert schemas == {"probe"}

    code = team.stop()
    assert code == 0, team.output()
    assert "all agents stopped cleanly" in team.output()
    assert not any(pid_alive(p) for p in pids)
    logs = list((tmp_path / "runs").glob("*/logs/pinger.log"))
    assert logs and "agent pinger (tests.fixtures.agents:Pinger) running" in logs[0].read_text()
    assert "    pinger | agent pinger stopped" in team.output()


def test_killed_agent_is_restarted_under_on_failure(
    team: TeamProcess, child_env: dict[str, str], tmp_path: Path
) -> None:
    team.wait_for("all 2 agents announced themselves")
    status = wait_status(team, child_env, tmp_path, lambda s: "echo" in s)
    old_pid = int(status["echo"]["pid"])  # type: ignore[call-overload]
    os.kill(old_pid, signal.SIGKILL)
    team.wait_for("exited with code -9")
    team.wait_for("restarting echo")
    status = wait_status(
        team,
        child_env,
        tmp_path,
        lambda s: (
            "echo" in s
            and int(s["echo"]["pid"]) != old_pid  # type: ignore[call-overload]
            and int(s["echo"]["info"]["echoed"]) > 0
        ),  # type: ignore[index]
    )
    assert team.stop() == 0


def test_launcher_refuses_an_endpoint_in_use(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    import socket

    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", port))
        blocker.listen()
        proc = TeamProcess(
            [
                "--config",
                str(CONFIG),
                "--set",
                f'zenoh.listen=["tcp/127.0.0.1:{port}"]',
                "--set",
                f'launcher.runs_dir="{tmp_path}"',
                "--duration",
                "5",
            ],
            child_env,
            cwd=tmp_path,
        )
        code = proc.proc.wait(timeout=30)
        proc.stop()
    assert code == 2
    assert f"cannot listen on tcp/127.0.0.1:{port}" in proc.output()


def test_duration_stops_everything_cleanly(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    proc = TeamProcess(
        [
            "--config",
            str(CONFIG),
            "--set",
            f'zenoh.listen=["tcp/127.0.0.1:{port}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path}"',
            "--duration",
            "4",
        ],
        child_env,
        cwd=tmp_path,
    )
    assert proc.proc.wait(timeout=40) == 0, proc.output()
    proc.stop()
    assert "4 s elapsed: stopping" in proc.output()


def test_a_stop_that_hangs_with_the_gil_held_still_ends_in_time_and_says_where(
    tmp_path: Path, port: int, child_env: dict[str, str], team_cmd: list[str]
) -> None:
    proc = subprocess.Popen(
        [
            *team_cmd,
            "run",
            "wedged",
            "--config",
            str(FIXTURES / "wedged_team.toml"),
            "--listen",
            f"tcp/127.0.0.1:{port}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=child_env,
        cwd=tmp_path,
    )
    try:
        assert proc.stdout is not None
        assert "running" in proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        asked = time.monotonic()
        _out, err = proc.communicate(timeout=20)
        took = time.monotonic() - asked
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert took < 2.0 + 1.5, f"stop took {took:.1f} s"
    assert "Timeout" in err and "teardown" in err, err  # faulthandler's dump of the stacks
