"""The console agent stepped by hand on a fake bus: scripted inputs in, a recording out."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import pytest
from rerun.chunk import RrdReader

from agents.console import scene
from agents.console.agent import Console
from agents.console.config import ConsoleConfig
from team import keys
from team.config import TeamConfig
from team.messages import WarningLevel
from team.testing import FakeBus
from tests.console import synthetic


def make_console(tmp_path: Path, **settings: Any) -> tuple[Console, FakeBus]:
    bus = FakeBus()
    config = ConsoleConfig(record_path=str(tmp_path / "console.rrd"), **settings)
    console = Console("console", config, bus, TeamConfig(team="fake"))
    console.setup()
    return console, bus


def feed_everything(bus: FakeBus, stamp: float, seq: int) -> None:
    s = synthetic
    bus.feed(keys.CAM_WIDE, s.frame("wide", stamp, seq))
    bus.feed(keys.CAM_LOCAL, s.frame("local", stamp, seq))
    bus.feed(keys.WIDE_OBJECTS, s.objects(stamp, seq))
    bus.feed(keys.WIDE_RELATIONS, s.relations(stamp, seq))
    bus.feed(keys.WIDE_ROI, s.roi(stamp, seq))
    bus.feed(keys.LOCAL_ROI, s.merged(stamp, seq))
    bus.feed(keys.WIDE_SITUATION, s.situation(stamp, seq))
    bus.feed(keys.WARNING, s.warning(stamp))
    bus.feed(keys.LOCAL_VIEWPOINT, s.viewpoint(stamp))
    bus.feed(keys.LOCAL_ODOM, s.odometry(stamp))
    bus.feed(keys.WORKER_STATE, s.worker(stamp))
    bus.feed(keys.SIM_TRUTH, s.truth(stamp))


def test_one_step_logs_every_screen_and_close_leaves_a_complete_file(tmp_path: Path) -> None:
    console, bus = make_console(tmp_path)
    feed_everything(bus, 0.5, 1)
    console.step()
    info = console.info()
    assert info["record"] == str(tmp_path / "console.rrd")
    assert info["level"] == "red"
    console.close()
    console.close()  # safe twice

    paths = set(RrdReader(tmp_path / "console.rrd").store().schema().entity_paths())
    assert {"/cam/wide/rgbd", "/cam/local/rgbd/roi", "/wide/relations/E/bars", "/warning",
            "/map/local/viewpoint/candidates", "/map/sim/truth/objects"} <= paths  # fmt: skip


def test_images_are_rate_limited_and_the_newest_frame_wins(tmp_path: Path) -> None:
    console, bus = make_console(tmp_path, image_rate_hz=1.0)
    bus.feed(keys.CAM_WIDE, synthetic.frame("wide", 0.0, 0))
    console.step()
    for seq in (1, 2, 3):
        bus.feed(keys.CAM_WIDE, synthetic.frame("wide", seq * 0.1, seq))
        console.step()
    # Only the first frame was due; the latest-only inbox holds the newest of the rest.
    assert console.images_logged == {"cam/wide/rgbd": 1}
    assert console.info()["images cam/wide/rgbd"] == "1"
    waiting = console.cam_wide.take()
    assert waiting is not None and waiting.seq == 3
    console.close()


def test_an_expired_warning_turns_the_console_stale_without_a_new_sample(tmp_path: Path) -> None:
    console, bus = make_console(tmp_path)
    warning = dataclasses.replace(
        synthetic.warning(1.0, WarningLevel.GREEN), expires_wall=time.time() + 0.2
    )
    bus.feed(keys.WARNING, warning)
    console.step()
    assert console.shown_level is WarningLevel.GREEN
    time.sleep(0.3)
    console.step()
    assert console.shown_level is WarningLevel.STALE
    assert console.info()["level"] == "stale"
    console.close()

    reader = RrdReader(tmp_path / "console.rrd")
    lines = [
        text
        for chunk in reader.store().stream()
        if chunk.entity_path == "/warning/log"
        for column in ("TextLog:text",)
        if column in chunk.to_record_batch().schema.names
        for batch in chunk.to_record_batch().column(column).to_pylist()
        for text in batch
    ]
    assert lines == [
        "GREEN: robot approaches valve",
        "STALE: the warning expired without a newer one",
    ]


def test_a_fault_in_one_section_is_counted_and_spares_the_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    console, bus = make_console(tmp_path)

    def broken(*_args: object) -> list[scene.Log]:
        raise ValueError("odd relations")

    monkeypatch.setattr(scene, "relation_chart", broken)
    feed_everything(bus, 0.5, 1)
    console.step()
    _rates, counters = bus.stats.snapshot()
    assert counters["dropped_log_error"] == 1
    assert console.info()["level"] == "red"  # the warning went through
    assert console.images_logged["cam/wide/rgbd"] == 1
    assert console.last_merged is not None  # so did the local view
    console.close()


def test_the_map_logs_the_newest_robot_states_at_its_rate(tmp_path: Path) -> None:
    console, bus = make_console(tmp_path, map_rate_hz=1.0)
    s = synthetic
    for seq in range(6):  # the simulator's 30 Hz: six states in one fifth of a second
        bus.feed(keys.WORKER_STATE, s.worker(seq / 30))
        bus.feed(keys.LOCAL_ODOM, s.odometry(seq / 30))
        console.step()
    assert console.logged["map"] == 4  # the first step: each robot footprint + heading
    assert len(console.trail) == 1
    # The newest undrawn state waits for the map's next turn, and is the one drawn then.
    pending = console.map_pending_odometry
    assert pending is not None and pending.stamp == pytest.approx(5 / 30)
    console.map_due = 0.0
    console.step()
    assert console.logged["map"] == 9  # the trail now has two poses: drawn too
    assert console.trail[-1] == pending.pose
    assert console.map_pending_odometry is None and console.map_pending_worker is None
    console.close()
