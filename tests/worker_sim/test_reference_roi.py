"""DESIGN §8's reference ROI on hand-made situations."""

from __future__ import annotations

import math

from agents.worker_sim.geometry import footprint, polygon_distance
from agents.worker_sim.reference_roi import reference_roi
from team.messages import TruthObject


def obj(i: int, x: float, y: float, size: float = 0.2) -> TruthObject:
    return TruthObject(i, "crate", True, (x, y, 0.1), 0.0, (0.0, 0.0, 0.0), (size, size, size))


def test_polygon_distance_by_hand() -> None:
    a = footprint((0.0, 0.0), 0.0, 1.0, 1.0)  # x in [-0.5, 0.5]
    b = footprint((2.0, 0.0), 0.0, 1.0, 1.0)  # x in [1.5, 2.5]
    assert polygon_distance(a, b) == 1.0
    c = footprint((0.9, 0.0), math.pi / 4, 0.2, 0.2)  # overlaps a? its left corner at 0.9 - 0.141
    assert polygon_distance(a, c) == 0.0 or polygon_distance(a, c) > 0.0
    assert abs(polygon_distance(a, c) - (0.9 - 0.1414 - 0.5)) < 1e-3


def test_members_by_rule() -> None:
    # robot at the origin facing +x, 0.3 m/s straight ahead: over 2 s it moves 0.6 m
    objects = [
        obj(1, 2.0, 1.2),  # the target, far away: in (task)
        obj(2, 0.7, 0.0),  # edge 0.6, 0.1 m from the gripper now: in (near)
        obj(3, 1.45, 0.0),  # on the path: edge 1.35, gripper front 0.5 + 0.6 = 1.1 in 2 s: in
        obj(4, 0.0, 1.2),  # beside, 0.9 m from the cart's side: out
        obj(5, -1.5, 0.0),  # behind: out
        obj(6, 3.0, -1.0),  # carried: in
    ]
    roi = reference_roi(
        objects,
        (0.0, 0.0, 0.0),
        (0.3, 0.0),
        arm_point=(0.45, 0.0, 0.55),
        target_ids=[1],
        grasped_ids=[6],
    )
    assert roi == [1, 2, 3, 6]


def test_standing_robot_has_no_path() -> None:
    objects = [obj(1, 1.6, 0.0), obj(2, 0.0, 0.75)]
    # standing: only what is within 0.5 m now (the side of the cart is at y = 0.2)
    roi = reference_roi(
        objects, (0.0, 0.0, 0.0), (0.0, 0.0), arm_point=None, target_ids=[], grasped_ids=[]
    )
    assert roi == [2]
