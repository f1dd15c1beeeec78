"""Frames by reference to a shared-memory ring: one copy on the way, the same pixels out."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from team import codec, frame_ring, keys
from team.bus import Bus
from team.config import ZenohConfig
from team.frame_ring import FrameRing, RingReader
from team.messages import RgbdFrame


def _frame(seq: int, height: int = 48, width: int = 64) -> RgbdFrame:
    rng = np.random.default_rng(seq)
    depth = rng.random((height, width), dtype=np.float32) * 3
    depth[0, 0] = np.nan  # a real driver's "no return" passes (DESIGN §2)
    return RgbdFrame(
        camera="wide",
        stamp=seq / 15,
        seq=seq,
        K=np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]]),
        world_T_camera=np.eye(4),
        rgb=rng.integers(0, 255, (height, width, 3), dtype=np.uint8),
        depth=depth,
        sent_wall=time.time(),
    )


def _same(a: RgbdFrame, b: RgbdFrame) -> None:
    assert (a.camera, a.stamp, a.seq, a.sent_wall) == (b.camera, b.stamp, b.seq, b.sent_wall)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)  # NaN where NaN
    np.testing.assert_array_equal(a.K, b.K)


def test_a_frame_comes_out_of_its_slot_as_read_only_views() -> None:
    ring = FrameRing("test")
    try:
        sent = _frame(1)
        payload = codec.encode(ring.write(sent))
        assert len(payload) < 1024  # Zenoh carries the reference, not the pixels
        got = frame_ring.decoder_for(RgbdFrame)(payload)
        _same(sent, got)
        assert not got.rgb.flags.writeable and not got.depth.flags.writeable
        assert not got.rgb.flags.owndata  # a view on the ring: no copy on this side
    finally:
        ring.close()


def test_a_reused_slot_is_dropped_never_read_as_another_frame() -> None:
    ring = FrameRing("test", slots=2)
    try:
        first = ring.write(_frame(1))
        ring.write(_frame(2))
        ring.write(_frame(3))  # slot 0 again
        with pytest.raises(codec.DecodeError, match="overwritten"):
            RingReader().frame(first)
    finally:
        ring.close()


def test_a_size_change_makes_a_new_ring() -> None:
    ring = FrameRing("test")
    try:
        small = ring.write(_frame(1, 16, 16))
        large_frame = _frame(2, 32, 48)
        large = ring.write(large_frame)
        assert large.ring != small.ring
        _same(large_frame, RingReader().frame(large))
    finally:
        ring.close()


def test_another_hosts_ring_is_refused_with_a_reason() -> None:
    ring = FrameRing("test")
    try:
        ref = dataclasses.replace(ring.write(_frame(1)), host="another-boot-id")
        with pytest.raises(codec.DecodeError, match="frame_ring = false"):
            RingReader().frame(ref)
        escaping = dataclasses.replace(ref, host=frame_ring.BOOT_ID, ring="../etc/passwd")
        with pytest.raises(codec.DecodeError):
            RingReader().frame(escaping)
    finally:
        ring.close()


def test_a_small_inline_frame_still_decodes() -> None:
    sent = _frame(5, 8, 8)
    _same(sent, frame_ring.decoder_for(RgbdFrame)(codec.encode(sent)))
    with pytest.raises(codec.DecodeError):
        frame_ring.decoder_for(RgbdFrame)(b"\x80")  # an empty map: no schema


def test_frames_through_the_ring_between_two_sessions(port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    settings = ZenohConfig(frame_ring=True)
    got: list[RgbdFrame] = []
    arrived = threading.Event()

    def on_frame(frame: RgbdFrame) -> None:
        got.append(frame)
        arrived.set()

    with (
        Bus("ringtest", settings, listen=(endpoint,)) as sender,
        Bus("ringtest", settings, connect=(endpoint,)) as receiver,
    ):
        receiver.subscribe(keys.CAM_WIDE, on_message=on_frame)
        pub = sender.publisher(keys.CAM_WIDE)
        sent = _frame(7, 240, 320)
        deadline = time.monotonic() + 10
        while not arrived.is_set() and time.monotonic() < deadline:
            pub.put(sent)
            arrived.wait(0.2)
        assert got, "no frame arrived"
        _same(sent, got[0])
        assert receiver.stats.counters.get("dropped", 0) == 0


def test_a_slot_with_a_non_finite_pose_is_dropped() -> None:
    ring = FrameRing("test")
    try:
        pose = np.eye(4)
        pose[0, 3] = np.nan
        ref = ring.write(dataclasses.replace(_frame(1), world_T_camera=pose))
        with pytest.raises(codec.DecodeError, match="non-finite"):
            RingReader().frame(ref)
    finally:
        ring.close()


def test_rings_of_dead_writers_are_removed_when_a_ring_opens(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    orphan = frame_ring.SHM_DIR / f"gestalt-ring-test-{dead.pid}-deadbeef"
    orphan.write_bytes(b"x")
    ring = FrameRing("test")
    try:
        ring.write(_frame(1))
        assert not orphan.exists()
        assert ring.write(_frame(2)).ring.startswith(f"gestalt-ring-test-{os.getpid()}-")
    finally:
        ring.close()
        orphan.unlink(missing_ok=True)
