"""The scenario's end condition, judged from ground truth (DESIGN §8).

transport: the target was carried and now rests, released, within the goal
radius of the destination. peg: the target rests, released, inside the
holder. reach_goal: the robot's centre is within the goal radius of the goal.
collide: the robot touched the target; the episode runs on `settle_s` after
the first contact so that what follows a collision is recorded too. Every
episode ends at its time limit, unsuccessfully.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.worker_sim.catalog import HOLDER_INNER_RADIUS
from agents.worker_sim.layout import Layout


@dataclass(frozen=True, slots=True)
class JudgeInput:
    positions: dict[int, np.ndarray]  # object id -> box centre (world)
    robot_xy: tuple[float, float]
    contacts: list[int]
    grasped: list[int]


class EpisodeJudge:
    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        task = layout.task
        self.task = task
        self.target_id = layout.object_id(task.target) if task.target else -1
        self.destination_id = layout.object_id(task.destination) if task.destination else -1
        self.done = False
        self.success = False
        self.was_grasped = False
        self.first_contact: float | None = None
        self._holding_since: float | None = None  # when the end condition started to hold
        self.end_time: float | None = None

    def _condition(self, view: JudgeInput) -> bool:
        task = self.task
        if task.kind in ("transport", "peg"):
            if not self.was_grasped or self.target_id in view.grasped:
                return False
            target = view.positions[self.target_id]
            dest = view.positions[self.destination_id]
            planar = math.hypot(target[0] - dest[0], target[1] - dest[1])
            if task.kind == "transport":
                return planar <= task.goal_radius
            holder = self.layout.object(task.destination)
            return planar <= HOLDER_INNER_RADIUS * holder.scale and target[2] < 0.5
        if task.kind == "reach_goal" and task.goal is not None:
            gx, gy = task.goal
            return math.hypot(view.robot_xy[0] - gx, view.robot_xy[1] - gy) <= task.goal_radius
        return False

    def update(self, t: float, view: JudgeInput) -> None:
        if self.done:
            return
        if self.target_id in view.grasped:
            self.was_grasped = True
        if self.task.kind == "collide":
            if self.first_contact is None and self.target_id in view.contacts:
                self.first_contact = t
            if self.first_contact is not None and t - self.first_contact >= self.task.settle_s:
                self._finish(t, True)
        elif self._condition(view):
            if self._holding_since is None:
                self._holding_since = t
            if t - self._holding_since >= self.task.settle_s:
                self._finish(t, True)
        else:
            self._holding_since = None
        if not self.done and t >= self.task.time_limit_s:
            self._finish(t, False)

    def _finish(self, t: float, success: bool) -> None:
        self.done = True
        self.success = success
        self.end_time = t
