"""DESIGN §8's reference panel: three annotators' ROIs, from ground truth and the scenario alone.

They stand in for the people who say which objects they want watched (the paper asked three
subjects). Common to all three (`near`): the object being carried, every object whose
footprint is within 0.5 m of the robot's footprint now, and every object whose footprint
comes within 0.3 m of the robot's along its path over the next 2 s. `task` adds the task's
target (until it is grasped) and destination once each is within 1.5 m of the robot's
footprint, and every object within 0.3 m of the path over the next 4 s; `plan` adds the
target and destination wherever they are. It must never use anything a monitor outputs.

The path is the robot's present motion (its driver's forward speed and turn rate, ground
truth) held over the horizon: at publish time the simulator cannot know what a human
operator will do next, and a scripted operator changes its command only at waypoints. The
robot's footprint is its cart, stretched to cover the gripper, plus the footprint of what
it carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.worker_sim import robots as rb
from agents.worker_sim.geometry import footprints, polygon_distances
from team.messages import Pose2, TruthObject


@dataclass(frozen=True, slots=True)
class RoiGeometry:
    horizon_s: float = 2.0  # the path every annotator watches
    task_horizon_s: float = 4.0  # the longer path the `task` annotator watches
    path_margin: float = 0.3  # m between footprints along the path
    near_margin: float = 0.5  # m between footprints now
    task_reach_m: float = 1.5  # `task`: target and destination once this near
    sample_s: float = 0.1  # path sampling step; 5 cm at full speed


#: The panel's annotators, in DESIGN §8's order.
ANNOTATORS = ("near", "task", "plan")


def cart_rectangle(pose: Pose2, arm_point: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray]:
    """Cart-frame rectangle (centre xy, extents) covering the cart and the gripper."""
    x0, x1 = -rb.CART_LENGTH / 2, rb.CART_LENGTH / 2
    y0, y1 = -rb.CART_WIDTH / 2, rb.CART_WIDTH / 2
    if arm_point is not None:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = arm_point[0] - x, arm_point[1] - y
        gx, gy = c * dx + s * dy, -s * dx + c * dy  # the gripper in the cart frame
        x0, x1 = min(x0, gx - 0.05), max(x1, gx + 0.05)
        y0, y1 = min(y0, gy - 0.05), max(y1, gy + 0.05)
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2]), np.array([x1 - x0, y1 - y0])


def future_poses(pose: Pose2, v: float, w: float, times: np.ndarray) -> np.ndarray:
    """(T, 3) poses of a unicycle holding forward speed v and turn rate w."""
    x, y, yaw = pose
    if abs(w) < 1e-6:
        return np.stack(
            [
                x + v * times * math.cos(yaw),
                y + v * times * math.sin(yaw),
                np.full_like(times, yaw),
            ],
            -1,
        )
    r = v / w
    yaws = yaw + w * times
    return np.stack(
        [x + r * (np.sin(yaws) - math.sin(yaw)), y - r * (np.cos(yaws) - math.cos(yaw)), yaws], -1
    )


def reference_panel(
    objects: Sequence[TruthObject],
    robot_pose: Pose2,
    robot_twist: tuple[float, float],  # forward speed m/s, turn rate rad/s
    *,
    arm_point: Sequence[float] | None,
    target_id: int | None,
    destination_id: int | None,
    grasped_ids: Sequence[int],
    geometry: RoiGeometry | None = None,
) -> dict[str, list[int]]:
    """The three annotators' ROIs of one instant (object ids, sorted), DESIGN §8."""
    g = geometry or RoiGeometry()
    grasped = set(grasped_ids)
    others = [o for o in objects if o.id not in grasped]
    now, path_s, reach = _gaps(objects, others, robot_pose, robot_twist, arm_point, grasped, g)
    near = set(grasped)
    task: set[int] = set()
    for o, gap_now, gap_path in zip(others, now, path_s, strict=True):
        if gap_now <= g.near_margin or gap_path[0] <= g.path_margin:
            near.add(o.id)
        if gap_path[1] <= g.path_margin:
            task.add(o.id)
    goals = [i for i in (target_id, destination_id) if i is not None]
    if target_id is not None and target_id in grasped:
        goals = [i for i in goals if i != target_id]  # the target until it is grasped
    gap_of = {o.id: gap for o, gap in zip(others, reach, strict=True)}
    task |= {i for i in goals if gap_of.get(i, math.inf) <= g.task_reach_m}
    return {
        "near": sorted(near),
        "task": sorted(near | task),
        "plan": sorted(near | set(goals)),
    }


def _gaps(
    objects: Sequence[TruthObject],
    others: Sequence[TruthObject],
    robot_pose: Pose2,
    robot_twist: tuple[float, float],
    arm_point: Sequence[float] | None,
    grasped: set[int],
    g: RoiGeometry,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per object of `others`: footprint gap to the robot (cart, gripper, load) now; the
    least gap along the path over horizon_s and task_horizon_s (N, 2); the gap now to the
    cart and gripper alone (the reach of `task`)."""
    if not others:
        return np.zeros(0), np.zeros((0, 2)), np.zeros(0)
    x, y, yaw = robot_pose
    c, s = math.cos(yaw), math.sin(yaw)
    centre, extent = cart_rectangle(robot_pose, arm_point)
    parts = [(centre, extent, 0.0)]
    by_id = {o.id: o for o in objects}
    for gid in sorted(grasped):
        held = by_id.get(gid)
        if held is not None:  # what the robot carries moves with it
            dx, dy = held.position[0] - x, held.position[1] - y
            parts.append(
                (
                    np.array([c * dx + s * dy, -s * dx + c * dy]),
                    np.array(held.size[:2]),
                    held.yaw - yaw,
                )
            )
    v, w = robot_twist
    moving = abs(v) > 1e-3 or abs(w) > 1e-3
    n = int(round(g.task_horizon_s / g.sample_s)) if moving else 0
    n_short = int(round(g.horizon_s / g.sample_s)) if moving else 0
    poses = future_poses(robot_pose, v, w, np.arange(n + 1) * g.sample_s)  # row 0: now
    centres, yaws, extents = [], [], []
    for pc, pe, pyaw in parts:
        cc, ss = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        centres.append(
            np.stack(
                [poses[:, 0] + cc * pc[0] - ss * pc[1], poses[:, 1] + ss * pc[0] + cc * pc[1]], -1
            )
        )
        yaws.append(poses[:, 2] + pyaw)
        extents.append(np.broadcast_to(pe, (len(poses), 2)))
    robot = footprints(np.concatenate(centres), np.concatenate(yaws), np.concatenate(extents))
    obj = footprints(
        np.array([o.position[:2] for o in others]),
        np.array([o.yaw for o in others]),
        np.array([o.size[:2] for o in others]),
    )
    dist = polygon_distances(robot, obj).reshape(len(parts), len(poses), len(others))
    now = dist[:, 0, :].min(axis=0)
    never = np.full(len(others), np.inf)
    short = dist[:, 1 : n_short + 1, :].min(axis=(0, 1)) if n_short else never
    long = dist[:, 1 : n + 1, :].min(axis=(0, 1)) if n else never
    return now, np.stack([short, long], -1), dist[0, 0, :]
