"""A real run recorded and replayed: the wide view on a replay gives the ROIs it gave live.

`team up --record-bus` runs the simulator (waiting for the wide view's answer to each
wide frame), the scripted operator and the wide view (tests/team/recorded_team.toml).
The file is checked with the `mcap` package's reader. Then a lone `team run wide_view`
(no change, no flag: it cannot tell) is fed only the recorded camera frames and the local
robot's odometry by `team replay --lockstep wide/objects`, and must propose, frame for
frame, the same ROI members as the live one did.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from team import codec, keys
from team.bus import Bus
from team.config import load_team_config
from team.messages import RoiProposal
from team.recording.mcap_file import open_recording
from tests.conftest import free_port
from tests.team.harness import TeamProcess

CONFIG = Path(__file__).with_name("recorded_team.toml")
TEAM = load_team_config(CONFIG)
PREFIX = keys.prefix(TEAM.team)
# ROIs the live wide view proposes before the run is stopped (it answers ~5 frames a
# second here, after 10-60 s of loading its networks and WordNet, depending on the load).
LIVE_ROIS = 40

Roi = tuple[float, int, tuple[tuple[int, str], ...]]  # stamp, roi_seq, (id, name) members


def roi_of(proposal: RoiProposal) -> Roi:
    members = tuple(sorted((m.id, m.name) for m in proposal.members))
    return (proposal.stamp, proposal.roi_seq, members)


def wait_for_rois(up: TeamProcess, count: int, timeout_s: float) -> None:
    """Until the launcher's status line shows ROI #count or later."""
    deadline = time.monotonic() + timeout_s
    start = 0
    while time.monotonic() < deadline:
        index = up.wait_for("ROI #", timeout=max(deadline - time.monotonic(), 1.0), start=start)
        found = re.search(r"ROI #(\d+)", up.line(index))
        if found is not None and int(found.group(1)) >= count:
            return
        start = index + 1
    raise AssertionError(f"fewer than {count} ROIs in {timeout_s} s:\n{up.output()[-3000:]}")


def finished(process: TeamProcess, timeout: float) -> int:
    process.proc.wait(timeout=timeout)
    return process.stop()


@pytest.mark.slow
def test_the_wide_view_on_a_lockstep_replay_proposes_the_live_rois(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    recording = tmp_path / "live.mcap"
    listen = f'zenoh.listen=["tcp/127.0.0.1:{free_port()}"]'
    up = TeamProcess(
        ["--config", str(CONFIG), "--set", listen, "--record-bus", str(recording)],
        child_env,
        tmp_path,
    )
    try:
        wait_for_rois(up, LIVE_ROIS, timeout_s=600)
    finally:
        up.stop(timeout=60)
    # The recorder closed its file whole. (The launcher's own exit code is not asserted: on a
    # loaded machine the wide view's interpreter may outlive the stop watchdog after it has
    # stopped, which the launcher reports, and which is no concern of the recording.)
    assert "recorder: wrote" in up.output(), up.output()[-3000:]

    # The file, as the mcap package reads it: a channel per key, a schema per type.
    with recording.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    by_topic = {c.topic: c for c in summary.channels.values()}
    counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in by_topic.values()}
    for suffix in ("cam/wide/rgbd", "local/base/odom", "wide/roi", "wide/objects", "sim/clock"):
        assert counts.get(f"{PREFIX}/{suffix}", 0) > 0, (suffix, counts)
    schemas = [s.name for s in summary.schemas.values()]
    assert len(schemas) == len(set(schemas))
    assert by_topic[f"{PREFIX}/cam/wide/rgbd"].message_encoding == "msgpack"

    opened = open_recording(recording)
    live: list[Roi] = [
        roi_of(codec.decode_as(RoiProposal, s.payload))
        for s in opened.samples()
        if s.channel.topic == f"{PREFIX}/wide/roi"
    ]
    assert opened.indexed and not opened.problems, opened.problems
    assert len(live) >= 20, f"only {len(live)} ROIs recorded"

    # A lone wide view, fed by the replay of two keys only.
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    replayed: list[Roi] = []
    lock = threading.Lock()

    def on_roi(proposal: RoiProposal) -> None:
        with lock:
            replayed.append(roi_of(proposal))

    # This session listens first, so its subscription is there before the first frame.
    with Bus(TEAM.team, TEAM.zenoh, listen=(endpoint,)) as bus:
        bus.subscribe(keys.WIDE_ROI, mode="fifo", depth=4096, on_message=on_roi)
        wide = TeamProcess(
            ["wide_view", "--config", str(CONFIG), "--connect", endpoint],
            child_env,
            tmp_path,
            command="run",
        )
        replay = TeamProcess(
            [str(recording), "--config", str(CONFIG), "--connect", endpoint, "--rate", "4"]
            + ["--keys", "cam/wide/rgbd", "local/base/odom", "--lockstep", "wide/objects"]
            + ["--wait-for", "wide_view"],
            child_env,
            tmp_path,
            command="replay",
        )
        try:
            assert finished(replay, 600) == 0, replay.output()[-3000:]
            time.sleep(0.5)  # the last ROI reaches this session
        finally:
            wide.stop()
            replay.stop()
    assert "agent wide_view (wide_view) running" in wide.output(), wide.output()[-3000:]
    assert "lock-step answers never came" not in replay.output(), replay.output()[-3000:]
    with lock:
        got = list(replayed)
    # Frame for frame (ROIs are numbered per frame the wide view related): every proposal
    # the recording holds, the replay made too, with the same members. A proposal may be
    # missing from the recording alone: the wide view publishes latest-only (congestion
    # drop), and on a loaded machine a burst can lose one on its way to the recorder.
    by_seq = {roi[1]: roi for roi in got}
    differ = [(roi, by_seq.get(roi[1])) for roi in live if by_seq.get(roi[1]) != roi]
    assert not differ, f"{len(differ)} of {len(live)} differ; first: live, replayed = {differ[0]}"
    assert len(got) >= len(live)
    assert [roi[1] for roi in got] == list(range(1, len(got) + 1))
