"""Floor plane: RANSAC finds it among boxes, the fixed camera caches it, a pose change refits."""

from __future__ import annotations

import numpy as np
import pytest

from agents.perception.floor import (
    FloorModel,
    FloorNotFoundError,
    Plane,
    fit_plane_ransac,
)
from agents.perception.geometry import backproject, look_at
from lab.synthetic import SyntheticBox, render_boxes, wide_camera


def _scene(n_boxes: int = 12) -> list[SyntheticBox]:
    rng = np.random.default_rng(3)
    return [
        SyntheticBox(
            (float(rng.uniform(0.8, 3.0)), float(rng.uniform(-1.2, 1.2)), 0.1),
            (0.3, 0.2, 0.2),
            yaw=float(rng.uniform(0, 3)),
        )
        for _ in range(n_boxes)
    ]


def test_ransac_recovers_the_floor_among_boxes() -> None:
    K, T = wide_camera()
    f = render_boxes(K, T, 320, 240, _scene())
    pts = backproject(f.depth, K).reshape(-1, 3)[f.depth.ravel() > 0]
    plane, inliers = fit_plane_ransac(pts, rng=np.random.default_rng(0))
    truth = Plane.from_world_floor(T)
    assert np.allclose(plane.normal, truth.normal, atol=1e-3)
    assert abs(plane.offset - truth.offset) < 2e-3  # the camera is 2.6 m up
    assert 0.5 < inliers < 1.0


def test_ransac_with_up_hint_ignores_a_big_wall() -> None:
    # a wall (plane x = 2.2) filling most of the view would win without the hint
    K, T = wide_camera()
    f = render_boxes(K, T, 320, 240, [SyntheticBox((2.3, 0.0, 1.5), (0.2, 8.0, 3.0))])
    pts = backproject(f.depth, K).reshape(-1, 3)[f.depth.ravel() > 0]
    truth = Plane.from_world_floor(T)
    plane, _ = fit_plane_ransac(pts, rng=np.random.default_rng(1), up_hint=truth.normal)
    assert np.allclose(plane.normal, truth.normal, atol=1e-3)


def test_fixed_camera_caches_and_refits_on_pose_change_or_demand() -> None:
    K, T = wide_camera()
    f = render_boxes(K, T, 320, 240, _scene())
    pts = backproject(f.depth, K)
    model = FloorModel(check_every=1000)
    first = model.update(pts, f.depth > 0, T)
    again = model.update(pts, f.depth > 0, T)
    assert again is first and model.fits == 1
    model.invalidate()
    model.update(pts, f.depth > 0, T)
    assert model.fits == 2
    T2 = look_at(np.array([-0.3, 0.2, 2.4]), np.array([2.0, 0.0, 0.0]))
    f2 = render_boxes(K, T2, 320, 240, _scene())
    plane2 = model.update(backproject(f2.depth, K), f2.depth > 0, T2)
    assert model.fits == 3
    assert np.allclose(plane2.normal, Plane.from_world_floor(T2).normal, atol=1e-3)


def test_known_pose_mode_uses_the_world_floor() -> None:
    K, T = wide_camera()
    model = FloorModel(mode="known_pose")
    plane = model.update(np.zeros((240, 320, 3)), np.zeros((240, 320), dtype=bool), T)
    # the camera centre (origin of its frame) is 2.6 m above the floor
    assert np.isclose(plane.height(np.zeros((1, 3)))[0], 2.6)
    assert model.fits == 0


def test_no_floor_in_view_raises() -> None:
    K, T = wide_camera()
    model = FloorModel()
    rng = np.random.default_rng(0)
    noise = rng.uniform(0.5, 4.0, size=(240, 320, 3))
    with pytest.raises(FloorNotFoundError):
        model.update(noise, np.ones((240, 320), dtype=bool), T)
