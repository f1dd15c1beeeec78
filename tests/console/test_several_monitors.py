"""The console of a team of three local monitors: every monitor's view, and who covers what."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from rerun.chunk import RrdReader

from agents.console import scene
from agents.console.agent import Console
from agents.console.config import ConsoleConfig
from team import keys
from team.config import load_team_config
from team.messages import Coverage
from team.testing import FakeBus
from tests.console import synthetic

THREE = load_team_config(Path(__file__).parents[1] / "local_view" / "three_monitors_team.toml")


def coverage(monitor: str, members: list[int], pose: tuple[float, float, float]) -> Coverage:
    return Coverage(monitor, 0.5, 1, members, pose, pose, time.time() + 5.0, monitor == "local")


def test_who_covers_what_is_a_line_from_each_monitor_to_each_of_its_members() -> None:
    positions = {1: (2.0, 0.3, 0.1), 2: (2.2, -0.2, 0.05)}
    logs = dict(
        scene.map_coverage(
            [
                (0, coverage("local", [1, 2], (0.0, 0.0, 0.0))),
                (1, coverage("local2", [2, 9], (1.0, 1.0, 0.0))),
            ],
            positions,
        )
    )
    strips = logs["map/coverage"]
    # three lines: local to 1 and 2, local2 to 2 (9 is unknown to the console: left out)
    assert len(strips.strips.as_arrow_array()) == 3
    assert [str(label) for label in strips.labels.as_arrow_array()] == [
        "local: #1",
        "local: #2",
        "local2: #2",
    ]


def test_every_monitors_view_and_the_coverage_reach_the_recording(tmp_path: Path) -> None:
    bus = FakeBus(team=THREE.team)
    console = Console("console", ConsoleConfig(record_path=str(tmp_path / "c.rrd")), bus, THREE)
    console.setup()
    try:
        assert console.monitors == ["local", "local2", "local3"]
        bus.feed(keys.WIDE_ROI, synthetic.roi(0.5, 1))
        bus.feed(keys.CAM_LOCAL, synthetic.frame("local", 0.5, 1))
        for m in ("local2", "local3"):
            bus.feed(keys.for_monitor(keys.CAM_LOCAL, m), synthetic.frame(m, 0.5, 1))
            odom = dataclasses.replace(synthetic.odometry(0.5), pose=(1.0, 1.5, 0.0))
            bus.feed(keys.for_monitor(keys.LOCAL_ODOM, m), odom)
        for m, members in (("local", [1, 2]), ("local2", [1]), ("local3", [2])):
            bus.feed(
                keys.for_monitor(keys.LOCAL_COVERAGE, m), coverage(m, members, (1.0, 1.0, 0.0))
            )
        console.step()
    finally:
        console.close()
    paths = set(RrdReader(tmp_path / "c.rrd").store().schema().entity_paths())
    assert {"/cam/local/rgbd", "/cam/local2/rgbd", "/cam/local3/rgbd", "/map/local2/base/odom",
            "/map/local3/base/odom", "/map/coverage", "/coverage"} <= paths  # fmt: skip
