"""The close view of DESIGN §7's task mode: while the working robot manipulates, the main
local monitor frames its end effector, what it holds and the object it works on.

The wide view's task estimate (P/wide/task) says the mode, where the gripper is and what it
works on. From the approach on (the base needs seconds to get there, a grasp lasts one) the
main monitor leaves the ROI view for a close view: candidates on rings round the work point
nearer than the ROI rings (radii within the mast camera's useful range: a floor object
1.1 m away still lies inside its 45° vertical field), scored by the viewpoint's own
composition (every member inside the image and unoccluded, framing, centring, travel, the
safety distance) plus `gap`: how squarely the camera looks across the gap between what the
gripper holds (or the gripper) and its target. A gap that is mostly vertical (a peg over its
hole) shows from the side of the arm, across the line from the robot to the gripper.

The view is chosen once per stretch of work and held: no target switch while the mode holds,
unless the held target turns unsafe. When navigation resumes (for `leave_after_s`, so that
an arm resting between two moves does not end it) the monitor goes back to the ROI view.

Pure: no bus, no clock read; the local view's core asks it once per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from agents.local_view.motion import MotionParams
from agents.local_view.safety import SafetyParams
from agents.local_view.viewpoint import (
    CameraModel,
    Scene,
    SceneObject,
    Selection,
    ViewpointParams,
    score_poses,
)
from team.messages import Pose2, TaskEstimate, TaskMode, ViewCandidate

#: The key of a close-view target (not on the ROI selector's rings).
CLOSE: tuple[int, int] = (-3, 0)
#: Track ids of the end effector's box in the close scene (no object has a negative id).
END_EFFECTOR_ID = -1


@dataclass(frozen=True, slots=True)
class CloseViewParams:
    # Off, the main monitor keeps to the ROI view whatever the robot does.
    enabled: bool = True
    # The operator's main view takes the close view; other monitors keep covering the ROI.
    main_monitor: bool = True
    # Rings round the work point (m) and candidates per ring: nearer than the ROI rings
    # (1.5-2.5 m), far enough that a floor object stays inside the image (camera 0.88 m up,
    # 20° down: its lower edge meets the floor 0.96 m ahead).
    radii: tuple[float, ...] = (1.15, 1.35, 1.6)
    bearings: int = 24
    # Weight of the gap side against the composition's total (which sums to about 1).
    gap_weight: float = 0.3
    # The end effector's box (m): the wide view sees the gripper's top, its fingers reach
    # `end_effector_drop_m` lower.
    end_effector_size: tuple[float, float, float] = (0.12, 0.12, 0.2)
    end_effector_drop_m: float = 0.08
    # A task estimate older than this (s, wall clock) is forgotten: back to the ROI view.
    task_timeout_s: float = 1.0
    # Navigation must hold this long (s, the estimate's sim time) before the close view ends.
    leave_after_s: float = 1.0
    # The base's planar limits while it takes and holds the close view (m/s, m/s², m/s³):
    # gentler than the ROI view's, so the view the operator works by stays steady.
    max_speed: float = 0.4
    max_acceleration: float = 0.4
    max_jerk: float = 1.0

    def __post_init__(self) -> None:
        if not self.radii or any(not (math.isfinite(r) and 0.5 <= r <= 3.5) for r in self.radii):
            raise ValueError(f"close_view.radii must lie within [0.5, 3.5] m, got {self.radii!r}")
        if self.bearings < 4:
            raise ValueError(f"close_view.bearings must be >= 4, got {self.bearings!r}")
        for name in ("max_speed", "max_acceleration", "max_jerk"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"close_view.{name} must be > 0, got {value!r}")
        for name in ("gap_weight", "task_timeout_s", "leave_after_s", "end_effector_drop_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"close_view.{name} must be >= 0, got {value!r}")
        if any(not (math.isfinite(s) and s > 0) for s in self.end_effector_size):
            raise ValueError("close_view.end_effector_size must be positive")


def close_scene(
    task: TaskEstimate, scene: Scene, params: CloseViewParams
) -> tuple[Scene, np.ndarray] | None:
    """The scene the close view frames: the end effector, what it holds and its target as
    members, every other object of `scene` as an obstacle; and the gap direction (planar
    unit vector). None when the estimate has no end effector."""
    if task.end_effector is None:
        return None
    ex, ey, ez = task.end_effector
    size = params.end_effector_size
    gripper = SceneObject(
        END_EFFECTOR_ID, (ex, ey, max(ez - params.end_effector_drop_m, 0.5 * size[2])), size
    )
    worked = {o.id: o for o in task.objects}
    members = [gripper] + [SceneObject(o.id, o.position, o.size) for o in task.objects]
    others = [o for o in [*scene.members, *scene.others] if o.id not in worked]
    held = next((o for o in task.objects if o.role == "held"), None)
    target = next((o for o in task.objects if o.role == "target"), None)
    start = np.array(held.position[:2] if held is not None else (ex, ey), dtype=np.float64)
    gap = np.zeros(2)
    if target is not None:
        gap = np.array(target.position[:2], dtype=np.float64) - start
    if float(np.linalg.norm(gap)) < 0.05 and scene.robot is not None:
        # a vertical gap (over the hole): seen across the arm, from its side
        gap = np.array([ex, ey]) - np.asarray(scene.robot.position, dtype=np.float64)
    norm = float(np.linalg.norm(gap))
    direction = gap / norm if norm > 1e-6 else np.zeros(2)
    return Scene(members=members, others=others, robot=scene.robot), direction


def close_view_poses(work_xy: np.ndarray, params: CloseViewParams) -> np.ndarray:
    """(K, 3) base poses on the close rings round the work point, each facing it."""
    n = params.bearings
    radius = np.repeat(np.asarray(params.radii, dtype=np.float64), n)
    bearing = np.tile(2.0 * math.pi * np.arange(n) / n, len(params.radii))
    return np.stack(
        [
            work_xy[0] + radius * np.cos(bearing),
            work_xy[1] + radius * np.sin(bearing),
            np.arctan2(-np.sin(bearing), -np.cos(bearing)),
        ],
        axis=1,
    )


def choose_close_view(
    task: TaskEstimate,
    scene: Scene,
    base_pose: Pose2,
    camera: CameraModel,
    viewpoint: ViewpointParams,
    safety: SafetyParams,
    params: CloseViewParams,
) -> Selection | None:
    """The best close view for this estimate (None: no end effector or no valid pose)."""
    built = close_scene(task, scene, params)
    if built is None:
        return None
    close, gap = built
    work = np.mean([m.position for m in close.members], axis=0)[:2]
    poses = close_view_poses(work, params)
    scores = score_poses(poses, close, base_pose[:2], camera, viewpoint, safety)
    look = work[None, :] - poses[:, :2]
    look /= np.maximum(np.linalg.norm(look, axis=1, keepdims=True), 1e-9)
    # |sin| of the angle between the line of sight and the gap: 1 looking square across it
    side = (
        np.abs(look[:, 0] * gap[1] - look[:, 1] * gap[0]) if gap.any() else np.full(len(poses), 0.5)
    )
    total = np.where(scores.valid, scores.total + params.gap_weight * side, -np.inf)
    order = [int(i) for i in np.argsort(-total, kind="stable") if scores.valid[i]]
    if not order:
        return None
    best = order[0]

    def breakdown(i: int) -> dict[str, float]:
        return {**scores.breakdown(i), "gap": round(float(side[i]), 4), "close_view": 1.0}

    return Selection(
        target=(float(poses[best, 0]), float(poses[best, 1]), float(poses[best, 2])),
        score=float(total[best]),
        breakdown=breakdown(best),
        candidates=[
            ViewCandidate(
                (float(poses[i, 0]), float(poses[i, 1]), float(poses[i, 2])),
                float(total[i]),
                breakdown(i),
            )
            for i in order[: viewpoint.top_k]
        ],
        key=CLOSE,
        switched=False,
    )


def _still_safe(
    target: Pose2,
    scene: Scene,
    camera: CameraModel,
    viewpoint: ViewpointParams,
    safety: SafetyParams,
) -> bool:
    scores = score_poses(np.array([target]), scene, target[:2], camera, viewpoint, safety)
    return bool(scores.valid[0])


class CloseView:
    """The main monitor's close view while the robot works; `target` once per tick."""

    def __init__(
        self,
        params: CloseViewParams,
        viewpoint: ViewpointParams,
        safety: SafetyParams,
    ) -> None:
        self.params = params
        self.viewpoint = viewpoint
        self.safety = safety
        self.task: TaskEstimate | None = None
        self.task_wall = -math.inf
        self.active = False
        self.current: Selection | None = None
        self.switches = 0  # close-view targets left for another while the mode held
        self._navigating_since: float | None = None

    def on_task(self, task: TaskEstimate, now_wall: float) -> None:
        self.task = task
        self.task_wall = now_wall

    def _working(self, task: TaskEstimate) -> bool:
        """Whether this estimate keeps (or starts) the close view."""
        if task.mode.manipulating or task.mode is TaskMode.APPROACH:
            self._navigating_since = None
            return True
        if not self.active:
            return False
        if self._navigating_since is None:
            self._navigating_since = task.stamp
        return task.stamp - self._navigating_since < self.params.leave_after_s

    def target(
        self, scene: Scene, base_pose: Pose2, camera: CameraModel, now_wall: float
    ) -> Selection | None:
        """The close view's target this tick, or None: the ROI view is the monitor's."""
        p = self.params
        task = self.task
        fresh = task is not None and now_wall - self.task_wall <= p.task_timeout_s
        if not (p.enabled and p.main_monitor and fresh and task is not None):
            return self._end()
        if not self._working(task):
            return self._end()
        current = self.current
        if current is not None:
            # held for the whole stretch of work, unless it turned unsafe
            built = close_scene(task, scene, p)
            if built is None or _still_safe(
                current.target, built[0], camera, self.viewpoint, self.safety
            ):
                self.active = True
                return replace(current, switched=False)
        chosen = choose_close_view(task, scene, base_pose, camera, self.viewpoint, self.safety, p)
        if chosen is None:
            return self._end() if current is None else current
        if current is not None:
            self.switches += 1
            chosen = replace(chosen, switched=True)
        self.current, self.active = chosen, True
        return chosen

    def motion_limits(self, motion: MotionParams) -> MotionParams:
        """The motion's settings with the close view's gentler planar limits."""
        p = self.params
        return replace(
            motion,
            max_speed=min(motion.max_speed, p.max_speed),
            max_acceleration=min(motion.max_acceleration, p.max_acceleration),
            max_jerk=min(motion.max_jerk, p.max_jerk),
        )

    def work_point(self) -> tuple[float, float] | None:
        """Where the camera faces while the close view holds: the end effector and what it
        works on, their mean."""
        task = self.task
        if not self.active or task is None or task.end_effector is None:
            return None
        points = [task.end_effector[:2], *(o.position[:2] for o in task.objects)]
        return (
            float(sum(p[0] for p in points) / len(points)),
            float(sum(p[1] for p in points) / len(points)),
        )

    def _end(self) -> Selection | None:
        """Back to the ROI view: no close target (None, for the caller to return)."""
        self.active = False
        self.current = None
        self._navigating_since = None
        return None
