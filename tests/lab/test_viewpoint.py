"""`team eval viewpoint`: the baselines' poses, the judges' geometry, and a short real run."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from lab.eval.viewpoint import Share, corner_poses, eval_viewpoint, follow_pose, plan_eval
from lab.judge import point_polygon_distance


def test_corner_cameras_face_the_site_centre_from_opposite_corners() -> None:
    (a, b) = corner_poses(1.3, 1.5)
    assert a[:2] == pytest.approx((1.6, 1.8)) and b[:2] == pytest.approx((-1.6, -1.8))
    for x, y, yaw in (a, b):
        assert math.cos(yaw) * -x + math.sin(yaw) * -y == pytest.approx(math.hypot(x, y))


def test_follow_camera_stands_behind_the_robot() -> None:
    x, y, yaw = follow_pose((1.0, 2.0, math.pi / 2))
    assert (x, y) == pytest.approx((1.0, 0.5)) and yaw == pytest.approx(math.pi / 2)


def test_point_polygon_distance() -> None:
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # CCW
    assert point_polygon_distance(np.array([0.0, 0.0]), square) == 0.0
    assert point_polygon_distance(np.array([3.0, 0.0]), square) == pytest.approx(2.0)
    assert point_polygon_distance(np.array([2.0, 2.0]), square) == pytest.approx(math.sqrt(2))


def test_a_start_inside_the_safety_distance_counts_from_when_the_base_is_clear() -> None:
    from lab.judge import ClearanceMeter

    # The scenario starts the base 5 cm into an object; it backs out (0.0, 0.2), stands
    # clear (0.35), and later comes to 0.31 m: the least clearance is 0.31, and the start
    # is reported.
    meter = ClearanceMeter(0.3)
    for clearance in (-0.05, 0.0, 0.2, 0.35, 0.4, 0.31, 0.5):
        meter.add(clearance)
    assert meter.start_inside and meter.start == -0.05
    assert meter.minimum == pytest.approx(0.31)
    # Once clear, going back inside counts in full.
    meter.add(0.1)
    assert meter.minimum == pytest.approx(0.1)
    # A base that starts clear is judged from the start; one that never gets clear, over
    # everything.
    fine = ClearanceMeter(0.3)
    for clearance in (0.5, 0.32):
        fine.add(clearance)
    assert not fine.start_inside and fine.minimum == pytest.approx(0.32)
    stuck = ClearanceMeter(0.3)
    for clearance in (-0.05, 0.1, 0.05):
        stuck.add(clearance)
    assert stuck.minimum == pytest.approx(-0.05)


def _camera_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 40 x 30 camera at the origin looking along world +x (OpenCV optical frame)."""
    K = np.array([[20.0, 0.0, 19.5], [0.0, 20.0, 14.5], [0.0, 0.0, 1.0]])
    world_T_camera = np.eye(4)
    world_T_camera[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    seg = np.full((30, 40), -1, dtype=np.int32)
    depth = np.full((30, 40), 3.0, dtype=np.float32)
    return K, world_T_camera, seg, depth


def test_miss_causes_name_why_a_member_was_not_seen() -> None:
    from lab.judge import VisibilityParams, miss_cause

    K, T, seg, depth = _camera_frame()
    params = VisibilityParams()
    robot = 5
    ahead = (2.0, 0.0, 0.0)  # projects on the image centre (19.5, 14.5) at 2 m

    def cause(s: np.ndarray, d: np.ndarray, centre: tuple[float, float, float] = ahead) -> str:
        result = miss_cause(s, d, 7, centre, K, T, (0.5, 3.5), robot, params)
        return "visible" if result is None else result

    free_seg, free_depth = seg.copy(), depth.copy()
    free_seg[10:20, 15:25] = 7
    free_depth[10:20, 15:25] = 2.0
    assert cause(free_seg, free_depth) == "visible"
    # Behind the camera: not in the field of view.
    assert cause(seg, depth, (-2.0, 0.0, 0.0)) == "outside_fov"
    # In view, but the robot, nearer, covers where it should be.
    hidden_seg, hidden_depth = seg.copy(), depth.copy()
    hidden_seg[8:22, 12:28] = robot
    hidden_depth[8:22, 12:28] = 1.0
    assert cause(hidden_seg, hidden_depth) == "hidden_by_robot"
    # Another object, nearer, over a quarter of its outline: occluded by an object; the
    # same body as the robot: occluded by the robot.
    part_seg, part_depth = free_seg.copy(), free_depth.copy()
    part_seg[8:22, 24:30] = 3
    part_depth[8:22, 24:30] = 1.0
    assert cause(part_seg, part_depth) == "occluded_by_object"
    part_seg[part_seg == 3] = robot
    assert cause(part_seg, part_depth) == "occluded_by_robot"
    # On the image border.
    cut_seg, cut_depth = seg.copy(), depth.copy()
    cut_seg[10:20, 0:6] = 7
    cut_depth[10:20, 0:6] = 2.0
    assert cause(cut_seg, cut_depth, (2.0, 1.9, 0.0)) == "cut"
    # Beyond the depth range (nothing returns) and a speck in the open.
    assert cause(seg, depth, (5.0, 0.0, 0.0)) == "too_far"
    speck_seg = seg.copy()
    speck_seg[14:16, 19:21] = 7
    assert cause(speck_seg, depth) == "too_small"


def test_the_plan_takes_eval_episodes_and_tune_ones_when_tuning() -> None:
    args = argparse.Namespace(scenario="avoidance", quick=True, seed=3, episodes=None)
    assert plan_eval(args) == {"avoidance": [20_003]}
    args.purpose = "tune"
    assert plan_eval(args) == {"avoidance": [10_003]}


def test_both_evaluations_play_the_same_episodes_by_one_plan() -> None:
    from lab.eval import task

    # two episodes a scenario unless told, one when quick, from the eval range (20_000 on)
    args = argparse.Namespace(scenario=None, quick=False, seed=None, episodes=None)
    plan = plan_eval(args)
    assert plan == task.plan_eval(args)
    assert len(plan) == 5 and all(eps == [20_000, 20_001] for eps in plan.values())
    args.quick = True
    assert plan_eval(args) == task.plan_eval(args) == {name: [20_000] for name in plan}


def test_the_first_seconds_are_reported_apart() -> None:
    share = Share()
    for first, seen in ((True, False), (True, True), (False, True), (False, True), (False, False)):
        share.add(first, seen)
    result = share.result()
    assert result["first_3s_visible_all_frac"] == 0.5 and result["first_3s_frames"] == 2
    assert result["visible_all_frac"] == pytest.approx(2 / 3) and result["frames"] == 3


def short_run(**more: object) -> argparse.Namespace:
    """`team eval viewpoint --scenario avoidance --quick --roi reference` without the local
    view's own perception (no models needed), and `more` flags."""
    return argparse.Namespace(
        scenario="avoidance",
        quick=True,
        seed=None,
        episodes=None,
        roi="reference",
        set=["agents.local_view.settings.own_perception=false"],
        config=None,
        out=None,
        **more,
    )


def test_a_short_run_gives_the_json_the_cli_prints() -> None:
    result = eval_viewpoint(short_run())
    assert result["roi_source"] == "reference" and result["annotator"] == "task"
    local = result["local"]
    assert {
        "visible_all_frac",
        "first_3s_visible_all_frac",
        "centred_frac",
        "jerk_rms",
        "switches_per_min",
        "min_clearance_m",
    } <= set(local)
    assert local["frames"] > 0 and local["first_3s_frames"] > 0
    for name in ("fixed_corners", "follow_behind", "upper_bound", "published_roi"):
        value = result[name]["visible_all_frac"]
        assert value is not None and 0.0 <= value <= 1.0
    # On the reference proposal without its own perception the local view publishes what it
    # was sent: no phantom members.
    assert result["published_roi"]["phantom_members_per_frame"] == 0.0
    # The bound is a bound: the local view's own frames cannot beat it by more than what
    # sampling every 0.5 s against every frame can move.
    assert result["upper_bound"]["visible_all_frac"] >= local["visible_all_frac"] - 0.1
    assert math.isfinite(local["min_clearance_m"])


def test_many_points_at_once_agree_with_one_at_a_time() -> None:
    from lab.judge import points_polygon_distance

    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # CCW
    points = np.random.default_rng(3).uniform(-3, 3, size=(50, 2))
    one_by_one = [point_polygon_distance(p, square) for p in points]
    assert points_polygon_distance(points, square) == pytest.approx(one_by_one)


@pytest.mark.slow
def test_several_monitors_on_the_same_episode_give_the_monitors_json() -> None:
    result = eval_viewpoint(short_run(monitors=2, monitors_only=True))
    monitors = result["monitors"]
    assert set(monitors) == {"1", "2"}
    one, two = monitors["1"], monitors["2"]
    assert one["frames"] == two["frames"] > 0  # the same episode, the same judged frames
    # alone, the main monitor is the only one: what it sees is what is covered
    assert one["covered_frac"] == one["main_visible_all_frac"]
    assert one["min_monitor_distance_m"] is None
    # a frame the main monitor sees whole is covered, whoever else looks
    assert two["covered_frac"] >= two["main_visible_all_frac"]
    # no two monitors ever within the safety distance (DESIGN §9)
    assert two["min_monitor_distance_m"] >= 0.3
