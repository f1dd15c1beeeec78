"""`team eval viewpoint`: the baselines' poses, clearance geometry, and a short real run."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from agents.local_view.config import LocalViewConfig
from agents.local_view.evaluation import (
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
    assert set(result) == {"local", "fixed_corners", "follow_behind"}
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
