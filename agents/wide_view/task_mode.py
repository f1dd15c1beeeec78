"""The working robot's task mode from the wide view's own perception (DESIGN §7, task mode).

Per frame: the robot's body (the median of its cart's points) and gripper (its farthest-out
points) from perception (agents.perception.end_effector), and the tracked objects. Over the
last `window_s` of frames the estimator fits the body's velocity, the gripper's world
velocity and its reach (planar distance from the body) and height rates, and decides:

- navigation: the base drives (or turns, or stands idle); turning moves the gripper round
  the body, at a constant reach and height, which is not the arm working;
- approach: the base drives slowly with an object just ahead of the gripper, or with
  something in it (the last stretch before a grasp or a set-down);
- manipulation: the base stands while the arm changes its reach or height;
- grasp: the base stands, the gripper rests at an object it does not hold yet;
- release: the base stands, the gripper rests holding an object that is down (near the
  floor, or over another object: the holder, the hole).

An object is held when it is lifted off the floor (its bottom above `lift_m`) next to the
gripper; it stays held through the set-down, until the gripper leaves it. The objects the
robot works on are what it holds and the object at (or ahead of) the gripper, or the one
under what it holds; the target stays the same while the robot manipulates.

Pure: no bus, no clock, no simulator; the wide view's pipeline steps it once per frame.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.perception.end_effector import ArmObservation
from team.messages import RobotTrack, TaskEstimate, TaskMode, TaskObject, TrackedObject, Vec3


@dataclass(frozen=True, slots=True)
class TaskModeParams:
    # s of frames the rates are fitted over: at 15 frames/s, enough for a steady fit of a
    # body whose median moves a centimetre from frame to frame, short against a reach (1 s).
    window_s: float = 0.5
    # s of frames a rate needs before it counts: two frames 1/15 s apart turn a centimetre
    # of noise into 0.15 m/s (a standing robot read as working for its first second).
    min_span_s: float = 0.25
    # The base drives above this planar speed of its body (m/s), and stands again below
    # drive_leave_mps (hysteresis against the fit's noise).
    drive_enter_mps: float = 0.06
    drive_leave_mps: float = 0.035
    # Driving slower than this (m/s) is an approach when there is something to work on: the
    # operator's last stretch runs at 0.15 m/s, its cruise at 0.35 m/s.
    approach_max_mps: float = 0.22
    # ...an object whose centre lies within this of the gripper (m), ahead of it (within
    # 60° of the way it drives), while it drives straight: the gripper moves with the body
    # (turning on the spot, the body's median wanders while the gripper sweeps round).
    approach_radius_m: float = 1.0
    # The arm works when the gripper's reach or height changes faster than this (m/s), and
    # counts as working for arm_memory_s after it stopped (the rest between two moves).
    arm_rate_mps: float = 0.06
    arm_memory_s: float = 0.7
    # The gripper sweeping round faster than this (m/s) and three times faster than its
    # reach or height change is the robot turning on the spot, not the arm working (a turn
    # sweeps it at 0.45-0.6 m/s; a wrist roll shifts its farthest points at less than 0.2).
    turn_sweep_mps: float = 0.3
    # The gripper rests below this world speed (m/s).
    rest_mps: float = 0.05
    # The gripper is at an object when its position lies within this of the object's
    # footprint (m) and below its top plus this.
    work_radius_m: float = 0.12
    # An object whose bottom is this far above the floor (m) is off it.
    lift_m: float = 0.03
    # A lifted object whose footprint comes this near the gripper (m) and that moves (faster
    # than hold_speed_mps: an upright object the fingers surround reads lifted too) is held;
    # one the gripper left by more than release_gap_m is let go.
    hold_radius_m: float = 0.12
    hold_speed_mps: float = 0.05
    release_gap_m: float = 0.2
    # A target farther than this from what it holds (m) is not what it works on.
    target_radius_m: float = 1.0

    def __post_init__(self) -> None:
        for name in TaskModeParams.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"task.{name} must be > 0, got {value!r}")
        if self.drive_leave_mps > self.drive_enter_mps:
            raise ValueError("task.drive_leave_mps must not exceed task.drive_enter_mps")


@dataclass(frozen=True, slots=True)
class _Sample:
    stamp: float
    body: tuple[float, float]
    gripper: tuple[float, float, float] | None


def fitted_rate(stamps: Sequence[float], values: np.ndarray) -> np.ndarray:
    """Least-squares slope (per second) of values (N, D) over stamps; zeros for N < 2."""
    t = np.asarray(stamps, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64).reshape(len(t), -1)
    if len(t) < 2:
        return np.zeros(v.shape[1])
    dt = t - t.mean()
    denom = float(dt @ dt)
    if denom <= 1e-12:
        return np.zeros(v.shape[1])
    slope: np.ndarray = (dt @ (v - v.mean(axis=0))) / denom
    return slope


def footprint_gap(point: Sequence[float], obj: TrackedObject) -> float:
    """Planar distance from a point to an object's footprint circle (<= 0 inside)."""
    radius = max(0.0, (obj.size[0] + obj.size[1]) / 4.0)
    return math.hypot(point[0] - obj.position[0], point[1] - obj.position[1]) - radius


def gripper_gap(gripper: Sequence[float], obj: TrackedObject) -> float:
    """How far the gripper is from an object: the larger of its planar gap to the footprint
    and its height above the object's top (m; <= 0 at or inside it)."""
    above = gripper[2] - (obj.position[2] + 0.5 * obj.size[2])
    return max(footprint_gap(gripper, obj), above)


def is_lifted(obj: TrackedObject, lift_m: float) -> bool:
    """Its bottom stands above the floor by more than lift_m."""
    return obj.position[2] - 0.5 * obj.size[2] > lift_m


class TaskModeEstimator:
    """The task mode, frame by frame, from the robot's body, gripper and the objects."""

    def __init__(self, params: TaskModeParams | None = None) -> None:
        self.params = params or TaskModeParams()
        self.reset()

    def reset(self) -> None:
        self._samples: deque[_Sample] = deque()
        self.mode = TaskMode.NAVIGATION
        self.since = -math.inf
        self._driving = False
        self._arm_active_at = -math.inf
        self.held: int | None = None
        # Something was picked up and not yet set down, whether its track is seen or not (a
        # pencil in the fingers is a few pixels from above).
        self.holding = False
        self.target: int | None = None
        self._target_last: TrackedObject | None = None  # the target as last seen
        self._last_stamp = -math.inf

    def update(
        self,
        stamp: float,
        robot: RobotTrack | None,
        arm: ArmObservation | None,
        objects: Sequence[TrackedObject],
    ) -> TaskEstimate | None:
        """This frame's estimate; None without the robot in view (nothing to tell)."""
        if stamp < self._last_stamp:  # a new episode, a restarted camera
            self.reset()
        self._last_stamp = stamp
        if robot is None and arm is None:
            self._samples.clear()
            return None
        p = self.params
        body = arm.body if arm is not None else (robot.position[0], robot.position[1])  # type: ignore[union-attr]
        gripper = arm.gripper if arm is not None else None
        samples = self._samples
        samples.append(_Sample(stamp, body, gripper))
        while samples and stamp - samples[0].stamp > p.window_s:
            samples.popleft()

        stamps = [s.stamp for s in samples]
        if stamps[-1] - stamps[0] < p.min_span_s:
            # too short a track for rates: whatever it does, it is not yet known to move
            self._driving = False
            return self._estimate(stamp, robot, gripper, None, None)
        body_v = fitted_rate(stamps, np.array([s.body for s in samples]))
        body_speed = float(np.hypot(body_v[0], body_v[1]))
        self._driving = body_speed > (p.drive_leave_mps if self._driving else p.drive_enter_mps)

        by_id = {o.id: o for o in objects}
        self._update_held(gripper, by_id)
        held = by_id.get(self.held) if self.held is not None else None
        mode = self._decide(stamp, body, body_v, gripper, held, objects)
        if self.mode is TaskMode.RELEASE and mode is not TaskMode.RELEASE:
            self.holding = False  # set down: the gripper leaves it
            self.held = None
        if mode.manipulating != self.mode.manipulating or mode is TaskMode.APPROACH:
            self.target = None  # a new stretch of work: its target is chosen afresh
        if mode is not self.mode:
            self.mode, self.since = mode, stamp
        lost = self.target not in by_id and not mode.manipulating
        if self.target is None or self.target == self.held or lost:
            # picked up, or lost on the way: what it now works on is chosen afresh (while it
            # manipulates, a target hidden by the arm stays the target, as last seen)
            self.target = self._choose_target(gripper, held, objects)
        target = by_id.get(self.target) if self.target is not None else None
        if target is None and self._target_last is not None:
            target = self._target_last if self._target_last.id == self.target else None
        self._target_last = target
        return self._estimate(stamp, robot, gripper, held, target)

    # --- the parts ---------------------------------------------------------------

    def _update_held(
        self, gripper: tuple[float, float, float] | None, by_id: dict[int, TrackedObject]
    ) -> None:
        p = self.params
        if gripper is None:
            return
        current = by_id.get(self.held) if self.held is not None else None
        if current is not None and gripper_gap(gripper, current) > p.release_gap_m:
            self.held = None
        if current is None:
            lifted = [
                o
                for o in by_id.values()
                if is_lifted(o, p.lift_m)
                and gripper_gap(gripper, o) <= p.hold_radius_m
                and math.hypot(*o.velocity) > p.hold_speed_mps
            ]
            if lifted:
                self.held = min(lifted, key=lambda o: gripper_gap(gripper, o)).id
                self.holding = True

    def _decide(
        self,
        stamp: float,
        body: tuple[float, float],
        body_v: np.ndarray,
        gripper: tuple[float, float, float] | None,
        held: TrackedObject | None,
        objects: Sequence[TrackedObject],
    ) -> TaskMode:
        p = self.params
        samples = [s for s in self._samples if s.gripper is not None]
        stamps = [s.stamp for s in samples]
        tips = np.array([s.gripper for s in samples], dtype=np.float64).reshape(-1, 3)
        if self._driving:
            speed = math.hypot(body_v[0], body_v[1])
            if speed > p.approach_max_mps or gripper is None:
                return TaskMode.NAVIGATION
            tip_v = fitted_rate(stamps, tips[:, :2])
            slip = math.hypot(tip_v[0] - body_v[0], tip_v[1] - body_v[1])
            straight = slip <= 0.5 * speed + p.arm_rate_mps
            if straight and self._object_ahead(gripper, body_v, objects):
                return TaskMode.APPROACH
            return TaskMode.NAVIGATION
        if gripper is None:
            return TaskMode.NAVIGATION
        reach = np.hypot(tips[:, 0] - body[0], tips[:, 1] - body[1])
        reach_rate = abs(float(fitted_rate(stamps, reach)[0]))
        height_rate = abs(float(fitted_rate(stamps, tips[:, 2])[0]))
        tip_v = fitted_rate(stamps, tips[:, :2])
        sweep = math.sqrt(max(float(tip_v @ tip_v) - reach_rate**2, 0.0))
        turning = sweep > p.turn_sweep_mps and sweep > 3.0 * max(reach_rate, height_rate)
        # A slow turn (a small heading correction) sweeps the gripper round too and moves
        # the cart's median, which reads as a change of reach; a change of height does not:
        # while the gripper sweeps faster than its reach changes, only its height counts.
        if sweep >= reach_rate:
            reach_rate = 0.0
        if turning:
            self._arm_active_at = -math.inf  # the robot turns: whatever the arm did is over
        elif max(reach_rate, height_rate) > p.arm_rate_mps:
            self._arm_active_at = stamp
        resting = float(np.linalg.norm(fitted_rate(stamps, tips))) < p.rest_mps
        was_working = self.mode.manipulating
        if resting and was_working:
            if self.holding and self._set_down(gripper, held, objects):
                return TaskMode.RELEASE
            if not self.holding and self._at_object(gripper, self._with_target(objects)):
                return TaskMode.GRASP
        if stamp - self._arm_active_at <= p.arm_memory_s:
            return TaskMode.MANIPULATION
        return TaskMode.NAVIGATION

    def _object_ahead(
        self,
        gripper: tuple[float, float, float] | None,
        body_v: np.ndarray,
        objects: Sequence[TrackedObject],
    ) -> bool:
        if gripper is None:
            return False
        speed = math.hypot(body_v[0], body_v[1])
        for o in objects:
            dx, dy = o.position[0] - gripper[0], o.position[1] - gripper[1]
            distance = math.hypot(dx, dy)
            if distance > self.params.approach_radius_m:
                continue
            # within 60° of the way it drives (or right at the gripper)
            if distance < 0.05 or (dx * body_v[0] + dy * body_v[1]) >= 0.5 * distance * speed:
                return True
        return False

    def _with_target(self, objects: Sequence[TrackedObject]) -> list[TrackedObject]:
        """The objects, and the target as last seen if its track is gone (under the arm)."""
        out = list(objects)
        last = self._target_last
        if last is not None and all(o.id != last.id for o in out):
            out.append(last)
        return out

    def _at_object(
        self, gripper: tuple[float, float, float], objects: Sequence[TrackedObject]
    ) -> TrackedObject | None:
        """The object the gripper rests at (within work_radius_m of its footprint and of its
        top), the nearest; None when it rests at none."""
        p = self.params
        near = [o for o in objects if gripper_gap(gripper, o) <= p.work_radius_m]
        return min(near, key=lambda o: gripper_gap(gripper, o)) if near else None

    def _set_down(
        self,
        gripper: tuple[float, float, float],
        held: TrackedObject | None,
        objects: Sequence[TrackedObject],
    ) -> bool:
        """What it holds is down: near the floor, or it (or, unseen, the gripper) over
        another object's footprint: the holder, the hole."""
        if held is not None and not is_lifted(held, 2.0 * self.params.lift_m):
            return True
        point = held.position if held is not None else gripper
        others = [o for o in self._with_target(objects) if held is None or o.id != held.id]
        return any(footprint_gap(point, o) <= 0.0 for o in others)

    def _choose_target(
        self,
        gripper: tuple[float, float, float] | None,
        held: TrackedObject | None,
        objects: Sequence[TrackedObject],
    ) -> int | None:
        """What the robot works on: with something held, the object nearest under or ahead
        of it; with nothing, the object at or nearest ahead of the gripper."""
        p = self.params
        if gripper is None:
            return None
        if held is not None:
            others = [o for o in objects if o.id != held.id]
            near = [o for o in others if footprint_gap(held.position, o) <= p.target_radius_m]
            if not near:
                return None
            return min(near, key=lambda o: footprint_gap(held.position, o)).id
        at = self._at_object(gripper, objects)
        if at is not None:
            return at.id
        near = [o for o in objects if footprint_gap(gripper, o) <= p.approach_radius_m]
        if not near:
            return None
        return min(near, key=lambda o: footprint_gap(gripper, o)).id

    def _estimate(
        self,
        stamp: float,
        robot: RobotTrack | None,
        gripper: tuple[float, float, float] | None,
        held: TrackedObject | None,
        target: TrackedObject | None,
    ) -> TaskEstimate:
        worked: list[TaskObject] = []
        if held is not None:
            worked.append(TaskObject(held.id, "held", held.position, held.size))
        if target is not None and (held is None or target.id != held.id):
            worked.append(TaskObject(target.id, "target", target.position, target.size))
        base: Vec3 | None = robot.position if robot is not None else None
        return TaskEstimate(
            stamp=stamp,
            frame_seq=0,
            mode=self.mode,
            since=self.since if math.isfinite(self.since) else stamp,
            end_effector=gripper,
            objects=worked,
            robot=base,
        )
