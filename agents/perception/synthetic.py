"""Analytic RGB-D frames of boxes on a floor, for tests and benchmarks only.

Ray casting of yawed boxes (optionally lifted off the floor) through an ideal
pinhole camera, with per-face shading. It gives exact ground truth (positions,
sizes, instance masks) without the simulator; nothing at run time uses it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.perception.geometry import FloatArray, look_at, pixel_rays


@dataclass(frozen=True, slots=True)
class SyntheticBox:
    centre: tuple[float, float, float]  # world, m
    size: tuple[float, float, float]  # along its own x, y, z; m
    yaw: float = 0.0
    colour: tuple[int, int, int] = (200, 60, 40)


@dataclass(frozen=True, slots=True)
class SyntheticFrame:
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    seg: NDArray[np.int32]  # box index, -1 floor / nothing
    K: FloatArray
    world_T_camera: FloatArray


def wide_camera(width: int = 320, height: int = 240) -> tuple[FloatArray, FloatArray]:
    """A camera like the wide view's: high above the origin, looking into the site along +x."""
    from agents.perception.geometry import intrinsics

    K = intrinsics(width, height, fov_y_deg=60.0)
    T = look_at(np.array([-0.3, 0.0, 2.6]), np.array([2.0, 0.0, 0.0]))
    return K, T


def render_boxes(
    K: FloatArray,
    world_T_camera: FloatArray,
    width: int,
    height: int,
    boxes: list[SyntheticBox],
    *,
    floor_colour: tuple[int, int, int] = (120, 120, 115),
    max_range: float = 8.0,
) -> SyntheticFrame:
    rays_c = pixel_rays(K, width, height).reshape(-1, 3)
    R, o = world_T_camera[:3, :3], world_T_camera[:3, 3]
    dirs = rays_c @ R.T  # world direction per pixel, scaled so that camera z = 1 per unit t
    n = len(dirs)
    best_t = np.full(n, np.inf)
    seg = np.full(n, -1, dtype=np.int32)
    shade = np.ones(n)
    # floor z = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = -o[2] / dirs[:, 2]
    ok = (t_floor > 0) & np.isfinite(t_floor)
    best_t[ok] = t_floor[ok]
    for i, b in enumerate(boxes):
        c, s = np.cos(b.yaw), np.sin(b.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # world_R_box
        lo = o - np.asarray(b.centre)
        ol = rot.T @ lo
        dl = dirs @ rot  # = (rot.T @ d) per row
        half = np.asarray(b.size) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - ol) / dl
            t2 = (half - ol) / dl
        tmin = np.minimum(t1, t2)
        tmax = np.maximum(t1, t2)
        t_near = np.nanmax(tmin, axis=1)
        t_far = np.nanmin(tmax, axis=1)
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < best_t)
        face = np.nanargmax(tmin, axis=1)
        best_t[hit] = t_near[hit]
        seg[hit] = i
        shade[hit] = np.array([0.75, 0.88, 1.0])[face[hit]]
    depth = np.where(np.isfinite(best_t) & (best_t < max_range), best_t, 0.0)
    rgb = np.empty((n, 3), dtype=np.float64)
    rgb[:] = floor_colour
    for i, b in enumerate(boxes):
        sel = seg == i
        rgb[sel] = np.asarray(b.colour, dtype=np.float64) * shade[sel, None]
    return SyntheticFrame(
        rgb=np.clip(rgb, 0, 255).astype(np.uint8).reshape(height, width, 3),
        depth=depth.astype(np.float32).reshape(height, width),
        seg=seg.reshape(height, width),
        K=K,
        world_T_camera=world_T_camera,
    )
