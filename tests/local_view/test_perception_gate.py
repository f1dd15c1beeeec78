"""The local view's own perception runs on frames that need it: moving, changed, or due."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from agents.local_view.config import LocalViewConfig
from agents.local_view.core import LocalViewCore
from agents.local_view.own_view import PerceptionGate
from team.messages import RobotTrack, TrackedObject


@dataclass(frozen=True)
class Frame:
    """What the gate and the core read of an RgbdFrame."""

    stamp: float
    world_T_camera: np.ndarray
    depth: np.ndarray
    rgb: np.ndarray
    K: np.ndarray
    width: int = 64
    height: int = 48
    depth_range: tuple[float, float] = (0.5, 3.5)


def still_frame(stamp: float) -> Frame:
    rng = np.random.default_rng(0)
    depth = (2.0 + 0.01 * rng.standard_normal((48, 64))).astype(np.float32)
    rgb = np.full((48, 64, 3), 120, dtype=np.uint8)
    K = np.array([[55.0, 0.0, 31.5], [0.0, 55.0, 23.5], [0.0, 0.0, 1.0]])
    return Frame(stamp, np.eye(4), depth, rgb, K)


def test_a_standing_unchanged_camera_is_perceived_once_a_refresh() -> None:
    gate = PerceptionGate(standing_hz=5.0, refresh_s=1.0)
    first = still_frame(0.0)
    assert not gate.can_skip(first)  # nothing perceived yet
    gate.perceived(first)
    stamps = np.arange(1, 31) / 15.0  # 2 s of a 15 Hz camera
    perceived = []
    for stamp in stamps:
        frame = still_frame(float(stamp))
        if not gate.can_skip(frame):
            gate.perceived(frame)
            perceived.append(round(float(stamp), 3))
    assert perceived == [1.0, 2.0]  # the refreshes only
    assert gate.skipped == 28


def test_a_change_or_a_move_is_perceived_and_a_new_episode_too() -> None:
    gate = PerceptionGate(standing_hz=5.0, refresh_s=1.0)
    gate.perceived(still_frame(0.0))
    changed = still_frame(0.3)
    changed.depth[10:20, 10:30] = 1.5  # something came into view
    assert not gate.can_skip(changed)
    assert gate.can_skip(replace(changed, stamp=0.1))  # ... but not within the standing rate
    moved = still_frame(0.1)
    moved.world_T_camera[0, 3] = 0.02  # the base moves: every frame
    assert not gate.can_skip(moved)
    assert not gate.can_skip(still_frame(-0.5))  # the clock went back
    assert gate.can_skip(still_frame(0.3))  # noise alone is no change


class CountingPerception:
    def __init__(self) -> None:
        self.frames: list[float] = []

    def step(self, frame: Any) -> tuple[list[TrackedObject], RobotTrack | None, Any]:
        self.frames.append(frame.stamp)
        return [], None, None


def test_the_core_keeps_its_own_objects_fresh_while_it_skips() -> None:
    perception = CountingPerception()
    core = LocalViewCore(LocalViewConfig(own_perception_standing_hz=5.0), perception)
    for k in range(15):  # 1 s at 15 Hz, standing and unchanged
        core.on_frame(still_frame(k / 15.0), now_wall=100.0 + k / 15.0)  # type: ignore[arg-type]
    assert perception.frames == [0.0]
    assert core.frames_seen == 15
    assert core.own_wall == 100.0 + 14 / 15.0 and core.own_stamp == 14 / 15.0
