"""The team file's local monitors: names, order, the main one, clashes refused at start."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from team import keys
from team.config import ConfigError, load_team_config
from team.messages import Coverage, LocalOdometry, RgbdFrame
from team.monitors import local_monitors, main_monitor

THREE = Path(__file__).parents[1] / "local_view" / "three_monitors_team.toml"
REPO = Path(__file__).parents[2]


def test_the_first_monitor_keeps_local_and_the_others_go_by_their_names() -> None:
    team = load_team_config(THREE)
    entries = local_monitors(team.agents)
    assert [(e.agent, e.monitor) for e in entries] == [
        ("local_view", "local"),
        ("local2", "local2"),
        ("local3", "local3"),
    ]
    assert main_monitor(team.agents) == "local"
    flagged = load_team_config(THREE, ["agents.local3.settings.coverage.main=true"])
    assert main_monitor(flagged.agents) == "local3"


def test_each_monitor_has_its_own_keys_and_the_first_keeps_todays() -> None:
    assert keys.for_monitor(keys.CAM_LOCAL, "local") == keys.CAM_LOCAL
    assert keys.for_monitor(keys.LOCAL_ODOM, "local2").suffix == "local2/base/odom"
    assert keys.for_monitor(keys.CAM_LOCAL, "local2").suffix == "cam/local2/rgbd"
    assert keys.for_monitor(keys.LOCAL_COVERAGE, "local3").suffix == "local3/coverage"
    assert keys.topic_for_key("t", "team/t/local2/base/odom") == keys.Topic(
        "local2/base/odom", LocalOdometry
    )
    assert keys.topic_for_key("t", "team/t/cam/local3/rgbd") == keys.Topic(
        "cam/local3/rgbd", RgbdFrame
    )
    assert keys.topic_for_key("t", "team/t/local/coverage") == keys.Topic(
        "local/coverage", Coverage
    )
    with pytest.raises(ValueError, match="not a local monitor's key"):
        keys.for_monitor(keys.WIDE_ROI, "local2")


@pytest.mark.parametrize(
    ("overrides", "why"),
    [
        (['agents.sim.kind="local_view"'], "would clash with the keys P/sim/"),
        (['agents.local.kind="local_view"'], "'local' is taken by agents.local_view"),
        (
            [
                "agents.local2.settings.coverage.main=true",
                "agents.local3.settings.coverage.main=true",
            ],
            "more than one local monitor",
        ),
    ],
)
def test_names_that_would_clash_are_refused(overrides: list[str], why: str) -> None:
    with pytest.raises(ConfigError, match=why):
        load_team_config(THREE, overrides)


def test_team_up_with_a_clashing_monitor_name_stops_with_exit_2(tmp_path: Path) -> None:
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "team.cli",
            "up",
            "--config",
            str(THREE),
            "--set",
            'agents.agents.kind="local_view"',
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "would clash with the keys P/agents/" in proc.stderr
