"""DESIGN §8's reference ROI, from ground truth and the scenario alone.

It stands in for the person who says which objects they want watched: the
task's target and destination, the object being carried, every object whose
footprint comes within 0.3 m of the robot's footprint along the robot's path
over the next 2 s, and every object within 0.5 m of the robot now. It must
never use anything a monitor outputs.

The path over the next 2 s is the robot's present motion (its driver's
forward speed and turn rate, ground truth) held for 2 s: at publish time the
simulator cannot know what a human operator will do next, and a scripted
operator changes its command only at waypoints. The robot's footprint is its
cart, stretched to cover the gripper, plus the footprint of what it carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.worker_sim import robots as rb
from agents.worker_sim.geometry import footprint, polygon_distance
from team.messages import Pose2, TruthObject


@dataclass(frozen=True, slots=True)
class RoiGeometry:
    horizon_s: float = 2.0
    path_margin: float = 0.3  # m between footprints along the path
    near_margin: float = 0.5  # m between footprints now
    sample_s: float = 0.1  # path sampling step; 0.05 m at full speed


def robot_footprints(
    pose: Pose2, arm_point: Sequence[float] | None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cart-frame rectangles (centre xy, half extents) covering the cart and the gripper."""
    x0, x1 = -rb.CART_LENGTH / 2, rb.CART_LENGTH / 2
    y0, y1 = -rb.CART_WIDTH / 2, rb.CART_WIDTH / 2
    if arm_point is not None:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = arm_point[0] - x, arm_point[1] - y
        gx, gy = c * dx + s * dy, -s * dx + c * dy  # gripper in the cart frame
        x0, x1 = min(x0, gx - 0.05), max(x1, gx + 0.05)
        y0, y1 = min(y0, gy - 0.05), max(y1, gy + 0.05)
    return [(np.array([(x0 + x1) / 2, (y0 + y1) / 2]), np.array([x1 - x0, y1 - y0]))]


def _object_footprint(obj: TruthObject) -> np.ndarray:
    return footprint(obj.position, obj.yaw, obj.size[0], obj.size[1])


def _robot_polys(pose: Pose2, local_rects: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for centre, ext in local_rects:
        wx = x + c * centre[0] - s * centre[1]
        wy = y + s * centre[0] + c * centre[1]
        out.append(footprint((wx, wy), yaw, float(ext[0]), float(ext[1])))
    return out


def _advance(pose: Pose2, v: float, w: float, t: float) -> Pose2:
    x, y, yaw = pose
    if abs(w) < 1e-6:
        return (x + v * t * math.cos(yaw), y + v * t * math.sin(yaw), yaw)
    r = v / w
    return (
        x + r * (math.sin(yaw + w * t) - math.sin(yaw)),
        y - r * (math.cos(yaw + w * t) - math.cos(yaw)),
        yaw + w * t,
    )


def reference_roi(
    objects: Sequence[TruthObject],
    robot_pose: Pose2,
    robot_twist: tuple[float, float],  # forward speed m/s, turn rate rad/s
    *,
    arm_point: Sequence[float] | None,
    target_ids: Sequence[int],
    grasped_ids: Sequence[int],
    geometry: RoiGeometry | None = None,
) -> list[int]:
    g = geometry or RoiGeometry()
    members = {i for i in target_ids} | set(grasped_ids)
    by_id = {o.id: o for o in objects}
    # what the robot carries moves with it: express its footprint in the cart frame
    carried_rects = []
    x, y, yaw = robot_pose
    c, s = math.cos(yaw), math.sin(yaw)
    for gid in grasped_ids:
        obj = by_id.get(gid)
        if obj is None:
            continue
        dx, dy = obj.position[0] - x, obj.position[1] - y
        centre = np.array([c * dx + s * dy, -s * dx + c * dy])
        carried_rects.append((centre, np.array(obj.size[:2]), obj.yaw - yaw))
    cart_rects = robot_footprints(robot_pose, arm_point)
    others = [o for o in objects if o.id not in members]
    polys = {o.id: _object_footprint(o) for o in others}

    def robot_polys_at(pose: Pose2) -> list[np.ndarray]:
        out = _robot_polys(pose, cart_rects)
        px, py, pyaw = pose
        pc, ps = math.cos(pyaw), math.sin(pyaw)
        for centre, ext, rel_yaw in carried_rects:
            wx = px + pc * centre[0] - ps * centre[1]
            wy = py + ps * centre[0] + pc * centre[1]
            out.append(footprint((wx, wy), pyaw + rel_yaw, float(ext[0]), float(ext[1])))
        return out

    now = robot_polys_at(robot_pose)
    for oid, poly in polys.items():
        if min(polygon_distance(r, poly) for r in now) <= g.near_margin:
            members.add(oid)
    v, w = robot_twist
    if abs(v) > 1e-3 or abs(w) > 1e-3:
        n = int(round(g.horizon_s / g.sample_s))
        for k in range(1, n + 1):
            future = robot_polys_at(_advance(robot_pose, v, w, k * g.sample_s))
            for oid, poly in polys.items():
                if oid in members:
                    continue
                if min(polygon_distance(r, poly) for r in future) <= g.path_margin:
                    members.add(oid)
    return sorted(members)
