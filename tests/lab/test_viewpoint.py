"""`team eval viewpoint`: the baselines' poses, clearance geometry, and a short real run."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np
import pytest

from agents.local_view.config import LocalViewConfig
from lab.eval.viewpoint import (
    EvalSettings,
    corner_poses,
    evaluate,
    follow_pose,
    point_polygon_distance,
    settings_from_args,
)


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


def test_settings_from_the_cli_arguments() -> None:
    quick = settings_from_args(argparse.Namespace(scenario="avoidance", quick=True, seed=3))
    assert quick.scenarios == ("avoidance",) and quick.episodes == 1
    assert quick.first_episode == 903 and quick.max_seconds == 20.0
    full = settings_from_args(argparse.Namespace())
    assert len(full.scenarios) == 5 and full.max_seconds is None


def test_a_short_run_gives_the_json_the_cli_prints() -> None:
    pytest.importorskip("pybullet")
    settings = EvalSettings(
        scenarios=("avoidance",),
        episodes=1,
        max_seconds=2.0,
        roi_source="reference",
        config=LocalViewConfig(rate_hz=30.0, own_perception=False),
    )
    result = evaluate(settings)
    assert set(result) == {"local", "fixed_corners", "follow_behind", "published_roi"}
    published = result["published_roi"]
    # On the reference proposal without own perception the local view publishes what it
    # was sent, so every judged frame has a published ROI to judge too.
    assert published["frames"] > 0
    for key in (
        "local_visible_all_frac",
        "local_centred_frac",
        "fixed_corners_visible_all_frac",
        "follow_behind_visible_all_frac",
    ):
        assert 0.0 <= published[key] <= 1.0
    assert set(result["local"]) == {
        "visible_all_frac",
        "centred_frac",
        "jerk_rms",
        "switches_per_min",
        "min_clearance_m",
    }
    assert set(result["fixed_corners"]) == set(result["follow_behind"]) == {"visible_all_frac"}
    for value in (
        result["local"]["visible_all_frac"],
        result["local"]["centred_frac"],
        result["fixed_corners"]["visible_all_frac"],
        result["follow_behind"]["visible_all_frac"],
    ):
        assert 0.0 <= value <= 1.0
    assert math.isfinite(result["local"]["jerk_rms"]) and result["local"]["jerk_rms"] >= 0.0
    assert math.isfinite(result["local"]["min_clearance_m"])


def test_the_published_roi_is_judged_as_the_true_objects_its_members_stand_on() -> None:
    from types import SimpleNamespace
    from typing import Any, cast

    from lab.eval.viewpoint import published_bodies

    def member(x: float, y: float) -> Any:
        return SimpleNamespace(position=(x, y, 0.1))

    truth = SimpleNamespace(
        objects=[
            SimpleNamespace(id=1, position=(0.0, 0.0, 0.1)),
            SimpleNamespace(id=2, position=(1.0, 0.0, 0.1)),
            SimpleNamespace(id=3, position=(5.0, 5.0, 0.1)),  # not in the simulation's bodies
        ]
    )
    uid_of = {1: 11, 2: 12}
    core = SimpleNamespace(
        last_merge=SimpleNamespace(
            # Two pieces of object 1, object 2 a little off, a made-up member far from all.
            members=[member(0.05, 0.0), member(-0.1, 0.1), member(1.2, 0.1), member(3.0, 3.0)]
        )
    )
    assert published_bodies(cast(Any, core), cast(Any, truth), uid_of) == [11, 12]
    core.last_merge.members = [member(0.0, 0.5)]  # 0.5 m from object 1: none of them
    assert published_bodies(cast(Any, core), cast(Any, truth), uid_of) == []
    assert (
        published_bodies(cast(Any, SimpleNamespace(last_merge=None)), cast(Any, truth), uid_of)
        == []
    )


def test_a_start_inside_the_safety_distance_counts_from_when_the_base_is_clear() -> None:
    from lab.eval.viewpoint import ClearanceMeter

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
    from lab.eval.viewpoint import miss_cause
    from lab.judge import VisibilityParams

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


def test_ceiling_poses_avoid_the_side_a_wall_hides() -> None:
    from types import SimpleNamespace
    from typing import cast

    from lab.eval.viewpoint import ceiling_poses

    def thing(oid: int, xy: tuple[float, float], size: tuple[float, float, float]) -> Any:
        return SimpleNamespace(
            id=oid, position=(*xy, 0.5 * size[2]), size=size, velocity=(0.0, 0.0, 0.0)
        )

    # A small target at the origin, a wall 0.8 m west of it taller than the camera, the
    # working robot far off: the promising poses look from anywhere but the west.
    truth = SimpleNamespace(
        reference_roi=[1],
        objects=[thing(1, (0.0, 0.0), (0.1, 0.1, 0.1)), thing(2, (-0.8, 0.0), (0.3, 1.2, 1.5))],
        robot_pose=(0.0, 2.4, 0.0),
        robot_velocity=(0.0, 0.0, 0.0),
    )
    poses = ceiling_poses(cast(Any, truth), LocalViewConfig(), 12)
    assert len(poses) == 12
    for x, y, yaw in poses:
        assert not (x < -1.0 and abs(y) < 0.5)  # behind the wall
        assert math.cos(yaw - math.atan2(-y, -x)) > 0.999  # facing the target
    truth.reference_roi = []
    assert ceiling_poses(cast(Any, truth), LocalViewConfig(), 12) == []


def test_a_run_with_trace_and_ceiling_writes_a_line_per_judged_frame(tmp_path: Any) -> None:
    import json

    pytest.importorskip("pybullet")
    trace = tmp_path / "trace.jsonl"
    settings = EvalSettings(
        scenarios=("avoidance",),
        episodes=1,
        max_seconds=1.5,
        roi_source="reference",
        measure_every=3,
        trace=trace,
        ceiling_poses=3,
        config=LocalViewConfig(rate_hz=30.0, own_perception=False),
    )
    result = evaluate(settings)
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert result["ceiling"]["frames"] == len(lines) > 0
    assert 0.0 <= result["ceiling"]["visible_all_frac"] <= 1.0
    first = lines[0]
    assert first["scenario"] == "avoidance" and first["episode"] == settings.first_episode
    assert set(first) >= {
        "t",
        "base",
        "target",
        "travelling",
        "reference_missed",
        "published",
        "target_missed",
    }
    assert all(isinstance(line["reference_missed"], list) for line in lines)
    # What the judge misses at the target is what keeps it from seeing the published ROI.
    for line in lines:
        if line["target_sees_published"] is not None:
            assert line["target_sees_published"] == (not line["target_missed"])
