"""Record and replay of the key space in MCAP (team.recording).

In-process: the file layout as the `mcap` package's own reader sees it (one channel
per key, one schema per type, counts, episodes, log time that never goes back), the
damage-tolerant reader on cut and corrupted files, and a replay of bad input over a
real Zenoh session. As processes: `team up --record-bus` of the test team, `team
record` killed with SIGKILL half way, and `team replay --lockstep` into a slow
stand-in for the wide view that must still take every frame.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from team import cli, codec, keys
from team.bus import Bus
from team.config import load_team_config
from team.messages import Probe, RgbdFrame, SimClock, WideObjects
from team.recording.info import recording_info
from team.recording.mcap_file import RecordingWriter, open_recording
from team.recording.recorder import SampleWriter
from team.recording.replay import Replayer, ReplayOptions
from team.recording.schema import json_schema
from tests.conftest import free_port
from tests.console import synthetic
from tests.team.harness import TeamProcess

FIXTURE_TEAM = Path(__file__).parents[1] / "fixtures" / "test_team.toml"
REPLAY_TEAM = Path(__file__).with_name("replay_team.toml")
TEAM = "default"
PREFIX = f"team/{TEAM}"


def record_synthetic(path: Path, *, frames: int = 40, rate_hz: float = 20.0) -> list[bytes]:
    """Two episodes of clock, wide and local frames and ROI proposals; the frame payloads."""
    writer = RecordingWriter(path, team=TEAM, chunk_bytes=64 * 1024)
    samples = SampleWriter(writer, PREFIX, compress_frames=False)
    t0 = time.time_ns()
    payloads = []
    for i in range(frames):
        t = t0 + int(i * 1e9 / rate_hz)
        stamp = i / rate_hz
        clock = SimClock(stamp, i, 1.0, "transportation", episode=i * 2 // frames)
        samples.write(f"{PREFIX}/sim/clock", codec.encode(clock), t)
        frame = codec.encode(synthetic.frame("wide", stamp, i + 1))
        payloads.append(frame)
        samples.write(f"{PREFIX}/cam/wide/rgbd", frame, t + 1)
        samples.write(
            f"{PREFIX}/cam/local/rgbd", codec.encode(synthetic.frame("local", stamp, i)), t
        )
        samples.write(f"{PREFIX}/wide/roi", codec.encode(synthetic.roi(stamp, i)), t + 2)
    writer.close()
    return payloads


def finished(process: TeamProcess, timeout: float) -> int:
    """Exit code of a process that ends by itself (its output pipe closed after)."""
    process.proc.wait(timeout=timeout)
    return process.stop()


# --- the file, in-process ------------------------------------------------------


def test_schema_record_names_the_type_its_version_and_fields() -> None:
    schema = json_schema(RgbdFrame)
    assert schema["title"] == "rgbd_frame"
    assert schema["properties"]["_v"] == {"const": 1}
    assert {"camera", "stamp", "seq", "K", "rgb", "depth"} <= set(schema["required"])
    assert "sent_wall" not in schema["required"]  # it has a default
    rgb = schema["properties"]["rgb"]
    assert rgb["properties"]["dtype"] == {"const": "|u1"}
    assert schema["properties"]["depth_range"]["minItems"] == 2


def test_mcap_reader_sees_one_channel_per_key_one_schema_per_type_and_every_sample(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    frames = record_synthetic(path, frames=40)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
        assert counts == {
            f"{PREFIX}/sim/clock": 40,
            f"{PREFIX}/cam/wide/rgbd": 40,
            f"{PREFIX}/cam/local/rgbd": 40,
            f"{PREFIX}/wide/roi": 40,
            "episode": 2,  # episodes 0 and 1 begin
        }
        # Two cameras, one rgbd_frame schema; every key's messages are msgpack.
        names = sorted(s.name for s in summary.schemas.values())
        assert names == ["episode", "rgbd_frame", "roi_proposal", "sim_clock"]
        assert len(summary.chunk_indexes) > 1, "chunked"
        assert {i.compression for i in summary.chunk_indexes} == {"zstd"}
        wide = []
        log_times = []
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            log_times.append(message.log_time)
            if channel.topic.endswith("cam/wide/rgbd"):
                assert channel.message_encoding == "msgpack"
                wide.append(message.data)
    assert wide == frames, "payloads are stored as they travelled"
    assert log_times == sorted(log_times)
    ours = open_recording(path)
    assert len(list(ours.samples())) == 162
    assert ours.indexed and ours.team == TEAM and not ours.problems


def test_log_time_never_goes_back_and_episodes_are_marked(tmp_path: Path) -> None:
    writer = RecordingWriter(tmp_path / "e.mcap", team=TEAM)
    samples = SampleWriter(writer, PREFIX, compress_frames=False)
    t = time.time_ns()
    # The wall clock steps back by a second between the two episodes (an NTP step).
    for receive_ns, episode, stamp in ((t, 0, 5.0), (t + 10, 0, 5.1), (t - 10**9, 1, 0.0)):
        clock = codec.encode(SimClock(stamp, 0, 1.0, "avoidance", episode))
        samples.write(f"{PREFIX}/sim/clock", clock, receive_ns)
    writer.close()
    info = recording_info(open_recording(tmp_path / "e.mcap"))
    assert [(e, s) for e, s, _ in info.episodes] == [(0, "avoidance"), (1, "avoidance")]
    starts = [ns for _, _, ns in info.episodes]
    assert starts[1] > starts[0]
    assert info.keys[f"{PREFIX}/sim/clock"].last_ns > t + 10


def test_samples_that_do_not_decode_are_counted_not_written(tmp_path: Path) -> None:
    writer = RecordingWriter(tmp_path / "r.mcap", team=TEAM)
    samples = SampleWriter(writer, PREFIX, compress_frames=False)
    future = codec.encode(Probe(1, 0.0, b"")).replace(b"\xa2_v\x01", b"\xa2_v\x09")
    for payload in (b"\x00garbage", future):
        fault = samples.write(f"{PREFIX}/test/ping", payload, time.time_ns())
        assert fault is not None
    assert "version 9" in str(fault)
    assert samples.write(f"{PREFIX}/test/ping", codec.encode(Probe(2, 0.0, b"")), 1) is None
    writer.close()
    assert samples.rejected[f"{PREFIX}/test/ping"] == 2
    assert [s.payload for s in open_recording(tmp_path / "r.mcap").samples()] == [
        codec.encode(Probe(2, 0.0, b""))
    ]


def test_compressed_frames_are_smaller_and_still_decode(tmp_path: Path) -> None:
    writer = RecordingWriter(tmp_path / "c.mcap", team=TEAM)
    samples = SampleWriter(writer, PREFIX, compress_frames=True)
    raw = codec.encode(synthetic.frame("wide", 0.0, 1))
    samples.write(f"{PREFIX}/cam/wide/rgbd", raw, time.time_ns())
    writer.close()
    (sample,) = open_recording(tmp_path / "c.mcap").samples()
    assert len(sample.payload) < len(raw) / 2
    frame = codec.decode_as(RgbdFrame, sample.payload)
    assert frame.rgb.shape == (synthetic.HEIGHT, synthetic.WIDTH, 3)


def test_a_cut_file_reads_up_to_its_last_chunk_with_one_line(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    record_synthetic(whole, frames=40)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    recording = open_recording(cut)
    keys_seen = [s.channel.topic for s in recording.samples()]
    assert 20 < len(keys_seen) < 160
    assert len(recording.problems) == 1
    assert "truncated at byte" in recording.problems[0]
    assert not recording.indexed
    # The mcap package's own stream reader gets the same messages before the cut.
    with cut.open("rb") as f:
        theirs = 0
        with pytest.raises(Exception):  # noqa: B017 - any error at the cut: ours is tested above
            for record in StreamReader(f).records:
                theirs += type(record).__name__ == "Message"
    assert theirs == len(keys_seen)


def test_a_damaged_chunk_is_skipped_and_the_rest_read(tmp_path: Path) -> None:
    path = tmp_path / "damaged.mcap"
    record_synthetic(path, frames=40)
    data = bytearray(path.read_bytes())
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    victim = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle : middle + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    recording = open_recording(path)
    read = list(recording.samples())
    assert 0 < len(read) < 162
    assert len(recording.problems) == 1 and "damaged and skipped" in recording.problems[0]
    assert read[-1].channel.topic.endswith(("wide/roi", "cam/wide/rgbd", "cam/local/rgbd"))


def test_record_info_on_files_that_are_not_recordings_says_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    for path, why in ((junk, "not an MCAP file"), (tmp_path / "missing.mcap", "No such file")):
        assert cli.main(["record", "info", str(path)]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(path) in err and why in err, err


# --- replay, in-process over real Zenoh -----------------------------------------


def bad_recording(path: Path) -> None:
    """Good frames, plus: a schema version from the future, a key of another team, a
    payload that does not decode, and a tail cut off."""
    writer = Writer(str(path), chunk_size=4096)
    writer.start()
    writer.add_metadata("recording", {"team": TEAM})
    frame_schema = writer.register_schema("rgbd_frame", "jsonschema", b"{}")
    probe_v9 = writer.register_schema("probe", "jsonschema", b"{}")
    meta = {"role": "key", "schema": "rgbd_frame", "version": "1"}
    wide = writer.register_channel(f"{PREFIX}/cam/wide/rgbd", "msgpack", frame_schema, meta)
    future = writer.register_channel(
        f"{PREFIX}/test/ping",
        "msgpack",
        probe_v9,
        {"role": "key", "schema": "probe", "version": "9"},
    )
    stranger = writer.register_channel("team/other/cam/wide/rgbd", "msgpack", frame_schema, meta)
    t = time.time_ns()
    for i in range(30):
        payload = codec.encode(synthetic.frame("wide", i * 0.02, i))
        if i == 7:
            payload = b"\x92\x01\x02"  # msgpack, but no message
        writer.add_message(wide, t + i * 20_000_000, payload, t)
        writer.add_message(future, t + i * 20_000_000, codec.encode(Probe(i, 0.0, b"")), t)
        writer.add_message(stranger, t + i * 20_000_000, payload, t)
    writer.finish()
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.8)])


def test_bad_input_gives_one_line_each_and_the_rest_is_replayed(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    bad_recording(path)
    team = load_team_config(None, [f'team="{TEAM}"'])
    received: list[int] = []
    lines: list[str] = []
    with Bus(TEAM, team.zenoh, listen=(f"tcp/127.0.0.1:{free_port()}",)) as bus:
        bus.subscribe(keys.CAM_WIDE, mode="fifo", on_message=lambda f: received.append(f.seq))
        bus.subscribe_raw(f"{PREFIX}/test/ping", lambda s: received.append(-1))
        replayer = Replayer(open_recording(path), bus, ReplayOptions(rate=20.0), say=lines.append)
        result = replayer.run()
        time.sleep(0.3)  # the last samples reach the subscriber
    assert result.published["cam/wide/rgbd"] == len(received) > 15
    assert result.skipped["test/ping"] == result.skipped["team/other/cam/wide/rgbd"] > 15
    assert result.skipped["cam/wide/rgbd"] == 1  # the one that does not decode
    assert 7 not in received and -1 not in received
    assert received == sorted(received)
    text = "\n".join(lines)
    assert len(lines) == 4, text
    assert "version 9, this build reads version 1: skipped" in text
    assert "team/other/cam/wide/rgbd is outside team team/default" in text
    assert "do not decode" in text
    assert "truncated at byte" in text


def test_replay_keeps_the_pace_times_the_rate_and_loops_until_stopped(tmp_path: Path) -> None:
    path = tmp_path / "paced.mcap"
    record_synthetic(path, frames=20, rate_hz=20.0)  # 0.95 s from first to last sample
    team = load_team_config(None, [f'team="{TEAM}"'])
    seqs: list[int] = []
    stop = threading.Event()

    def on_frame(frame: RgbdFrame) -> None:
        seqs.append(frame.seq)
        if len(seqs) >= 45:
            stop.set()

    with Bus(TEAM, team.zenoh, listen=(f"tcp/127.0.0.1:{free_port()}",)) as bus:
        bus.subscribe(keys.CAM_WIDE, mode="fifo", on_message=on_frame)
        options = ReplayOptions(rate=2.0, loop=True, keys=("cam/wide/rgbd",))
        result = Replayer(open_recording(path), bus, options, say=print, stop=stop).run()
    assert seqs[:40] == list(range(1, 21)) * 2, "the second pass starts again at the first frame"
    assert result.passes == 3
    # Two whole passes at twice the pace take at least 2 x 0.95 / 2 s.
    assert result.seconds >= 0.9 * 0.95, result.seconds
    assert set(result.published) == {"cam/wide/rgbd"}


def test_replay_options_refuse_what_they_cannot_do() -> None:
    with pytest.raises(ValueError, match="lock-step cannot wait for 'warning'"):
        ReplayOptions(lockstep="warning")
    with pytest.raises(ValueError, match="rate"):
        ReplayOptions(rate=0.0)


# --- as processes --------------------------------------------------------------


def test_team_up_record_bus_writes_every_key_of_the_run(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    path = tmp_path / "run.mcap"
    listen = f'zenoh.listen=["tcp/127.0.0.1:{free_port()}"]'
    args = ["--config", str(FIXTURE_TEAM), "--set", listen]
    team = TeamProcess([*args, "--record-bus", str(path)], child_env, tmp_path)
    try:
        team.wait_for("all 3 agents announced themselves", timeout=60)
        time.sleep(2.5)  # the pinger pings at 20 Hz meanwhile
    finally:
        code = team.stop()
    assert code == 0, team.output()[-2000:]
    assert f"recording every key to {path}" in team.output()
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert set(counts) == {"team/test/test/ping", "team/test/test/pong"}
    assert counts["team/test/test/ping"] >= 20  # 20 Hz for a few seconds
    assert [s.name for s in summary.schemas.values()] == ["probe"]
    info = subprocess.run(
        [sys.executable, "-m", "team.cli", "record", "info", str(path), "--json"],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=60,
    )
    listed = json.loads(info.stdout)
    assert {k: v["count"] for k, v in listed["keys"].items()} == counts
    assert 5 < listed["keys"]["team/test/test/ping"]["rate_hz"] < 25  # 20 Hz, less when loaded
    # A second run to the same file is refused before anything starts.
    again = TeamProcess([*args, "--record-bus", str(path)], child_env, tmp_path)
    assert finished(again, 30) == 2
    assert "the file exists" in again.output()


def publish_for(bus: Bus, seconds: float, counter: list[int]) -> None:
    frames = bus.publisher(keys.CAM_WIDE)
    pings = bus.publisher(keys.Topic("test/ping", Probe))
    end = time.monotonic() + seconds
    seq = 0
    while time.monotonic() < end:
        seq += 1
        frames.put(synthetic.frame("wide", seq * 0.05, seq))
        pings.put(Probe(seq, time.time(), b"x"))
        counter.append(seq)
        time.sleep(0.05)


def test_a_recording_killed_half_way_is_readable(
    tmp_path: Path, child_env: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "killed.mcap"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    team = load_team_config(None, [f'team="{TEAM}"'])
    sent: list[int] = []
    with Bus(TEAM, team.zenoh, listen=(endpoint,)) as bus:
        recorder = TeamProcess(
            [str(path), "--connect", endpoint], child_env, tmp_path, command="record"
        )
        try:
            recorder.wait_for("agent recorder (recorder) running", timeout=60)
            time.sleep(1.0)  # the recorder's subscription reaches this session
            publish_for(bus, 3.5, sent)
            os.killpg(recorder.proc.pid, signal.SIGKILL)  # mid-run: no index is written
        finally:
            if recorder.proc.poll() is None:
                os.killpg(recorder.proc.pid, signal.SIGKILL)
            recorder.stop()
    recording = open_recording(path)
    seqs = [
        codec.decode_as(RgbdFrame, s.payload).seq
        for s in recording.samples()
        if s.channel.topic.endswith("cam/wide/rgbd")
    ]
    assert not recording.indexed and len(recording.problems) == 1, recording.problems
    # All but the last second or so (the chunk in progress) is there, in order.
    assert len(seqs) >= len(sent) - 35, (len(seqs), len(sent))
    assert seqs == sorted(seqs) and len(seqs) > 20
    assert cli.main(["record", "info", str(path)]) == 0
    assert "a recording cut short" in capsys.readouterr().out


def test_lockstep_replay_waits_for_every_answer_of_a_slow_wide_view(
    tmp_path: Path, child_env: dict[str, str]
) -> None:
    # 40 frames recorded at 20 Hz; the stand-in needs 0.1 s per frame. Replayed at twice
    # the pace it would take one frame in ~4; in lock-step it must answer all 40, in order.
    path = tmp_path / "frames.mcap"
    record_synthetic(path, frames=40, rate_hz=20.0)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    answers: list[int] = []
    lock = threading.Lock()

    def on_answer(msg: Any) -> None:
        with lock:
            answers.append(msg.frame_seq)

    team = load_team_config(REPLAY_TEAM)
    # This session listens first: its subscription is there before any frame is replayed.
    with Bus(team.team, team.zenoh, listen=(endpoint,)) as bus:
        bus.subscribe(keys.WIDE_OBJECTS, mode="fifo", on_message=on_answer)
        wide = TeamProcess(
            ["slow_wide", "--config", str(REPLAY_TEAM), "--connect", endpoint],
            child_env,
            tmp_path,
            command="run",
        )
        replay_args = [str(path), "--config", str(REPLAY_TEAM), "--connect", endpoint]
        replay_args += ["--keys", "cam/wide/rgbd", "--lockstep", "wide/objects", "--rate", "2"]
        replay_args += ["--wait-for", "slow_wide"]
        replay = TeamProcess(replay_args, child_env, tmp_path, command="replay")
        try:
            assert finished(replay, 120) == 0, replay.output()
            time.sleep(0.3)
        finally:
            wide.stop()
            replay.stop()
    with lock:
        got = list(answers)
    assert got == list(range(1, 41)), got
    out = replay.output()
    assert "replayed 40 samples of 1 keys" in out
    assert "the recording holds no wide/objects; replaying every frame" in out
    assert "waiting for slow_wide to announce themselves" in out


def test_lockstep_replays_only_the_frames_the_recorded_wide_view_answered(tmp_path: Path) -> None:
    path = tmp_path / "answered.mcap"
    writer = RecordingWriter(path, team=TEAM)
    samples = SampleWriter(writer, PREFIX, compress_frames=False)
    t = time.time_ns()
    for seq in range(1, 11):
        frame = synthetic.frame("wide", seq * 0.1, seq)
        samples.write(f"{PREFIX}/cam/wide/rgbd", codec.encode(frame), t + seq * 1000)
        if seq % 3 == 0:  # the recorded wide view was busy and took every third frame
            answer = WideObjects(stamp=frame.stamp, frame_seq=seq, objects=[], robot=None)
            samples.write(f"{PREFIX}/wide/objects", codec.encode(answer), t + seq * 1000 + 500)
    writer.close()
    team = load_team_config(None, [f'team="{TEAM}"'])
    got: list[int] = []
    lines: list[str] = []
    with Bus(TEAM, team.zenoh, listen=(f"tcp/127.0.0.1:{free_port()}",)) as bus:
        answer_pub = bus.publisher(keys.WIDE_OBJECTS)

        def answer(frame: RgbdFrame) -> None:  # a wide view in this very session
            got.append(frame.seq)
            answer_pub.put(WideObjects(frame.stamp, frame.seq, [], None))

        bus.subscribe(keys.CAM_WIDE, mode="fifo", on_message=answer)
        options = ReplayOptions(lockstep="wide/objects", lockstep_timeout_s=5.0)
        result = Replayer(open_recording(path), bus, options, say=lines.append).run()
    assert got == [3, 6, 9]
    assert result.lockstep_timeouts == 0
    assert result.published["cam/wide/rgbd"] == 3
    assert "wide/objects" not in result.published, "the live agent answers on it, not the file"
    assert any(
        "replaying the 3 frames of cam/wide/rgbd that wide/objects answered" in x for x in lines
    )
