"""Motion on a kinematic base: jerk-limited arrival, camera on the ROI, safety, wheels."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from agents.local_view.kinematics import (
    OmniGeometry,
    body_to_world,
    body_twist,
    wheel_speeds,
    wrap_angle,
)
from agents.local_view.motion import (
    MotionCommand,
    MotionController,
    MotionParams,
    Obstacle,
    detour,
    safety_filter,
)
from agents.local_view.safety import SafetyParams

# Pinned (a 0.25 m base), not the defaults, so that the worked numbers below stay true.
PARAMS = MotionParams()
SAFETY = SafetyParams(distance_m=0.3, obstacle_margin_m=0.0, footprint_radius_m=0.25)
GEOMETRY = OmniGeometry()
DT = 0.05


def drive(
    start: tuple[float, float, float],
    target: tuple[float, float, float] | None,
    aim: tuple[float, float] | None,
    obstacles: Callable[[float], list[Obstacle]],
    seconds: float,
) -> tuple[np.ndarray, np.ndarray, list[MotionCommand]]:
    """An ideal base: the wheels' speeds become the motion exactly, odometry is the truth."""
    controller = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    pose = start
    velocity = (0.0, 0.0, 0.0)
    poses, velocities, commands = [], [], []
    for i in range(int(seconds / DT)):
        cmd = controller.step(pose, velocity, target, aim, obstacles(i * DT))
        velocity = body_to_world(body_twist(cmd.wheels, GEOMETRY), pose[2])
        pose = (
            pose[0] + velocity[0] * DT,
            pose[1] + velocity[1] * DT,
            wrap_angle(pose[2] + velocity[2] * DT),
        )
        poses.append(pose)
        velocities.append(velocity)
        commands.append(cmd)
    return np.array(poses), np.array(velocities), commands


def no_obstacles(_t: float) -> list[Obstacle]:
    return []


def jerk_and_acceleration(velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    acc = np.diff(velocities[:, :2], axis=0) / DT
    jerk = np.diff(acc, axis=0) / DT
    return np.linalg.norm(jerk, axis=1), np.linalg.norm(acc, axis=1)


def test_arrives_on_a_jerk_limited_trajectory() -> None:
    # 3 m along x at 0.5 m/s, 0.8 m/s², 3 m/s³: about 6 s plus ramps; 10 s is ample.
    poses, velocities, commands = drive(
        (0.0, 0.0, 0.0), (3.0, 0.0, math.pi), None, no_obstacles, 10
    )
    assert poses[-1, :2] == pytest.approx((3.0, 0.0), abs=0.01)
    assert abs(wrap_angle(poses[-1, 2] - math.pi)) < 0.02
    assert commands[-1].arrived
    jerk, acc = jerk_and_acceleration(velocities)
    assert jerk.max() <= PARAMS.max_jerk * 1.05
    assert acc.max() <= PARAMS.max_acceleration * 1.05
    assert np.linalg.norm(velocities[:, :2], axis=1).max() <= PARAMS.max_speed + 1e-9


def test_diagonal_travel_respects_the_planar_speed_limit() -> None:
    _, velocities, _ = drive((0.0, 0.0, 0.0), (2.0, 2.0, 0.0), None, no_obstacles, 10)
    assert np.linalg.norm(velocities[:, :2], axis=1).max() <= PARAMS.max_speed + 1e-6


def test_a_new_target_across_the_motion_is_reached_at_full_speed() -> None:
    # Cruising along +x, the target jumps to 2 m along -y (and 5 cm along x): the x axis
    # must brake its 0.5 m/s although the new line hardly uses it. Braking, turning and
    # 2 m at 0.5 m/s take about 5 s. When that axis kept only its share of the limits, time
    # synchronisation held the whole move to its slow braking: a second without progress,
    # 6 s in all (in `team eval viewpoint`, with the target moving on, seconds at 0.19 m/s).
    controller = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    pose, velocity = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    target: tuple[float, float, float] = (5.0, 0.0, 0.0)
    for i in range(int(8.0 / DT)):
        if i == int(2.0 / DT):
            target = (pose[0] + 0.05, pose[1] - 2.0, 0.0)
        cmd = controller.step(pose, velocity, target, None, [])
        velocity = body_to_world(body_twist(cmd.wheels, GEOMETRY), pose[2])
        pose = (
            pose[0] + velocity[0] * DT,
            pose[1] + velocity[1] * DT,
            wrap_angle(pose[2] + velocity[2] * DT),
        )
        if i == int(2.0 / DT) + int(5.5 / DT):
            break
    assert math.dist(pose[:2], target[:2]) < 0.05
    assert math.hypot(velocity[0], velocity[1]) <= PARAMS.max_speed + 1e-6


def test_camera_stays_on_the_roi_while_moving() -> None:
    # Driving from (0, 0) to (1, 2) while the ROI sits at (2, 0), starting with the camera
    # facing away: the heading turns toward the ROI at once — π rad at 1.5 rad/s with the
    # ramps is about 2.5 s — and then tracks the ROI's bearing as the base travels, though
    # the target pose's own yaw (−π/2) points elsewhere.
    aim = (2.0, 0.0)
    poses, _, _ = drive((0.0, 0.0, math.pi), (1.0, 2.0, -math.pi / 2), aim, no_obstacles, 8)
    bearing = np.arctan2(aim[1] - poses[:, 1], aim[0] - poses[:, 0])
    error = np.degrees(np.abs((bearing - poses[:, 2] + math.pi) % (2 * math.pi) - math.pi))
    assert error[int(2.5 / DT) :].max() < 25.0  # inside the 60° field of view
    assert error[int(3.5 / DT) :].max() < 5.0
    assert poses[-1, :2] == pytest.approx((1.0, 2.0), abs=0.02)


def test_goes_round_an_obstacle_in_the_way_and_keeps_the_safety_distance() -> None:
    # A 0.2 m post at (1.5, 0) straight between start and target: the base detours round it,
    # never closer than the 0.3 m safety distance, and still arrives.
    post = [Obstacle(1.5, 0.0, 0.2)]
    poses, velocities, commands = drive(
        (0.0, 0.0, 0.0), (3.0, 0.0, math.pi), (4.0, 0.0), lambda _t: post, 12
    )
    assert min(c.clearance_m for c in commands) >= SAFETY.distance_m - 1e-3
    assert poses[-1, :2] == pytest.approx((3.0, 0.0), abs=0.02)
    jerk, _ = jerk_and_acceleration(velocities)
    assert jerk.max() <= 2.0 * PARAMS.max_jerk


def test_gives_way_to_the_working_robot_driving_at_it() -> None:
    # The base holds (2, 0); the working robot (0.35 m footprint) drives at it along +x at
    # 0.2 m/s from x = 0. The base backs away instead of letting the gap close.
    def robot(t: float) -> list[Obstacle]:
        return [Obstacle(0.2 * t, 0.0, 0.35, 0.2, 0.0)]

    _, _, commands = drive((2.0, 0.0, 0.0), (2.0, 0.0, 0.0), None, robot, 8)
    assert min(c.clearance_m for c in commands) >= SAFETY.distance_m - 0.02


def test_safety_filter_cases() -> None:
    post = [Obstacle(1.0, 0.0, 0.2)]
    # Gap above safety: 1.0 − 0.2 − 0.25 − 0.3 = 0.25 m; closing allowed at 2/s · 0.25 = 0.5 m/s.
    (vx, _), limited = safety_filter((0.0, 0.0), (0.4, 0.0), None, post, PARAMS, SAFETY)
    assert (vx, limited) == (0.4, False)
    (vx, vy), limited = safety_filter((0.0, 0.0), (0.8, 0.0), None, post, PARAMS, SAFETY)
    assert limited and vx == pytest.approx(0.5)
    # Moving away is never limited.
    assert safety_filter((0.0, 0.0), (-0.5, 0.0), None, post, PARAMS, SAFETY) == (
        (-0.5, 0.0),
        False,
    )
    # Inside the safety distance: pushed out even with no command.
    (vx, _), limited = safety_filter((0.5, 0.0), (0.0, 0.0), None, post, PARAMS, SAFETY)
    assert limited and vx < 0.0


def test_detour_passes_on_the_side_the_line_passes() -> None:
    # Post slightly below the line from (0, 0) to (3, 0): pass above it (y > 0).
    wp = detour((0.0, 0.0), (3.0, 0.0), [Obstacle(1.5, -0.05, 0.2)], PARAMS, SAFETY)
    assert wp[1] > 0.0
    wp = detour((0.0, 0.0), (3.0, 0.0), [Obstacle(1.5, 0.05, 0.2)], PARAMS, SAFETY)
    assert wp[1] < 0.0
    # Nothing in the way: straight to the goal.
    assert detour((0.0, 0.0), (3.0, 0.0), [Obstacle(1.5, 2.0, 0.2)], PARAMS, SAFETY) == (3.0, 0.0)


def test_the_path_goes_round_the_roi_but_is_not_held_out_of_it() -> None:
    # The ROI (a circle about its centroid) lies on the straight line to the target, a
    # little north of it: the base heads south of it, and without the circle straight on.
    roi = [Obstacle(1.5, 0.05, 0.4)]
    straight = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    around = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    pose, still = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for _ in range(5):
        plain = straight.step(pose, still, (3.0, 0.0, 0.0), None, [])
        detoured = around.step(pose, still, (3.0, 0.0, 0.0), None, [], roi)
    assert abs(plain.velocity_world[1]) < 1e-9 and plain.velocity_world[0] > 0.0
    assert detoured.velocity_world[1] < -1e-3 and detoured.velocity_world[0] > 0.0
    # Inside the circle nothing pushes it out: with the target inside too, it goes there.
    inside = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    for _ in range(5):
        cmd = inside.step((1.4, 0.0, 0.0), still, (1.7, 0.0, 0.0), None, [], roi)
    assert cmd.velocity_world[0] > 0.0 and abs(cmd.velocity_world[1]) < 1e-9


def test_commands_are_consistent_wheel_speeds() -> None:
    controller = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    cmd = controller.step((0.0, 0.0, 0.3), (0.2, 0.1, 0.0), (2.0, 1.0, 0.0), (3.0, 1.0), [])
    assert cmd.wheels == pytest.approx(wheel_speeds(cmd.twist, GEOMETRY))
    assert body_to_world(cmd.twist, 0.3) == pytest.approx(cmd.velocity_world)


def test_without_a_target_it_comes_to_rest() -> None:
    controller = MotionController(PARAMS, GEOMETRY, SAFETY, DT)
    pose, velocity = (0.0, 0.0, 0.0), (0.4, 0.0, 0.0)
    for _ in range(60):
        cmd = controller.step(pose, velocity, None, None, [])
        velocity = cmd.velocity_world
        pose = (pose[0] + velocity[0] * DT, pose[1], pose[2])
    assert max(abs(v) for v in cmd.twist) < 1e-3
