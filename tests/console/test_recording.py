"""The console as its own process over real Zenoh: what it records, and how it serves.

The test listens on a free port and plays the team (synthetic but well-formed
messages on every key the console reads, plus a few malformed samples), while
`team run console` connects to it. After SIGINT the .rrd is opened with rerun's
own reader and its CLI.
"""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from rerun.chunk import RrdReader

from agents.console.options import console_overrides
from team import codec, keys
from team.bus import Bus
from team.config import load_team_config
from team.messages import AgentStatus, SimClock, WarningLevel
from tests.conftest import free_port
from tests.console import synthetic
from tests.team.harness import TeamProcess

CONFIG = Path(__file__).with_name("console_team.toml")
TEAM = load_team_config(CONFIG)

# Entity paths the operator's screens are made of (DESIGN §2 key space under each).
EXPECTED_ENTITIES = {
    "/cam/wide/rgbd",  # the wide view
    "/cam/wide/rgbd/objects",
    "/cam/wide/rgbd/robot",
    "/cam/wide/rgbd/roi",  # the ROI highlighted on it
    "/cam/wide/rgbd/warning",  # the colour signal
    "/wide/roi",
    "/wide/relations/E/bars",  # the E chart
    "/wide/relations/E/T",
    "/wide/relations/T",
    "/wide/situation",
    "/warning",  # the warning sentence
    "/warning/log",
    "/cam/local/rgbd",  # the local view
    "/cam/local/rgbd/roi",  # with the merged ROI
    "/local/roi",
    "/local/viewpoint",
    "/worker/state",
    "/agents",
    "/map/cam/wide",  # the site map
    "/map/wide/objects",
    "/map/wide/roi",
    "/map/local/roi",
    "/map/worker/state",
    "/map/local/base/odom",
    "/map/local/viewpoint/target",
    "/map/local/viewpoint/candidates",
    "/map/sim/truth/objects",
}


def console_process(
    endpoint: str, overrides: list[str], env: dict[str, str], cwd: Path
) -> TeamProcess:
    """`team run console` connected to `endpoint`, in its own session."""
    sets = [arg for item in overrides for arg in ("--set", item)]
    args = ["console", "--config", str(CONFIG), "--connect", endpoint, *sets]
    return TeamProcess(args, env, cwd, endpoint, command="run")


@pytest.fixture
def team_bus() -> Iterator[tuple[Bus, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = Bus(TEAM.team, TEAM.zenoh, listen=(endpoint,))
    yield bus, endpoint
    bus.close()


def timeline_values(
    reader: RrdReader, entity: str, timelines: tuple[str, ...]
) -> tuple[list[Any], ...]:
    """The values of `timelines` at every row logged to `entity`, in logging order."""
    found: list[list[Any]] = [[] for _ in timelines]
    for chunk in reader.store().stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for values, name in zip(found, timelines, strict=True):
            column = batch.column(name)
            if str(column.type).startswith("timestamp"):  # nanoseconds as plain integers
                column = column.cast("int64")
            values.extend(column.to_pylist())
    return tuple(found)


def play_team(bus: Bus, seconds: float, rate_hz: float = 10.0) -> None:
    """Publish one of everything each tick, and malformed samples now and then."""
    pubs = {
        t: bus.publisher(t)
        for t in (
            keys.CAM_WIDE,
            keys.CAM_LOCAL,
            keys.WIDE_OBJECTS,
            keys.WIDE_RELATIONS,
            keys.WIDE_ROI,
            keys.LOCAL_ROI,
            keys.WIDE_SITUATION,
            keys.WARNING,
            keys.LOCAL_VIEWPOINT,
            keys.LOCAL_ODOM,
            keys.WORKER_STATE,
            keys.SIM_TRUTH,
            keys.SIM_CLOCK,
        )
    }
    ticks = int(seconds * rate_hz)
    for seq in range(ticks):
        stamp = seq / rate_hz
        level = WarningLevel.YELLOW if seq < ticks // 2 else WarningLevel.RED
        pubs[keys.CAM_WIDE].put(synthetic.frame("wide", stamp, seq))
        pubs[keys.CAM_LOCAL].put(synthetic.frame("local", stamp, seq))
        pubs[keys.WIDE_OBJECTS].put(synthetic.objects(stamp, seq))
        pubs[keys.WIDE_RELATIONS].put(synthetic.relations(stamp, seq))
        pubs[keys.WIDE_ROI].put(synthetic.roi(stamp, seq))
        pubs[keys.LOCAL_ROI].put(synthetic.merged(stamp, seq))
        pubs[keys.WIDE_SITUATION].put(synthetic.situation(stamp, seq))
        pubs[keys.WARNING].put(synthetic.warning(stamp, level))
        pubs[keys.LOCAL_VIEWPOINT].put(synthetic.viewpoint(stamp))
        pubs[keys.LOCAL_ODOM].put(synthetic.odometry(stamp))
        pubs[keys.WORKER_STATE].put(synthetic.worker(stamp))
        pubs[keys.SIM_TRUTH].put(synthetic.truth(stamp))
        # Two episodes, sim time going on (the console takes the episode from the clock).
        episode = 0 if seq < ticks // 2 else 1
        pubs[keys.SIM_CLOCK].put(SimClock(stamp, seq, 1.0, "synthetic", episode))
        if seq % 5 == 0:  # bad input the console must shrug off
            bus.session.put(keys.key(TEAM.team, keys.WARNING), b"\x93not a message")
            bus.session.put(keys.key(TEAM.team, keys.CAM_WIDE), b"\xc1")
        time.sleep(1.0 / rate_hz)


def console_status(bus: Bus) -> AgentStatus | None:
    for _key, payload in bus.get(keys.agent_status(TEAM.team, "console"), timeout_s=1.0):
        return codec.decode_as(AgentStatus, payload)
    return None


def wait_until_logged(bus: Bus, groups: set[str], timeout: float = 20.0) -> AgentStatus:
    deadline = time.monotonic() + timeout
    status = None
    while time.monotonic() < deadline:
        status = console_status(bus)
        if status is not None and groups <= set(status.info):
            return status
        time.sleep(0.2)
    raise AssertionError(f"the console never logged {groups}: {status}")


def test_console_records_every_screen_of_the_team_to_an_rrd(
    team_bus: tuple[Bus, str], tmp_path: Path, child_env: dict[str, str]
) -> None:
    bus, endpoint = team_bus
    run_dir = tmp_path / "runs" / "20250101-000000"
    # What `team up` with none of --viewer/--record/--serve hands the console.
    overrides = console_overrides(False, None, False, team=TEAM, run_dir=run_dir)
    console = console_process(endpoint, overrides, child_env, tmp_path)
    try:
        console.wait_for("agent console (console) running")
        where = console.line(console.wait_for("recording the run to"))
        rrd = run_dir / "team.rrd"
        assert str(rrd) in where

        play_team(bus, seconds=3.0)
        status = wait_until_logged(bus, {"cam", "wide", "local", "map", "warning", "agents"})
        # The malformed samples were dropped and counted; the console kept going.
        assert status.counters.get("dropped_malformed", 0) >= 2, status.counters
        assert status.state == "running"
        assert status.info["level"] == "red"
    finally:
        code = console.stop()
    assert code == 0, console.output()
    assert f"the run is in {rrd}" in console.output()

    reader = RrdReader(rrd)
    schema = reader.store().schema()
    found = set(schema.entity_paths())
    assert found >= EXPECTED_ENTITIES, sorted(EXPECTED_ENTITIES - found)
    assert reader.blueprints(), "the operator's layout is stored with the run"

    columns = set(schema.column_names())
    assert {"sim_time", "wall_time", "episode"} <= columns
    episodes, walls = timeline_values(reader, "/map/local/base/odom", ("episode", "wall_time"))
    assert set(episodes) == {0, 1}, "both episodes of the clock are on the episode timeline"
    assert walls == sorted(walls) and walls[-1] > walls[0]
    assert "/cam/wide/rgbd:EncodedImage:blob" in columns  # JPEG, not raw pixels
    assert "/wide/relations/E/bars:Boxes2D:labels" in columns
    assert "/warning:TextDocument:text" in columns
    assert "/wide/relations/T:Scalars:scalars" in columns

    # rerun's own CLI agrees the file loads and lists the same entities.
    rerun_cli = Path(sys.executable).with_name("rerun")
    verify = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60
    )
    assert verify.returncode == 0, verify.stderr
    stats = subprocess.run(
        [str(rerun_cli), "rrd", "stats", str(rrd)], capture_output=True, text=True, timeout=60
    )
    assert stats.returncode == 0, stats.stderr
    for path in ("/cam/wide/rgbd", "/wide/relations/E/bars", "/local/roi", "/map/wide/roi"):
        assert f"{path}:" in stats.stdout


def test_serve_gives_a_web_viewer_on_localhost_and_record_still_writes_the_file(
    team_bus: tuple[Bus, str], tmp_path: Path, child_env: dict[str, str]
) -> None:
    bus, endpoint = team_bus
    rrd = tmp_path / "chosen.rrd"
    web_port, grpc_port = free_port(), free_port()
    overrides = [
        *console_overrides(False, str(rrd), True, team=TEAM),
        f"agents.console.settings.web_port={web_port}",
        f"agents.console.settings.grpc_port={grpc_port}",
    ]
    console = console_process(endpoint, overrides, child_env, tmp_path)
    try:
        line = console.line(console.wait_for("web viewer at "))
        url = line.split("web viewer at ", 1)[1].split(" ", 1)[0]
        assert url.startswith(f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp")
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
            assert b"<html" in page.read(4096).lower()
        console.wait_for(f"recording the run to {rrd}")
        play_team(bus, seconds=1.0)
        wait_until_logged(bus, {"cam", "warning"})
    finally:
        code = console.stop()
    assert code == 0, console.output()
    assert "/warning" in RrdReader(rrd).store().schema().entity_paths()


def test_viewer_without_a_display_says_so_and_records_instead(
    team_bus: tuple[Bus, str], tmp_path: Path, child_env: dict[str, str]
) -> None:
    _bus, endpoint = team_bus
    env = {k: v for k, v in child_env.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run_dir = tmp_path / "run"
    overrides = console_overrides(True, None, False, team=TEAM, run_dir=run_dir)
    console = console_process(endpoint, overrides, env, tmp_path)
    try:
        console.wait_for("cannot spawn a viewer")
        console.wait_for(f"recording the run to {run_dir / 'team.rrd'}")
        console.wait_for("agent console (console) running")
    finally:
        code = console.stop()
    assert code == 0, console.output()
    assert (run_dir / "team.rrd").stat().st_size > 0


def test_a_viewer_that_cannot_open_its_window_falls_back_to_recording(
    team_bus: tuple[Bus, str], tmp_path: Path, child_env: dict[str, str]
) -> None:
    # A DISPLAY that names no X server (ssh without forwarding): the viewer starts and dies.
    _bus, endpoint = team_bus
    env = {**child_env, "DISPLAY": ":97"}
    env.pop("WAYLAND_DISPLAY", None)
    run_dir = tmp_path / "run"
    overrides = [
        *console_overrides(True, None, False, team=TEAM, run_dir=run_dir),
        f"agents.console.settings.viewer_port={free_port()}",
    ]
    console = console_process(endpoint, overrides, env, tmp_path)
    try:
        console.wait_for("cannot spawn a viewer", timeout=60)
        console.wait_for(f"recording the run to {run_dir / 'team.rrd'}")
        console.wait_for("agent console (console) running")
        started_stop = time.monotonic()
    finally:
        code = console.stop()
    assert code == 0, console.output()
    assert time.monotonic() - started_stop < 5.0  # no sink left waiting for a viewer
    assert (run_dir / "team.rrd").stat().st_size > 0
