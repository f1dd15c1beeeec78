"""The close view's pose for a hand-made end effector and hole (agents.local_view.close_view).

The working robot stands at the origin (kept-clear circle 0.65 m, the local view's default),
its gripper 0.62 m ahead along +x. The base (footprint 0.18 m) must keep 0.3 m + the 0.05 m
margin from every object's and the robot's circle: a pose at least 0.65 + 0.18 + 0.35 =
1.18 m from the robot's centre.
"""

from __future__ import annotations

import math

import numpy as np

from agents.local_view.close_view import (
    CloseView,
    CloseViewParams,
    choose_close_view,
    close_scene,
)
from agents.local_view.safety import SafetyParams
from agents.local_view.viewpoint import (
    CameraModel,
    Scene,
    SceneObject,
    ViewpointParams,
    WorkingRobot,
    clearance_of,
)
from team.messages import TaskEstimate, TaskMode, TaskObject

ROBOT = WorkingRobot((0.0, 0.0), radius=0.65, height=0.9, body_radius=0.36)
SAFETY = SafetyParams()


def estimate(
    objects: list[TaskObject],
    mode: TaskMode = TaskMode.MANIPULATION,
    stamp: float = 10.0,
    end_effector: tuple[float, float, float] = (0.62, 0.0, 0.38),
) -> TaskEstimate:
    return TaskEstimate(stamp, 1, mode, stamp, end_effector, objects, (0.0, 0.0, 0.0))


def clearance(pose: tuple[float, float, float], scene: Scene) -> float:
    return float(clearance_of(np.array([pose[:2]]), scene, SAFETY.footprint_radius_m)[0])


def test_a_peg_over_its_hole_is_seen_from_the_side_of_the_arm() -> None:
    # The pencil hangs in the gripper right over the holder: the gap is vertical, so the
    # gap side is across the arm (the robot-to-gripper line, +x): a line of sight along ±y.
    # Seen along the arm, from behind the gripper, the robot would stand in the way (and
    # within its safety circle); from beyond it the gap is seen end-on past the fingers.
    pencil = TaskObject(4, "held", (0.62, 0.0, 0.2), (0.04, 0.04, 0.2))
    holder = TaskObject(9, "target", (0.62, 0.0, 0.05), (0.1, 0.1, 0.1))
    scene = Scene(
        members=[], others=[SceneObject(12, (0.6, -1.4, 0.15), (0.3, 0.3, 0.3))], robot=ROBOT
    )
    task = estimate([pencil, holder])
    chosen = choose_close_view(
        task,
        scene,
        (2.0, 0.0, math.pi),
        CameraModel(),
        ViewpointParams(),
        SAFETY,
        CloseViewParams(),
    )
    assert chosen is not None
    x, y, yaw = chosen.target
    work = np.array([0.62, 0.0])
    sight = work - np.array([x, y])
    # across the arm: the line of sight within 30° of ±y, so |sin| to the arm line >= 0.87
    assert abs(sight[1]) / np.linalg.norm(sight) >= math.cos(math.radians(30))
    assert chosen.breakdown["gap"] >= 0.86
    # on a close ring (1.15 .. 1.6 m from the work point), facing it
    assert 1.1 <= float(np.linalg.norm(sight)) <= 1.65
    assert abs(math.remainder(yaw - math.atan2(sight[1], sight[0]), 2 * math.pi)) < 0.3
    # the safety distance kept: from the robot, the holder and the crate on the -y side
    built = close_scene(task, scene, CloseViewParams())
    assert built is not None
    assert clearance(chosen.target, built[0]) >= SAFETY.view_clearance_m
    assert math.hypot(x, y) >= 0.65 + 0.18 + 0.35
    assert chosen.breakdown["all_visible"] == 1.0


def test_a_planar_gap_is_seen_across_it_from_the_free_side() -> None:
    # The pipe in the gripper, 0.6 m short of the valve along +y: the gap lies along y, so
    # the gap side looks along x. From -x the robot is in the way (inside its safety
    # circle), so the view stands on the +x side, beyond the gripper.
    pipe = TaskObject(3, "held", (0.62, 0.0, 0.1), (0.06, 0.8, 0.06))
    valve = TaskObject(5, "target", (0.62, 0.6, 0.1), (0.2, 0.2, 0.2))
    scene = Scene(members=[], robot=ROBOT)
    task = estimate([pipe, valve], end_effector=(0.62, 0.0, 0.3))
    chosen = choose_close_view(
        task,
        scene,
        (0.6, 2.0, -math.pi / 2),
        CameraModel(),
        ViewpointParams(),
        SAFETY,
        CloseViewParams(),
    )
    assert chosen is not None
    x, y, _ = chosen.target
    work = np.mean([[0.62, 0.0], [0.62, 0.0], [0.62, 0.6]], axis=0)  # gripper, pipe, valve
    sight = work - np.array([x, y])
    assert x > 0.62 + 1.0  # the free side
    assert abs(sight[0]) / np.linalg.norm(sight) >= math.cos(math.radians(30))
    built = close_scene(task, scene, CloseViewParams())
    assert built is not None
    assert clearance(chosen.target, built[0]) >= SAFETY.view_clearance_m


def test_the_close_view_holds_while_the_robot_works_and_ends_when_it_drives_on() -> None:
    # Chosen once when the work starts; the gripper moving 5 cm each tick does not move it
    # (no switch). Navigation for less than leave_after_s (1 s) keeps it; longer ends it.
    view = CloseView(CloseViewParams(), ViewpointParams(), SAFETY)
    scene = Scene(members=[], robot=ROBOT)
    holder = TaskObject(9, "target", (0.62, 0.0, 0.05), (0.1, 0.1, 0.1))
    targets = []
    for k in range(6):
        task = estimate([holder], stamp=10.0 + 0.1 * k, end_effector=(0.62, 0.05 * k, 0.4))
        view.on_task(task, now_wall=100.0 + 0.1 * k)
        chosen = view.target(scene, (2.0, 0.0, math.pi), CameraModel(), 100.0 + 0.1 * k)
        assert chosen is not None
        targets.append(chosen.target)
    assert len(set(targets)) == 1 and view.switches == 0
    view.on_task(estimate([holder], TaskMode.NAVIGATION, stamp=10.6), 100.6)
    assert view.target(scene, (2.0, 0.0, math.pi), CameraModel(), 100.6) is not None
    view.on_task(estimate([holder], TaskMode.NAVIGATION, stamp=11.7), 101.7)
    assert view.target(scene, (2.0, 0.0, math.pi), CameraModel(), 101.7) is None
    assert not view.active
    # a monitor that is not the main one never takes it; nor does a stale estimate
    other = CloseView(CloseViewParams(main_monitor=False), ViewpointParams(), SAFETY)
    other.on_task(estimate([holder]), 100.0)
    assert other.target(scene, (2.0, 0.0, math.pi), CameraModel(), 100.0) is None
    view.on_task(estimate([holder]), 100.0)
    assert view.target(scene, (2.0, 0.0, math.pi), CameraModel(), 102.0) is None


def test_the_core_takes_the_close_view_while_the_robot_works_and_then_the_roi_view() -> None:
    # The local view's core with a ROI proposal (a valve) and the robot's track: with a
    # manipulation estimate the main monitor's target is the close view (its key and the
    # breakdown's close_view say so), and the base moves under the close view's gentler
    # limits; 1.2 s of navigation later the ROI view's selector has it again.
    from agents.local_view.close_view import CLOSE
    from agents.local_view.config import LocalViewConfig
    from agents.local_view.core import LocalViewCore
    from team.messages import (
        LocalOdometry,
        RelationEntry,
        RobotTrack,
        RoiMember,
        RoiProposal,
    )

    config = LocalViewConfig(own_perception=False)
    core = LocalViewCore(config, None)
    robot = RobotTrack((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 1.0), 0.9)
    valve = RoiMember(
        9,
        "holder",
        (0.62, 0.0, 0.05),
        (0.1, 0.1, 0.1),
        RelationEntry(9, "holder", False, 0.1, 0.0, 0.9, 0.7, 0.85),
    )
    holder = TaskObject(9, "target", (0.62, 0.0, 0.05), (0.1, 0.1, 0.1))
    pose = (2.2, -1.0, math.pi)
    for k in range(3):
        now = 100.0 + 0.05 * k
        core.on_odometry(LocalOdometry(10.0 + 0.05 * k, pose, (0.0, 0.0, 0.0)))
        core.on_proposal(RoiProposal(k + 1, 10.0 + 0.05 * k, 0.5, [valve], [], robot=robot), now)
        core.on_task(estimate([holder], stamp=10.0 + 0.05 * k), now)
        out = core.tick(now)
        assert out.selection is not None and out.selection.key == CLOSE
        assert out.viewpoint is not None and out.viewpoint.breakdown["close_view"] == 1.0
        assert core.motion.params.max_jerk == config.close_view.max_jerk
    core.on_task(estimate([holder], TaskMode.NAVIGATION, stamp=10.2), 100.2)
    core.on_odometry(LocalOdometry(10.2, pose, (0.0, 0.0, 0.0)))
    core.on_proposal(RoiProposal(5, 10.2, 0.5, [valve], [], robot=robot), 100.2)
    assert core.tick(100.2).selection.key == CLOSE  # type: ignore[union-attr]
    core.on_task(estimate([holder], TaskMode.NAVIGATION, stamp=11.4), 101.4)
    core.on_odometry(LocalOdometry(11.4, pose, (0.0, 0.0, 0.0)))
    core.on_proposal(RoiProposal(6, 11.4, 0.5, [valve], [], robot=robot), 101.4)
    out = core.tick(101.4)
    assert out.selection is not None and out.selection.key != CLOSE
    assert core.motion.params == config.motion
