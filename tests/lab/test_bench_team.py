"""`team bench team`'s arithmetic on hand-made status snapshots, and its /proc readers."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from lab.bench.team import Snapshot, Window, bench_team, cpu_seconds, rss_mb, summarise
from team.config import load_team_config
from team.messages import AgentStatus
from tests.conftest import FIXTURES


def _status(name: str, kind: str, *, steps: int, info: dict[str, str]) -> AgentStatus:
    return AgentStatus(
        name=name,
        kind=kind,
        host="h",
        pid=1,
        version="0",
        state="running",
        uptime_s=1.0,
        rates_hz={},
        counters={"loop_steps": steps},
        sections_ms={"perceive": 12.5},
        info=info,
    )


def test_rates_cores_and_dropped_frames_over_the_window() -> None:
    team = load_team_config()
    window = Window()
    # 10 s window: the simulator renders 150 wide and 150 local frames; the wide view
    # answers 147 of them (2 % dropped), the local view looks at 120 (20 % dropped).
    window.start = {
        "worker_sim": Snapshot(
            100.0,
            5.0,
            180.0,
            _status("worker_sim", "worker_sim", steps=0, info={"frames": "local:10, wide:10"}),
        ),
        "wide_view": Snapshot(
            100.0, 2.0, 600.0, _status("wide_view", "wide_view", steps=0, info={"frames": "3"})
        ),
        "local_view": Snapshot(
            100.0, 1.0, 600.0, _status("local_view", "local_view", steps=0, info={"frames": "5"})
        ),
    }
    window.end = {
        "worker_sim": Snapshot(
            110.0,
            8.0,
            181.0,
            _status("worker_sim", "worker_sim", steps=300, info={"frames": "local:160, wide:160"}),
        ),
        "wide_view": Snapshot(
            110.0, 6.5, 610.0, _status("wide_view", "wide_view", steps=900, info={"frames": "150"})
        ),
        "local_view": Snapshot(
            110.0,
            3.0,
            620.0,
            _status("local_view", "local_view", steps=200, info={"frames": "125"}),
        ),
    }
    agents = summarise(window, team)
    assert agents["worker_sim"]["cpu_cores"] == 0.3  # 3 CPU s over 10 s
    assert agents["worker_sim"]["rate_hz"] == 30.0  # 300 steps over 10 s
    assert agents["worker_sim"]["configured_rate_hz"] == 30.0  # control_hz x real time
    assert agents["wide_view"]["frames_dropped_frac"] == 0.02  # 1 - 147/150
    assert agents["wide_view"]["rate_hz"] == 14.7  # frames answered per second
    assert agents["wide_view"]["configured_rate_hz"] == 15.0  # the wide camera's rate
    assert agents["local_view"]["frames_dropped_frac"] == 0.2  # 1 - 120/150
    assert agents["local_view"]["rate_hz"] == 20.0
    assert agents["local_view"]["configured_rate_hz"] == 20.0
    assert agents["local_view"]["rss_mb"] == 620.0
    assert agents["wide_view"]["sections_ms"] == {"perceive": 12.5}


def test_proc_readers_see_this_process_work() -> None:
    before = cpu_seconds(os.getpid())
    deadline = time.process_time() + 0.2
    while time.process_time() < deadline:
        pass
    assert cpu_seconds(os.getpid()) - before >= 0.1
    assert 10 < rss_mb(os.getpid()) < 10_000


@pytest.mark.slow  # a whole team up and down: ~15 s here
def test_the_bench_runs_a_team_and_reports_every_key(
    tmp_path: Path, child_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The runtime's small test team (no simulator, so no frames and no warnings): what
    # it reports is start-up, and per agent its CPU, memory and loop rate.
    monkeypatch.chdir(tmp_path)
    for key, value in child_env.items():
        monkeypatch.setenv(key, value)
    report = bench_team(
        duration_s=2.0,
        warmup_s=0.5,
        config=str(FIXTURES / "test_team.toml"),
        overrides=(f'launcher.runs_dir="{tmp_path / "runs"}"',),
    )
    assert set(report["agents"]) == {"pinger", "echo"}
    for row in report["agents"].values():
        assert {"cpu_cores", "rss_mb", "rate_hz", "configured_rate_hz", "frames_dropped_frac"} <= (
            row.keys()
        )
        assert row["cpu_cores"] >= 0 and row["rss_mb"] > 10
    assert report["agents"]["pinger"]["rate_hz"] > 5  # its loop runs at 20 Hz, a loaded 2 cores
    assert 0 < report["startup_s"] < 60
    assert report["cpu_cores_total"] >= report["cpu_cores_agents"]
    assert set(report["e2e"]) >= {"warnings"}
