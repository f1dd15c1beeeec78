"""Pinhole camera geometry: back-projection, projection and frame changes.

Camera frames follow the OpenCV optical convention (x right, y down, z
forward); `world_T_camera` maps camera coordinates to world coordinates.
Depth is metres along the optical axis. Everything here is pure numpy and
vectorised over the whole image; nothing reads a message or the simulator.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@lru_cache(maxsize=8)
def _rays_cached(key: tuple[float, float, float, float, float, int, int]) -> FloatArray:
    fx, fy, cx, cy, skew, width, height = key
    u = np.arange(width, dtype=np.float64)
    v = np.arange(height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    y = (vv - cy) / fy
    x = (uu - cx - skew * y) / fx
    rays = np.stack([x, y, np.ones_like(x)], axis=-1)
    rays.setflags(write=False)
    return rays


def pixel_rays(K: FloatArray, width: int, height: int) -> FloatArray:
    """(H, W, 3) camera-frame rays through pixel centres at integer (u, v), scaled to z = 1."""
    key = (
        float(K[0, 0]),
        float(K[1, 1]),
        float(K[0, 2]),
        float(K[1, 2]),
        float(K[0, 1]),
        int(width),
        int(height),
    )
    return _rays_cached(key)


def backproject(depth: NDArray[np.floating], K: FloatArray) -> FloatArray:
    """(H, W, 3) camera-frame points; pixels without depth come out with z = depth (0 or NaN)."""
    h, w = depth.shape
    return pixel_rays(K, w, h) * depth[..., None].astype(np.float64)


def transform_points(T: FloatArray, points: FloatArray) -> FloatArray:
    """Apply the 4x4 rigid transform T to (..., 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def project(
    points_world: FloatArray, K: FloatArray, world_T_camera: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """World points (..., 3) -> pixel coordinates (..., 2) and depth along the optical axis."""
    camera_T_world = invert_rigid(world_T_camera)
    pc = transform_points(camera_T_world, points_world)
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv_h = pc @ K.T
        uv = uv_h[..., :2] / uv_h[..., 2:3]
    return uv, z


def invert_rigid(T: FloatArray) -> FloatArray:
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def look_at(eye: FloatArray, target: FloatArray, up: FloatArray | None = None) -> FloatArray:
    """world_T_camera (OpenCV optical) of a camera at `eye` looking at `target`."""
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along `up`: any x orthogonal to z
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    T[:3, 3] = eye
    return T


def intrinsics(width: int, height: int, fov_y_deg: float) -> FloatArray:
    """K of an ideal pinhole with square pixels and the principal point at the image centre."""
    fy = 0.5 * height / np.tan(np.radians(fov_y_deg) / 2.0)
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
