"""3-D position and size of a segmented object from depth and the camera model.

The object's visible points are dropped onto the floor plane; the centre of
their minimum-area rectangle is the footprint centre, its sides the length and
width (length >= width), and the heights of the points above the floor give the
top and the bottom. Seen from above, a box's top face and the sides facing the
camera both drop inside its footprint, so the rectangle is the footprint itself
wherever the object is not occluded. Position = footprint centre at mid height.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agents.perception.floor import Plane
from agents.perception.geometry import FloatArray


@dataclass(frozen=True, slots=True)
class ObjectGeometry:
    position: tuple[float, float, float]  # world, m: footprint centre at mid height
    size: tuple[float, float, float]  # length >= width along the footprint, height; m
    yaw: float  # of the footprint's long side in the world xy plane, rad
    top: float  # m above the floor
    bottom: float  # m above the floor (0 when it rests on the floor)


def measure_object(
    points_cam: FloatArray,
    plane: Plane,
    world_T_camera: FloatArray,
    *,
    on_floor: bool,
) -> ObjectGeometry:
    """Geometry of one object from its (N, 3) camera-frame points.

    `on_floor`: the segment meets the floor without a depth step, so its bottom
    is the floor (the segmentation cut its lowest centimetre as floor); otherwise
    the lowest visible point is the bottom (an object in the gripper).
    """
    h = plane.height(points_cam)
    foot_cam = points_cam - h[:, None] * plane.normal
    R, t = world_T_camera[:3, :3], world_T_camera[:3, 3]
    foot = foot_cam @ R.T + t
    # 1st and 99th percentiles (np.partition: a full percentile costs 10x more)
    k = len(h) // 100
    lo_hi = np.partition(h, (k, len(h) - 1 - k))
    bottom, top = float(lo_hi[k]), float(lo_hi[len(h) - 1 - k])
    if on_floor:
        bottom = 0.0
    bottom = min(bottom, top)
    (cx, cy), (sw, sh), angle = cv2.minAreaRect(foot[:, :2].astype(np.float32))
    length, width = (sw, sh) if sw >= sh else (sh, sw)
    yaw = np.radians(angle) if sw >= sh else np.radians(angle + 90.0)
    yaw = float((yaw + np.pi / 2) % np.pi - np.pi / 2)
    floor_z = float(np.mean(foot[:, 2]))
    mid = 0.5 * (top + bottom)  # the floor is level in the world: heights add to z
    pos = (float(cx), float(cy), floor_z + mid)
    return ObjectGeometry(
        position=pos,
        size=(float(length), float(width), float(top - bottom)),
        yaw=yaw,
        top=top,
        bottom=bottom,
    )
