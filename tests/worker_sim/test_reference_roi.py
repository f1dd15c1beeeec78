"""DESIGN §8's reference ROI on hand-made situations."""

from __future__ import annotations

import math

from agents.worker_sim.geometry import footprint, polygon_distance
from agents.worker_sim.reference_roi import reference_panel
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


def test_each_annotator_by_rule() -> None:
    # Robot at the origin facing +x at 0.3 m/s: the cart spans x -0.3..0.3, y -0.2..0.2, the
    # gripper stretches it to x 0.5, and the pipe it carries (0.45, 0) to x 0.55. Over 2 s the
    # front reaches 1.15, over 4 s 1.75.
    objects = [
        obj(1, 2.0, 1.2),  # the target: gap now hypot(1.4, 0.9) = 1.66 > 1.5: plan only
        obj(2, 0.7, 0.0),  # edge 0.6, 0.05 from the load now: near (all three)
        obj(3, 1.45, 0.0),  # edge 1.35, 0.2 from the 2 s front: near (all three)
        obj(4, 2.0, 0.0),  # edge 1.9: 0.75 from the 2 s front, 0.15 from the 4 s one: task
        obj(5, -1.5, 0.0),  # behind: nobody's
        obj(6, 0.45, 0.0),  # carried: everybody's
        obj(7, 1.0, 1.0),  # the destination: gap hypot(0.4, 0.7) = 0.81 <= 1.5: task, plan
    ]
    panel = reference_panel(
        objects,
        (0.0, 0.0, 0.0),
        (0.3, 0.0),
        arm_point=(0.45, 0.0, 0.55),
        target_id=1,
        destination_id=7,
        grasped_ids=[6],
    )
    assert panel == {"near": [2, 3, 6], "task": [2, 3, 4, 6, 7], "plan": [1, 2, 3, 6, 7]}


def test_a_grasped_target_and_a_standing_robot() -> None:
    # Standing: no path, only what is within 0.5 m now (the cart's side is at y = 0.2). The
    # target is in the gripper, so it is everybody's as the load and no annotator's as a goal.
    objects = [obj(1, 1.6, 0.0), obj(2, 0.0, 0.75), obj(3, 0.45, 0.0), obj(4, 2.5, 2.5)]
    panel = reference_panel(
        objects,
        (0.0, 0.0, 0.0),
        (0.0, 0.0),
        arm_point=(0.45, 0.0, 0.55),
        target_id=3,
        destination_id=4,
        grasped_ids=[3],
    )
    assert panel["near"] == [2, 3]
    assert panel["task"] == [2, 3]  # the destination is hypot(2.3, 2.2) = 3.2 m away
    assert panel["plan"] == [2, 3, 4]
