"""The console under `team up`: started, supervised and stopped by the real launcher."""

from __future__ import annotations

import time
from pathlib import Path

from rerun.chunk import RrdReader

from tests.team.harness import TeamProcess

CONFIG = Path(__file__).with_name("team_with_console.toml")


def test_team_up_records_the_run_to_runs_time_and_says_where(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = TeamProcess(
        [
            "--config",
            str(CONFIG),
            "--set",
            f'zenoh.listen=["tcp/127.0.0.1:{port}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path / "runs"}"',
        ],  # fmt: skip
        child_env,
        cwd=tmp_path,
    )
    try:
        team.wait_for("all 2 agents announced themselves")
        line = team.output().split("recording the run to ", 1)[1].splitlines()[0]
        rrd = Path(line.strip())
        assert rrd.name == "team.rrd" and rrd.parent.parent == tmp_path / "runs"
        time.sleep(1.5)  # a few status rounds: the agents table sees the pinger
    finally:
        code = team.stop()
    assert code == 0, team.output()
    assert "all agents stopped cleanly" in team.output()
    assert f"console | console: the run is in {rrd}" in team.output()

    store = RrdReader(rrd).store()
    assert "/agents" in store.schema().entity_paths()
    tables = [
        text
        for chunk in store.stream()
        if chunk.entity_path == "/agents"
        for text in chunk.to_record_batch().column("TextDocument:text").to_pylist()
    ]
    assert any("| pinger |" in "".join(t) for t in tables), tables[-1:]
