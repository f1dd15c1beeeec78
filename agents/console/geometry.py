"""Plain geometry the console draws with: projections and chart layout. numpy only.

Frames follow team.messages: world z up; camera poses are world_T_camera in the
OpenCV optical convention (x right, y down, z forward); boxes are pixel x0, y0, x1, y1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from team.messages import Box2, Pose2, Vec3

# Points closer to the camera plane than this cannot be projected meaningfully.
NEAR_M = 0.05


def project(K: np.ndarray, world_T_camera: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """Pixel (u, v) and depth z of world points, shape (N, 3); z <= 0 is behind the camera."""
    points = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    rotation = world_T_camera[:3, :3]
    translation = world_T_camera[:3, 3]
    in_camera = (points - translation) @ rotation  # R^T (p - t), row-wise
    z = in_camera[:, 2]
    safe_z = np.where(np.abs(z) < 1e-9, 1e-9, z)
    uv = (in_camera @ K.T)[:, :2] / safe_z[:, None]
    return np.column_stack([uv, z])


def box_corners(centre: Vec3, size: Vec3) -> np.ndarray:
    """The 8 corners of an object's box, (8, 3).

    Tracks carry (length, width, height) but no yaw, so the footprint is taken as a square
    of side max(length, width): it contains the object whatever its heading.
    """
    half_xy = max(size[0], size[1]) / 2.0
    half_z = size[2] / 2.0
    offsets = np.array(
        [
            [sx * half_xy, sy * half_xy, sz * half_z]
            for sx in (-1, 1)
            for sy in (-1, 1)
            for sz in (-1, 1)
        ]
    )
    return np.asarray(centre, dtype=np.float64) + offsets


def box_in_image(
    K: np.ndarray,
    world_T_camera: np.ndarray,
    centre: Vec3,
    size: Vec3,
    width: int,
    height: int,
) -> Box2 | None:
    """The pixel box an object's 3-D box covers in a camera, clipped to the image, or None.

    Only corners in front of the camera count, so an object partly behind it still gets
    the box of its visible part; an object wholly behind it or outside the image gets None.
    """
    projected = project(K, world_T_camera, box_corners(centre, size))
    in_front = projected[projected[:, 2] > NEAR_M]
    if len(in_front) == 0:
        return None
    x0, y0 = np.min(in_front[:, :2], axis=0)
    x1, y1 = np.max(in_front[:, :2], axis=0)
    x0, x1 = float(np.clip(x0, 0, width)), float(np.clip(x1, 0, width))
    y0, y1 = float(np.clip(y0, 0, height)), float(np.clip(y1, 0, height))
    if x1 - x0 < 1.0 or y1 - y0 < 1.0:
        return None
    return (x0, y0, x1, y1)


def heading(pose: Pose2, length: float) -> tuple[Vec3, Vec3]:
    """Origin and vector of an arrow showing a planar pose's heading, on the floor."""
    x, y, yaw = pose
    return (x, y, 0.0), (length * math.cos(yaw), length * math.sin(yaw), 0.0)


# --- the E chart -------------------------------------------------------------------
# Drawn in a 2-D view: x grows right by bar, y grows *down* in rerun's 2-D views,
# so a value E is drawn up to y = -E * CHART_HEIGHT.

CHART_HEIGHT = 100.0
BAR_PITCH = 12.0
BAR_WIDTH = 9.0


@dataclass(frozen=True, slots=True)
class ChartLayout:
    bars: list[Box2]  # one per value, in the order given
    threshold: list[tuple[float, float]]  # the horizontal T line, two points
    width: float  # x extent of the chart


def chart_layout(values: Sequence[float], threshold: float) -> ChartLayout:
    """Bars for values in [0, 1] side by side, and the threshold line across them."""
    bars: list[Box2] = []
    for i, value in enumerate(values):
        x0 = i * BAR_PITCH + (BAR_PITCH - BAR_WIDTH) / 2.0
        top = -float(np.clip(value, 0.0, 1.0)) * CHART_HEIGHT
        bars.append((x0, top, x0 + BAR_WIDTH, 0.0))
    width = max(len(values), 1) * BAR_PITCH
    t_y = -float(np.clip(threshold, 0.0, 1.0)) * CHART_HEIGHT
    return ChartLayout(bars=bars, threshold=[(-2.0, t_y), (width + 2.0, t_y)], width=width)


def chart_grid(width: float) -> list[list[tuple[float, float]]]:
    """Horizontal grid lines at E = 0, 0.5 and 1 across a chart `width` wide."""
    return [[(-2.0, -v * CHART_HEIGHT), (width + 2.0, -v * CHART_HEIGHT)] for v in (0.0, 0.5, 1.0)]
