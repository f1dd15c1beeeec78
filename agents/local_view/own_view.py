"""What the local view sees itself: its tracked objects and their relation values (DESIGN §7.2).

The perception is the shared `agents.perception` pipeline run on the moving camera
(P/cam/local/rgbd): the floor comes from the frame's known camera pose, not from RANSAC, and
tracks live in the world frame, so the camera's motion does not move them. The relations are
DESIGN §5's, evaluated from the local view's own measurements with the same parameters as
the wide view (`agents.relations`), against the working robot as the local view knows it (its
own detection when it has one, else the wide view's track).

No bus and no clock here; the agent feeds frames in and takes `LocalObject`s out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from agents.local_view.merge import LocalObject
from agents.relations import (
    CommonFateLatch,
    RelationParams,
    expected_semantic_relation,
    relations_for_objects,
)
from team.messages import RobotTrack, TrackedObject, Vec2

if TYPE_CHECKING:
    from agents.perception.pipeline import WidePerception


class PerceptionStep(Protocol):
    """What the local view needs of perception: a frame in, tracks and the robot out."""

    def step(self, frame: Any) -> tuple[list[TrackedObject], RobotTrack | None, Any]: ...


def local_perception(model_dir: Any) -> WidePerception:
    """The shared perception with a moving camera: the floor from the known camera pose."""
    from agents.perception.floor import FloorModel
    from agents.perception.pipeline import WidePerception

    return WidePerception.from_model_dir(
        model_dir, floor=FloorModel(mode="known_pose"), camera="local"
    )


class OwnRelations:
    """DESIGN §5 relations of the local view's tracks, with its own common-fate latch."""

    def __init__(self, params: RelationParams | None = None) -> None:
        self.params = params or RelationParams()
        self.latch: CommonFateLatch[int] = CommonFateLatch.from_params(self.params)
        self._semantic: dict[tuple[tuple[str, float], ...], float] = {}

    def semantic(self, obj: TrackedObject) -> float:
        """E_s of the object's top-k names, cached (names change slowly)."""
        key = tuple((n.name, round(n.probability, 2)) for n in obj.names)
        value = self._semantic.get(key)
        if value is None:
            if len(self._semantic) > 4096:
                self._semantic.clear()
            value = expected_semantic_relation(list(key), self.params.tool_names)
            self._semantic[key] = value
        return value

    def evaluate(
        self,
        objects: Sequence[TrackedObject],
        robot_xy: Vec2 | None,
        robot_velocity: Vec2 = (0.0, 0.0),
    ) -> list[LocalObject]:
        """Each object with its relation value E; without a robot there is nothing to relate
        to, so every E is 0 (no object can pass the local threshold then)."""
        ids = [o.id for o in objects]
        self.latch.retain(set(ids))
        if not objects:
            return []
        if robot_xy is None:
            return [_local(o, 0.0) for o in objects]
        xy = np.array([o.position[:2] for o in objects], dtype=np.float64)
        v = np.array([o.velocity[:2] for o in objects], dtype=np.float64)
        cf = self.latch.update_many(ids, robot_xy, robot_velocity, xy, v)
        e_s = np.array([self.semantic(o) for o in objects], dtype=np.float64)
        table = relations_for_objects(robot_xy, robot_velocity, xy, v, cf, e_s, self.params)
        return [_local(o, float(table.e[i])) for i, o in enumerate(objects)]


def _local(obj: TrackedObject, value: float) -> LocalObject:
    return LocalObject(obj.id, obj.name, obj.position, obj.size, value)


def near(xy: Vec2, centre: Vec2, radius: float) -> bool:
    return math.hypot(xy[0] - centre[0], xy[1] - centre[1]) <= radius


class PerceptionGate:
    """Whether a local frame needs the own perception, or the last result still holds.

    A standing camera that sees what it saw needs no new perception: the networks are most
    of the local view's CPU. While the camera moves every frame is perceived; while it
    stands at most `standing_hz` frames a second, and then only those whose depth or colour
    changed, with one at least every `refresh_s` (the tracks must not go stale). Times are
    the frames' stamps, so an evaluation at any speed decides as the agent does.
    """

    # Pixels compared: every STRIDE-th row and column.
    STRIDE = 8
    # The camera stands while its pose moves less than this (m, and rad through the matrix).
    STILL_M = 0.005
    # A pixel changed when its depth moved by more than max(abs, rel * depth), its return
    # came or went, or its grey level moved by more than this many levels ...
    DEPTH_ABS_M = 0.03
    DEPTH_REL = 0.02
    GREY_LEVELS = 24.0
    # ... and the frame changed when more than this share of the pixels did.
    CHANGED_FRAC = 0.005

    def __init__(self, standing_hz: float, refresh_s: float) -> None:
        self.period = 1.0 / standing_hz
        self.refresh_s = refresh_s
        self._stamp: float | None = None
        self._pose: np.ndarray | None = None
        self._depth: np.ndarray | None = None
        self._grey: np.ndarray | None = None
        self.skipped = 0

    def can_skip(self, frame: Any) -> bool:
        """True: the last perception still shows this frame (counted in `skipped`)."""
        if self._stamp is None or self._pose is None:
            return False
        elapsed = float(frame.stamp) - self._stamp
        if not 0 <= elapsed < self.refresh_s:
            return False  # due for a refresh, or the clock went back (a new episode)
        if not np.allclose(np.asarray(frame.world_T_camera), self._pose, atol=self.STILL_M):
            return False
        skip = elapsed < self.period or not self._changed(frame)
        self.skipped += int(skip)
        return skip

    def perceived(self, frame: Any) -> None:
        """The own perception ran on this frame: the next ones are compared with it."""
        self._stamp = float(frame.stamp)
        self._pose = np.array(frame.world_T_camera, dtype=np.float64)
        self._depth, self._grey = self._sample(frame)

    def _sample(self, frame: Any) -> tuple[np.ndarray, np.ndarray]:
        s = self.STRIDE
        depth = np.array(frame.depth[::s, ::s], dtype=np.float32)
        grey = np.asarray(frame.rgb[::s, ::s], dtype=np.float32).sum(axis=-1) * (1.0 / 3.0)
        return depth, grey

    def _changed(self, frame: Any) -> bool:
        assert self._depth is not None and self._grey is not None
        depth, grey = self._sample(frame)
        before = self._depth
        if depth.shape != before.shape:
            return True
        returns = (depth > 0) & (before > 0)
        tolerance = np.maximum(self.DEPTH_ABS_M, self.DEPTH_REL * before)
        moved = returns & (np.abs(depth - before) > tolerance)
        moved |= (depth > 0) != (before > 0)
        moved |= np.abs(grey - self._grey) > self.GREY_LEVELS
        return float(moved.mean()) > self.CHANGED_FRAC
