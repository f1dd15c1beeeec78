"""Camera geometry: back-projection and projection are inverses; frames are right-handed."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.perception.geometry import (
    backproject,
    intrinsics,
    invert_rigid,
    look_at,
    project,
    transform_points,
)


def test_principal_point_backprojects_on_the_optical_axis() -> None:
    K = intrinsics(320, 240, 60.0)
    depth = np.full((240, 320), 2.0, dtype=np.float32)
    pts = backproject(depth, K)
    # the principal point is at ((w-1)/2, (h-1)/2) = (159.5, 119.5): between pixels
    # 159 and 160, so their x are +-0.5 px * z / fx
    fx = K[0, 0]
    assert np.allclose(pts[119, 159], [-0.5 * 2 / fx, -0.5 * 2 / fx, 2.0])
    # OpenCV optical: u grows to the right = +x, v grows down = +y
    assert pts[0, 319, 0] > 0 and pts[0, 319, 1] < 0


def test_look_at_points_the_optical_axis_at_the_target() -> None:
    T = look_at(np.array([0.0, 0.0, 2.0]), np.array([2.0, 0.0, 0.0]))
    z_axis = T[:3, 2]
    assert np.allclose(z_axis, np.array([1.0, 0.0, -1.0]) / np.sqrt(2))
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    # image "down" (camera +y) points down in the world
    assert T[2, 1] < 0


@settings(max_examples=50, deadline=None)
@given(
    u=st.floats(0, 319),
    v=st.floats(0, 239),
    z=st.floats(0.3, 6.0),
    ex=st.floats(-1, 1),
    ey=st.floats(-1, 1),
    ez=st.floats(1.0, 3.0),
)
def test_project_inverts_backproject(
    u: float, v: float, z: float, ex: float, ey: float, ez: float
) -> None:
    K = intrinsics(320, 240, 55.0)
    T = look_at(np.array([ex, ey, ez]), np.array([2.0, 0.3, 0.0]))
    ray = np.linalg.inv(K) @ np.array([u, v, 1.0])
    p_world = transform_points(T, ray * z)
    uv, depth = project(p_world, K, T)
    assert np.allclose(uv, [u, v], atol=1e-6)
    assert np.isclose(depth, z)
    assert np.allclose(transform_points(invert_rigid(T), p_world), ray * z)
