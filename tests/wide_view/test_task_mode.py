"""The task mode on hand-made track sequences (agents.wide_view.task_mode).

Frames at 15 per second. The body is the cart's floor centre, the gripper its reach point
(x, y, height); objects are the wide view's tracks. Each sequence says in its comments what
the estimator must make of it, from its defaults: the body drives above 0.06 m/s, the arm
works when the gripper's reach or height changes faster than 0.06 m/s (fitted over 0.5 s,
once the frames span 0.25 s), and the gripper rests below 0.05 m/s.
"""

from __future__ import annotations

import math

import pytest

from agents.perception.end_effector import ArmObservation, farthest_point
from agents.wide_view.task_mode import TaskModeEstimator, TaskModeParams, fitted_rate
from team.messages import NameProbability, TaskEstimate, TaskMode, TrackedObject

DT = 1.0 / 15.0


def track(
    object_id: int,
    position: tuple[float, float, float],
    size: tuple[float, ...],
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> TrackedObject:
    return TrackedObject(
        id=object_id,
        names=[NameProbability("pipe", 1.0)],
        position=position,
        velocity=velocity,
        size=(size[0], size[1], size[2]),
        box=(0.0, 0.0, 1.0, 1.0),
    )


def arm(body: tuple[float, float], reach: float, height: float, heading: float = 0.0):
    """The gripper `reach` ahead of the body along `heading`, `height` above the floor."""
    return ArmObservation(
        body,
        (body[0] + reach * math.cos(heading), body[1] + reach * math.sin(heading), height),
    )


def test_the_fitted_rate_of_a_ramp_is_its_slope() -> None:
    # 0.2 m/s along x and 0 along y, sampled unevenly: the least-squares slope is exact.
    t = [0.0, 0.05, 0.2, 0.3]
    values = [[0.2 * s, 1.0] for s in t]
    assert fitted_rate(t, values) == pytest.approx([0.2, 0.0])
    assert list(fitted_rate([1.0], [[3.0]])) == [0.0]  # one sample: no rate


def test_the_farthest_points_of_the_robot_are_its_gripper() -> None:
    # A cart's points within 0.36 m of its centre and an arm out to 0.6 m along +y: the 3 %
    # farthest (at least four points) lie at the arm's end, at its height.
    cart = [(x / 10, y / 10, 0.25) for x in range(-3, 4) for y in range(-2, 3)]
    arm_points = [(0.0, 0.3 + 0.01 * k, 0.4) for k in range(31)]
    tip = farthest_point(cart + arm_points, (0.0, 0.0))
    assert tip is not None
    # the four farthest: y = 0.60, 0.59, 0.58, 0.57 -> mean 0.585
    assert tip == pytest.approx((0.0, 0.585, 0.4))
    assert farthest_point([(0.0, 0.0, 0.0)] * 3, (0.0, 0.0)) is None  # too few points


def test_a_standing_base_with_a_moving_gripper_manipulates_then_grasps() -> None:
    # The body stands at the origin. The gripper comes down from the stow point (0.45 m out,
    # 0.55 m up) to a pipe lying 0.62 m ahead, in 1 s: its reach grows 0.17 m/s and its
    # height falls 0.40 m/s, both above 0.06: manipulation once the frames span 0.25 s
    # (before that no rate counts: the first frame at 0.267 s). Then it rests on the pipe
    # (0.15 m up: below the pipe's top 0.05 plus 0.12). Once the 0.5 s window holds only
    # resting frames, the fitted speed is 0 < 0.05 and the gripper rests at an object it
    # does not hold: grasp.
    pipe = track(7, (0.62, 0.0, 0.025), (0.05, 0.8, 0.05))
    est = TaskModeEstimator()
    modes: dict[float, TaskEstimate] = {}
    for k in range(40):  # 0 .. 2.6 s
        t = k * DT
        s = min(t, 1.0)
        out = est.update(t, None, arm((0.0, 0.0), 0.45 + 0.17 * s, 0.55 - 0.40 * s), [pipe])
        assert out is not None
        modes[round(t, 3)] = out
    by_time = sorted(modes.items())
    assert all(e.mode is TaskMode.NAVIGATION for t, e in by_time if t < 0.25)  # no rate yet
    assert all(e.mode is TaskMode.MANIPULATION for t, e in by_time if 0.25 < t <= 1.0)
    resting = [e for t, e in by_time if t >= 1.55]
    assert resting and all(e.mode is TaskMode.GRASP for e in resting)
    # the object it works on is the pipe, a target (nothing is held yet), and the message
    # carries the gripper where it rests
    assert [(o.id, o.role) for o in resting[-1].objects] == [(7, "target")]
    assert resting[-1].end_effector == pytest.approx((0.62, 0.0, 0.15))
    # the mode began with the first grasp frame: once the ramp's tail in the window fits
    # below 0.05 m/s, after the gripper stopped at 1.0 s and before the window is clean
    first_grasp = min(e.stamp for _, e in by_time if e.mode is TaskMode.GRASP)
    assert resting[-1].since == pytest.approx(first_grasp)
    assert 1.0 < first_grasp <= 1.55


def test_a_driving_base_navigates_and_turning_on_the_spot_is_no_manipulation() -> None:
    # The body drives along +x at 0.35 m/s with the gripper rigidly 0.58 m ahead, 0.48 m up
    # (carrying): the body's fitted speed 0.35 > 0.06 and faster than an approach (0.22):
    # navigation, though a crate stands 0.5 m ahead of the gripper at the end.
    crate = track(3, (2.0, 0.0, 0.15), (0.3, 0.3, 0.3))
    est = TaskModeEstimator()
    for k in range(30):
        t = k * DT
        out = est.update(t, None, arm((0.35 * t, 0.0), 0.58, 0.48), [crate])
        assert out is not None and out.mode is TaskMode.NAVIGATION
    # Then it stops and turns on the spot at 1 rad/s: the gripper sweeps round the body at
    # 0.58 m/s, but its reach and height stay: the arm does not work, navigation still.
    est = TaskModeEstimator()
    for k in range(30):
        t = k * DT
        out = est.update(t, None, arm((1.0, 1.0), 0.58, 0.48, heading=1.0 * t), [])
        assert out is not None and out.mode is TaskMode.NAVIGATION
    # A slow correction (0.3 rad/s: the gripper sweeps round at 0.17 m/s, under the 0.3 of
    # a turn) while its farthest points, seen turning, shift 2 cm in and out each second:
    # the reach seems to change at up to 0.13 m/s (> 0.06), but slower than the gripper
    # sweeps round, and its height stays: navigation.
    est = TaskModeEstimator()
    for k in range(30):
        t = k * DT
        reach = 0.58 + 0.02 * math.sin(2 * math.pi * t)
        out = est.update(t, None, arm((1.0, 1.0), reach, 0.48, heading=0.3 * t), [])
        assert out is not None and out.mode is TaskMode.NAVIGATION, t


def test_a_slow_drive_to_an_object_is_an_approach() -> None:
    # 0.15 m/s (above 0.06, below 0.22) towards a pipe lying across the way 1.1 m ahead of
    # the body: its footprint circle (radius (0.05 + 0.8) / 4 = 0.21 m) starts 1.1 - 0.45 -
    # 0.21 = 0.44 m ahead of the gripper, within 1.0 m: approach, once the frames span
    # 0.25 s (the fifth frame, at 0.267 s).
    pipe = track(5, (1.1, 0.0, 0.025), (0.05, 0.8, 0.05))
    est = TaskModeEstimator()
    outs = [
        est.update(k * DT, None, arm((0.15 * k * DT, 0.0), 0.45, 0.55), [pipe]) for k in range(10)
    ]
    assert all(o is not None and o.mode is TaskMode.APPROACH for o in outs[4:])
    # the same speed backing away from it (facing it, the gripper 0.35 m from its edge,
    # driving -x): the pipe lies behind the way it goes: navigation
    est = TaskModeEstimator()
    outs = [
        est.update(k * DT, None, arm((0.3 - 0.15 * k * DT, 0.0), 0.45, 0.55), [pipe])
        for k in range(10)
    ]
    assert all(o is not None and o.mode is TaskMode.NAVIGATION for o in outs)


def test_a_grasp_then_a_lift_holds_the_object_and_a_set_down_releases_it() -> None:
    # The whole grasp, standing: the gripper descends onto a pencil (0.5 s), rests on it for
    # 0.8 s (grasp: the fingers round it, the upright pencil may read lifted, but it does
    # not move), then lifts it 0.2 m in 0.5 s: the pencil's bottom leaves the floor (above
    # 0.03 m) next to the gripper and it moves (0.375 m/s > 0.05), so it is held, and the
    # arm works: manipulation.
    # Then the gripper lowers it over a holder until the pencil stands in it and rests:
    # holding, down over another object's footprint: release. Then it rises without it
    # (0.25 m away, more than 0.2): nothing held any more.
    est = TaskModeEstimator()
    body = (0.0, 0.0)
    holder = track(9, (0.62, 0.3, 0.05), (0.1, 0.1, 0.1))
    # t, gripper height, pencil z, y, the pencil's speed (vertical, sideways)
    frames: list[tuple[float, float, float, float, float, float]] = []
    t = 0.0
    lift = 0.2 / (8 * DT)
    for k in range(8):  # descend 0.35 -> 0.15
        frames.append((t, 0.35 - 0.2 * k / 7, 0.1, 0.0, 0.0, 0.0))
        t += DT
    for _ in range(12):  # rest on it
        frames.append((t, 0.15, 0.1, 0.0, 0.0, 0.0))
        t += DT
    for k in range(8):  # lift 0.2 m with the pencil
        frames.append((t, 0.15 + 0.2 * (k + 1) / 8, 0.1 + 0.2 * (k + 1) / 8, 0.0, lift, 0.0))
        t += DT
    for k in range(8):  # carry across to the holder, 0.3 m sideways, at that height
        y = 0.3 * (k + 1) / 8
        frames.append((t, 0.35, 0.3, y, 0.0, 1.5 * lift))
        t += DT
    for k in range(8):  # lower it into the holder: its bottom 0.08 m up, inside the rim
        frames.append((t, 0.35 - 0.1 * (k + 1) / 8, 0.3 - 0.1 * (k + 1) / 8, 0.3, -lift / 2, 0.0))
        t += DT
    for _ in range(12):  # rest: the fingers open
        frames.append((t, 0.25, 0.2, 0.3, 0.0, 0.0))
        t += DT
    for k in range(8):  # rise without it
        frames.append((t, 0.25 + 0.3 * (k + 1) / 8, 0.2, 0.3, 0.0, 0.0))
        t += DT
    modes = []
    for stamp, height, pencil_z, y, vz, vy in frames:
        pencil = track(4, (0.62, y, pencil_z), (0.04, 0.04, 0.2), (0.0, vy, vz))
        gripper = ArmObservation(body, (0.62, y, height))
        out = est.update(stamp, None, gripper, [pencil, holder])
        assert out is not None
        modes.append((stamp, out))
    rest_end = 20 * DT
    grasping = [o for s, o in modes if rest_end - 0.3 <= s < rest_end]
    assert grasping and all(o.mode is TaskMode.GRASP for o in grasping)
    lifting = [o for s, o in modes if rest_end + 0.1 <= s < rest_end + 8 * DT]
    assert lifting and all(o.mode is TaskMode.MANIPULATION for o in lifting)
    assert any(o.role == "held" and o.id == 4 for o in lifting[-1].objects)
    release_end = 56 * DT
    releasing = [o for s, o in modes if release_end - 0.3 <= s < release_end]
    assert releasing and all(o.mode is TaskMode.RELEASE for o in releasing)
    # while it releases, the objects it works on: the pencil held, the holder its target
    roles = {(o.id, o.role) for o in releasing[-1].objects}
    assert roles == {(4, "held"), (9, "target")}
    assert est.held is None and not est.holding  # after rising 0.3 m above it


def test_without_the_robot_there_is_no_estimate_and_bad_settings_are_refused() -> None:
    assert TaskModeEstimator().update(1.0, None, None, []) is None
    with pytest.raises(ValueError, match="task.window_s"):
        TaskModeParams(window_s=0.0)
    with pytest.raises(ValueError, match="drive_leave_mps"):
        TaskModeParams(drive_enter_mps=0.05, drive_leave_mps=0.08)
