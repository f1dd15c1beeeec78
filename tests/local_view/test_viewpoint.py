"""Viewpoint scoring and selection on hand-made scenes whose best view is known."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agents.local_view.safety import SafetyParams
from agents.local_view.viewpoint import (
    CameraModel,
    Scene,
    SceneObject,
    ViewpointParams,
    ViewpointSelector,
    WorkingRobot,
    candidate_poses,
    objects_ahead,
    score_poses,
    sight_blocked,
)

# Pinned here, not the defaults, so that the worked numbers below stay true.
WEIGHTS = {
    "visibility": 0.45,
    "framing": 0.15,
    "centring": 0.15,
    "side": 0.15,
    "travel": 0.10,
    "anticipation": 0.0,
}
# A hand-made scene's parameters, the expected numbers below worked out with them: a
# wider edge margin and framing share than the team runs (ViewpointParams' defaults),
# and the view judged alone (no view_hold_s), so each test isolates one score.
PARAMS = ViewpointParams(
    radii=(1.0, 1.5, 2.0),
    fov_margin=0.15,
    framing_share=0.5,
    view_hold_s=0.0,
    site=(0.0, -2.0, 4.5, 2.0),
    weights=WEIGHTS,
    travel_scale_m=2.0,
)
# The footprint and safety distance the worked numbers use (no obstacle margin).
SAFETY = SafetyParams(distance_m=0.3, obstacle_margin_m=0.0, footprint_radius_m=0.25)
CAMERA = CameraModel(
    hfov=math.radians(60.0),
    vfov=math.radians(46.8),
    height=0.6,
    pitch=math.radians(15.0),
    forward=0.0,
)

TARGET = SceneObject(1, (2.0, 0.0, 0.05), (0.1, 0.1, 0.1))
# A tall box 1 m west of the target hides it from every western candidate.
WALL = SceneObject(2, (1.0, 0.0, 0.3), (0.3, 0.3, 0.6))
# The working robot 0.8 m north of the target, reaching for it along −y.
ROBOT = WorkingRobot((2.0, 0.8), (0.0, 0.0))
SCENE = Scene(members=[TARGET], others=[WALL], robot=ROBOT)


def test_best_view_of_a_hand_made_scene() -> None:
    # The robot->target line runs along y, so the side views look along ±x. West is hidden
    # by the wall; north is the robot; so east. The ring: the camera, 0.6 m high and pitched
    # 15° down, has the target (0.05 m high) on its axis at 0.55 / tan 15° = 2.05 m: the
    # 2.0 m ring centres it best. The base starts on the target's centroid, so travel is the
    # same for every candidate of a ring. Expected: (4.0, 0.0), facing west (yaw π).
    selection = ViewpointSelector(PARAMS, CAMERA, SAFETY).select(SCENE, (2.0, 0.0, 0.0))
    assert selection is not None
    x, y, yaw = selection.target
    assert (x, y) == pytest.approx((4.0, 0.0), abs=1e-9)
    assert abs(math.cos(yaw) + 1.0) < 1e-9
    assert selection.breakdown["all_visible"] == 1.0
    assert selection.breakdown["side"] == pytest.approx(1.0)
    assert selection.candidates[0].pose == selection.target
    assert len(selection.candidates) == PARAMS.top_k
    assert selection.candidates[0].score >= selection.candidates[-1].score


def test_the_occluded_side_and_the_robots_side() -> None:
    poses, keys = candidate_poses(np.array([2.0, 0.0]), PARAMS)
    scores = score_poses(poses, SCENE, (2.0, 0.0), CAMERA, PARAMS, SAFETY)
    west = [i for i, (_, b) in enumerate(keys) if b == 12]
    assert not scores.all_visible[west].any()
    assert (scores.components["visibility"][west] == 0.0).all()
    # The 1.0 m ring due north sits 0.2 m from the robot's centre: inside its footprint.
    north_near = keys.index((0, 6))
    assert not scores.valid[north_near]
    assert scores.total[north_near] == -math.inf


def test_candidates_outside_the_site_are_discarded() -> None:
    # Shrinking the site to x <= 3.5 removes every candidate beyond x = 3.25 (base radius 0.25).
    params = dataclasses.replace(PARAMS, site=(0.0, -2.0, 3.5, 2.0))
    poses, _ = candidate_poses(np.array([2.0, 0.0]), params)
    scores = score_poses(poses, SCENE, (2.0, 0.0), CAMERA, params, SAFETY)
    assert not scores.valid[poses[:, 0] > 3.25].any()


def test_a_low_box_does_not_hide_what_lies_beyond() -> None:
    # Camera at 0.6 m, target at 0.05 m, 2 m apart; a 0.1 m box half-way sees the line of
    # sight pass at about 0.33 m: clear. A 0.6 m box there blocks it.
    cam = np.array([0.0, 0.0, 0.6])
    point = np.array([2.0, 0.0, 0.05])
    centres = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    radii = np.array([0.15, 0.15, 0.15])
    z_lo = np.array([0.0, 0.0, 0.0])
    z_hi = np.array([0.1, 0.6, 0.6])
    assert sight_blocked(cam, point, centres, radii, z_lo, z_hi).tolist() == [False, True, False]


def test_an_obstacle_containing_the_point_does_not_hide_it() -> None:
    # A carried object inside the robot's footprint disc is not hidden by that disc.
    cam = np.array([0.0, 0.0, 0.6])
    point = np.array([2.0, 0.0, 0.3])
    blocked = sight_blocked(
        cam, point, np.array([[2.1, 0.0]]), np.array([0.35]), np.zeros(1), np.array([0.9])
    )
    assert not blocked[0]


def test_members_hide_each_other() -> None:
    # Two tall members in a row along x: from the east the near one hides the far one.
    a = SceneObject(1, (2.0, 0.0, 0.3), (0.2, 0.2, 0.6))
    b = SceneObject(2, (2.5, 0.0, 0.3), (0.2, 0.2, 0.6))
    scene = Scene(members=[a, b])
    poses, keys = candidate_poses(np.array([2.25, 0.0]), PARAMS)
    scores = score_poses(poses, scene, (2.25, 0.0), CAMERA, PARAMS, SAFETY)
    east, north = keys.index((1, 0)), keys.index((1, 6))
    assert not scores.all_visible[east]
    assert scores.all_visible[north]


def test_hysteresis_keeps_the_target_until_beaten_by_the_margin() -> None:
    selector = ViewpointSelector(PARAMS, CAMERA, SAFETY)
    first = selector.select(SCENE, (2.0, 0.0, 0.0), 0.0)
    assert first is not None and first.key == (2, 0)
    # From (3.93, -0.52) the neighbour (2, 23) costs no travel: it scores a little better
    # (travel counts 0.1), but not by the 0.08 margin, so the target stays.
    second = selector.select(SCENE, (3.93, -0.52, 0.0), 5.0)
    assert second is not None and second.key == (2, 0) and not second.switched
    assert second.candidates[0].score > second.score
    # The scene moves 0.3 m along −x: the target moves with it, which is no switch.
    moved = Scene(
        members=[SceneObject(1, (1.7, 0.0, 0.05), (0.1, 0.1, 0.1))],
        others=[SceneObject(2, (0.7, 0.0, 0.3), (0.3, 0.3, 0.6))],
        robot=WorkingRobot((1.7, 0.8)),
    )
    third = selector.select(moved, (3.9, 0.0, 0.0), 6.0)
    assert third is not None and third.key == (2, 0) and not third.switched
    assert third.target[:2] == pytest.approx((3.7, 0.0))
    # A tall box appears east of the target: the current view is hidden, so it switches.
    blocked = Scene(
        members=[TARGET],
        others=[WALL, SceneObject(3, (3.0, 0.0, 0.3), (0.3, 0.3, 0.6))],
        robot=ROBOT,
    )
    fourth = selector.select(blocked, (4.0, 0.0, 0.0), 7.0)
    assert fourth is not None and fourth.switched and fourth.key != (2, 0)
    assert fourth.breakdown["all_visible"] == 1.0
    # The box goes again. Within the dwell time (1.5 s) the new target stays whatever the
    # scores say; after it, it still stays: it sees everything, and the old view is not
    # better by twice the margin (leaving a full view costs a transit).
    back = selector.select(SCENE, (4.0, 0.0, 0.0), 8.0)
    assert back is not None and back.key == fourth.key and not back.switched
    later = selector.select(SCENE, (4.0, 0.0, 0.0), 9.0)
    assert later is not None and later.key == fourth.key and not later.switched
    assert selector.switches == 1


def test_a_member_joining_leaves_the_target_where_it_stands() -> None:
    selector = ViewpointSelector(PARAMS, CAMERA, SAFETY)
    first = selector.select(SCENE, (2.0, 0.0, 0.0), 0.0)
    assert first is not None and first.target[:2] == pytest.approx((4.0, 0.0))
    # A second member 1 m south moves the centroid to (2, -0.5): the same ring and bearing
    # would now be (4, -0.5). The target stays at (4, 0), which sees both members, and
    # nothing beats a full view by twice the margin: no switch, no move.
    joined = Scene(
        members=[TARGET, SceneObject(3, (2.0, -1.0, 0.05), (0.1, 0.1, 0.1))],
        others=[WALL],
        robot=ROBOT,
    )
    second = selector.select(joined, (4.0, 0.0, math.pi), 5.0)
    assert second is not None and not second.switched
    assert second.target[:2] == pytest.approx((4.0, 0.0))
    assert second.breakdown["all_visible"] == 1.0
    # Facing the new centroid.
    assert second.target[2] == pytest.approx(math.atan2(-0.5, -2.0))
    assert selector.switches == 0


def test_a_view_the_robot_is_driving_into_is_not_a_candidate() -> None:
    # The robot 0.8 m north of the target drives east at 0.6 m/s: in a second it stands at
    # (2.6, 0.8), and its reach (radius 0.35) plus the base (0.25) plus the safety distance
    # (0.3) rules out what lies within 0.9 m of there.
    driving = Scene(members=[TARGET], others=[WALL], robot=WorkingRobot((2.0, 0.8), (0.6, 0.0)))
    poses = np.array([[3.0, 1.0, 0.0], [3.0, -1.5, 0.0]])
    now = score_poses(
        poses,
        driving,
        (2.0, 0.0),
        CAMERA,
        dataclasses.replace(PARAMS, robot_lookahead_s=0.0),
        SAFETY,
    )
    ahead = score_poses(poses, driving, (2.0, 0.0), CAMERA, PARAMS, SAFETY)
    # (3.0, 1.0) is 1.02 m from the robot now (0.42 m clear) but 0.45 m from it in a second.
    assert now.valid[0] and not ahead.valid[0]
    assert ahead.clearance[0] == pytest.approx(math.hypot(0.4, 0.2) - 0.35 - 0.25)
    # A pose far from both is a candidate either way, with the same clearance.
    assert now.valid[1] and ahead.valid[1]
    assert ahead.clearance[1] == pytest.approx(now.clearance[1])


def test_no_members_no_viewpoint() -> None:
    assert (
        ViewpointSelector(PARAMS, CAMERA, SAFETY).select(Scene(members=[]), (0.0, 0.0, 0.0)) is None
    )


def test_fov_from_intrinsics() -> None:
    # fx = 320 / (2 tan 30°) gives a 60° horizontal field of view over 320 px.
    fx = 160.0 / math.tan(math.radians(30.0))
    K = np.array([[fx, 0.0, 159.5], [0.0, fx, 119.5], [0.0, 0.0, 1.0]])
    hfov, vfov = CameraModel.fov_from_intrinsics(K, 320, 240)
    assert math.degrees(hfov) == pytest.approx(60.0)
    assert math.degrees(vfov) == pytest.approx(2 * math.degrees(math.atan(120 / fx)))


def test_camera_mount_from_a_frame_pose() -> None:
    # The simulated mast: 0.05 m ahead, 0.88 m up, tilted 20° down, on a base at (1, 2)
    # heading 90°.
    from agents.perception.geometry import look_at

    eye = np.array([1.0, 2.05, 0.88])
    target = eye + np.array([0.0, math.cos(math.radians(20.0)), -math.sin(math.radians(20.0))])
    height, pitch, forward = CameraModel.mount_from_pose(
        look_at(eye, target), (1.0, 2.0, math.pi / 2)
    )
    assert height == pytest.approx(0.88)
    assert math.degrees(pitch) == pytest.approx(20.0)
    assert forward == pytest.approx(0.05)


def test_staying_put_wins_when_the_view_from_here_is_good() -> None:
    # The base already stands 2 m east of the target, facing away: turning on the spot gives
    # the best view there is (the 2.0 m ring's east candidate is the same place), so the
    # target is where it stands, facing the target, and it stays an anchor fixed in the world.
    selector = ViewpointSelector(PARAMS, CAMERA, SAFETY)
    here = (4.0, 0.0, 0.0)
    first = selector.select(SCENE, here)
    assert first is not None and first.target[:2] == pytest.approx(here[:2], abs=1e-9)
    assert abs(math.cos(first.target[2]) + 1.0) < 1e-9
    # Slightly off the ring, 20 cm north of it: still the anchor, not a ring candidate.
    near = (4.0, 0.2, 0.0)
    selector = ViewpointSelector(PARAMS, CAMERA, SAFETY)
    chosen = selector.select(SCENE, near)
    assert chosen is not None and chosen.target[:2] == pytest.approx(near[:2])
    again = selector.select(SCENE, (4.0, 0.25, 0.0))
    assert again is not None and again.target[:2] == pytest.approx(near[:2])
    assert not again.switched


def test_steady_members_ignore_a_flicker() -> None:
    from agents.local_view.viewpoint import SteadyMembers

    steady = SteadyMembers(join_s=0.5, leave_s=1.0)
    a = SceneObject(1, (1.0, 0.0, 0.1), (0.1, 0.1, 0.1))
    b = SceneObject(2, (2.0, 0.0, 0.1), (0.1, 0.1, 0.1))
    # Nothing steady yet: the ROI as it is.
    assert [m.id for m in steady.update([a], 0.0)] == [1]
    assert [m.id for m in steady.update([a], 0.6)] == [1]
    # b shows up for 0.2 s: never counted.
    assert [m.id for m in steady.update([a, b], 0.7)] == [1]
    assert [m.id for m in steady.update([a, b], 0.9)] == [1]
    assert [m.id for m in steady.update([a], 1.0)] == [1]
    # a leaves: it still counts for 1 s at its last place, then it is gone (and the ROI,
    # now b alone and new, counts as it is).
    assert [m.id for m in steady.update([b], 1.5)] == [1]
    assert [m.id for m in steady.update([b], 2.1)] == [2]


def test_the_whole_box_must_be_in_view_not_just_its_centre() -> None:
    # A 1.2 m tall post, centre at 0.6 m, straight ahead of the camera (0.6 m up, 15° down,
    # 46.8° across vertically; the 15 % margin on the half angle's tangent leaves 20.2° of
    # it, so the image's usable top is 5.2° above the horizon). From 2 m the post's top
    # (0.6 m above the lens) is 16.7° up: cut, though its centre is in view. From 8 m it is
    # 4.3° up: inside (beyond 3.5 m depth, so the depth range is opened for this test).
    post = SceneObject(1, (0.0, 0.0, 0.6), (0.1, 0.1, 1.2))
    camera = dataclasses.replace(CAMERA, depth_range=(0.1, 10.0))
    params = dataclasses.replace(PARAMS, site=(-10.0, -10.0, 10.0, 10.0), predict_s=0.0)
    near = np.array([[-2.0, 0.0, 0.0]])
    far = np.array([[-8.0, 0.0, 0.0]])
    scene = Scene(members=[post])
    assert not score_poses(near, scene, (-2.0, 0.0), camera, params, SAFETY).all_visible[0]
    assert score_poses(far, scene, (-8.0, 0.0), camera, params, SAFETY).all_visible[0]


def test_a_member_whose_far_side_lies_beyond_the_depth_range_is_not_seen() -> None:
    # A 0.4 m box straight ahead with its centre 3.4 m deep: its near face (3.2 m) is in the
    # 3.5 m range and its far face (3.6 m) is not, so half its pixels have no depth return.
    crate = SceneObject(1, (3.4, 0.0, 0.2), (0.4, 0.4, 0.4))
    params = dataclasses.replace(PARAMS, site=(-10.0, -10.0, 10.0, 10.0))
    camera = dataclasses.replace(CAMERA, pitch=math.radians(5.0))
    scene = Scene(members=[crate])
    assert not score_poses(
        np.array([[0.0, 0.0, 0.0]]), scene, (0.0, 0.0), camera, params, SAFETY
    ).all_visible[0]
    # 0.2 m nearer, all of it is in range.
    assert score_poses(
        np.array([[0.2, 0.0, 0.0]]), scene, (0.2, 0.0), camera, params, SAFETY
    ).all_visible[0]


def test_between_choices_the_target_follows_the_roi() -> None:
    selector = ViewpointSelector(PARAMS, CAMERA, SAFETY)
    first = selector.select(SCENE, (2.0, 0.0, 0.0), 0.0)
    assert first is not None and first.key == (2, 0)
    # The target moves 0.3 m along -x: the ring target (2 m east of it) goes along.
    moved = Scene(members=[SceneObject(1, (1.7, 0.0, 0.05), (0.1, 0.1, 0.1))])
    followed = selector.follow(first, moved)
    assert followed.target[:2] == pytest.approx((3.7, 0.0))
    assert abs(math.cos(followed.target[2]) + 1.0) < 1e-9  # still facing it
    assert followed.key == first.key and not followed.switched


def test_prediction_judges_the_view_on_arrival() -> None:
    # A member at the origin moving +x at 0.5 m/s; a candidate at (1, -2), 2 m from the
    # base, so 5 s away at 0.4 m/s, capped at 2 s: the member will be at (1, 0). A tall box
    # at (1, -1) stands between the candidate and that place, but 0.45 m off the line of
    # sight to the member now. Judged now the view is clear; judged on arrival it is not.
    member = SceneObject(1, (0.0, 0.0, 0.05), (0.1, 0.1, 0.1), velocity=(0.5, 0.0))
    scene = Scene(members=[member], others=[SceneObject(2, (1.0, -1.0, 0.3), (0.3, 0.3, 0.6))])
    pose = np.array([[1.0, -2.0, math.atan2(2.0, -1.0)]])
    base = (1.0, -4.0)
    site = (-10.0, -10.0, 10.0, 10.0)
    now = dataclasses.replace(PARAMS, site=site, predict_s=0.0)
    ahead = dataclasses.replace(PARAMS, site=site, predict_s=2.0, cruise_speed=0.4)
    assert score_poses(pose, scene, base, CAMERA, now, SAFETY).all_visible[0]
    assert not score_poses(pose, scene, base, CAMERA, ahead, SAFETY).all_visible[0]


def test_a_view_whose_way_there_is_hidden_loses_to_one_seen_all_the_way() -> None:
    # From (1.9, -1.5) south of the target, the views west (0.5, 0) and east (3.5, 0) both see
    # it, and the west one is a little nearer. Two walls stand on the lines of sight from the
    # points one and two thirds of the way west, so the target is hidden on that way; the way
    # east stays in view. Judged at the view alone the west wins (less travel); judged on the
    # way (about 5 s at 0.4 m/s) and then 4 s at the view, the east does.
    walls = [
        SceneObject(2, (1.546, -0.8, 0.3), (0.3, 0.3, 0.6)),
        SceneObject(3, (1.277, -0.35, 0.3), (0.3, 0.3, 0.6)),
    ]
    scene = Scene(members=[TARGET], others=walls)
    poses = np.array([[0.5, 0.0, 0.0], [3.5, 0.0, math.pi]])
    at_view = score_poses(poses, scene, (1.9, -1.5), CAMERA, PARAMS, SAFETY)
    assert at_view.all_visible.tolist() == [True, True]
    assert at_view.total[0] > at_view.total[1]
    over_way = dataclasses.replace(PARAMS, view_hold_s=4.0)
    on_way = score_poses(poses, scene, (1.9, -1.5), CAMERA, over_way, SAFETY)
    assert on_way.total[1] > on_way.total[0]
    # The east view is seen on its way as well as at the end: its visibility stays.
    assert on_way.components["visibility"][1] == pytest.approx(
        at_view.components["visibility"][1], abs=0.05
    )
    # The west view: hidden for the 5 s on the way, then seen for 4 s.
    assert on_way.components["visibility"][0] == pytest.approx(4.0 / (4.0 + 2.06 / 0.4), abs=0.02)


def test_a_bad_view_hold_time_is_refused() -> None:
    for bad in (-1.0, math.nan, 1e6):
        with pytest.raises(ValueError, match="view_hold_s"):
            dataclasses.replace(PARAMS, view_hold_s=bad)


def test_objects_ahead_are_those_near_the_robots_way() -> None:
    robot = WorkingRobot((0.0, 0.0), (0.3, 0.0), radius=0.65, body_radius=0.36)
    box = (0.2, 0.2, 0.2)  # footprint radius 0.14: within 0.36 + 0.3 + 0.14 = 0.80 of the way
    beside = SceneObject(1, (1.0, 0.5, 0.1), box)
    far_off = SceneObject(2, (1.0, 1.5, 0.1), box)
    behind = SceneObject(3, (-1.0, 0.0, 0.1), box)
    beyond = SceneObject(4, (2.2, 0.0, 0.1), box)  # 1.0 m past where 4 s take the robot
    objects = [beside, far_off, behind, beyond]
    assert objects_ahead(objects, robot, 4.0, 0.3) == [beside]
    assert objects_ahead(objects, robot, 8.0, 0.3) == [beside, beyond]
    # Standing still, only what is near it now.
    still = WorkingRobot((0.0, 0.0), (0.0, 0.0), radius=0.65, body_radius=0.36)
    near = SceneObject(5, (0.5, 0.3, 0.1), box)
    assert objects_ahead([*objects, near], still, 4.0, 0.3) == [near]


def test_a_view_that_also_frames_what_lies_ahead_scores_anticipation() -> None:
    # Both views see the target whole. From the south (2, -2) facing north, the object
    # 1.2 m beyond the target is straight ahead too; from the east (4, 0) facing west it is
    # 31° off the axis, outside the 30° half field of view.
    ahead = SceneObject(3, (2.0, 1.2, 0.05), (0.1, 0.1, 0.1))
    poses = np.array([[2.0, -2.0, math.pi / 2], [4.0, 0.0, math.pi]])
    params = dataclasses.replace(
        PARAMS, weights={**WEIGHTS, "anticipation": 0.3}, site=(0.0, -3.0, 4.5, 3.0)
    )
    scene = Scene(members=[TARGET], others=[ahead], watch=[ahead])
    scores = score_poses(poses, scene, (3.0, -1.0), CAMERA, params, SAFETY)
    assert scores.all_visible.all()
    assert scores.components["anticipation"][0] == pytest.approx(1.0)
    assert scores.components["anticipation"][1] < 0.5
    # Nothing watched: no view is better for it.
    plain = score_poses(poses, Scene([TARGET], [ahead]), (3.0, -1.0), CAMERA, params, SAFETY)
    assert (plain.components["anticipation"] == 1.0).all()
    gain = scores.total - plain.total
    assert gain[0] == pytest.approx(0.0) and gain[1] == pytest.approx(
        0.3 * (scores.components["anticipation"][1] - 1.0)
    )
