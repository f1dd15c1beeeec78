"""Where the working robot's gripper is, from the robot's own pixels (DESIGN §7, task mode).

The arm reaches out of the cart (its grasp point stands 0.45-0.62 m from the cart's centre,
the cart's corners 0.36 m), so the robot's points farthest from its floor centre on the
floor plane are the gripper's. Their mean is the end effector's position. Pure numpy; the
wide view's perception calls it once per frame on the points it already has.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from agents.perception.pipeline import Pieces

#: Share of the robot's points, the farthest out, that stand for the gripper.
TIP_SHARE = 0.03
#: m above the floor: the cart's sides and deck (0.07-0.25 m) and the turret on it.
BODY_BAND = (0.08, 0.32)
#: Fewer points than this (at work resolution) tell nothing: no end effector.
MIN_TIP_POINTS = 4


def farthest_point(
    points: NDArray[np.float64], centre_xy: tuple[float, float], share: float = TIP_SHARE
) -> tuple[float, float, float] | None:
    """Mean of the `share` of world points (N, 3) farthest from `centre_xy` on the floor
    plane (at least MIN_TIP_POINTS of them); None with fewer points than that."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < MIN_TIP_POINTS:
        return None
    d = np.hypot(pts[:, 0] - centre_xy[0], pts[:, 1] - centre_xy[1])
    k = max(MIN_TIP_POINTS, int(round(share * len(pts))))
    tip = pts[np.argpartition(-d, k - 1)[:k]]
    x, y, z = tip.mean(axis=0)
    return (float(x), float(y), float(z))


@dataclass(frozen=True, slots=True)
class ArmObservation:
    """The robot's body and gripper in one frame, world metres; heights above the floor."""

    body: tuple[float, float]  # median floor position of the cart's own points
    gripper: tuple[float, float, float]  # x, y and height of the farthest-out points


def robot_arm(
    robot_pixels: list[NDArray[np.int64]],
    pieces: Pieces,
    box: tuple[float, float, float, float],
) -> ArmObservation | None:
    """The body and the gripper from the robot's pieces inside its (refined) box, in frame
    pixels; None without enough of its points.

    The body is the median of the points at the cart's height (BODY_BAND above the floor):
    a median, unlike the extent of the robot's low points, hardly moves when the arm
    reaches down past the cart's front, so a standing base reads as standing."""
    if not robot_pixels:
        return None
    s = pieces.stride
    w = pieces.segmentation.labels.shape[1]
    pix = np.concatenate(robot_pixels)
    ys, xs = np.divmod(pix, w)
    x0, y0, x1, y1 = (v / s for v in box)
    pix = pix[(xs >= x0 - 1) & (xs <= x1 + 1) & (ys >= y0 - 1) & (ys <= y1 + 1)]
    if len(pix) < MIN_TIP_POINTS:
        return None
    T = pieces.world_T_camera
    cam = pieces.points.reshape(-1, 3)[pix]
    heights = pieces.plane.height(cam)
    pts = cam @ T[:3, :3].T + T[:3, 3]
    lo, hi = BODY_BAND
    band = (heights >= lo) & (heights <= hi)
    if band.sum() < MIN_TIP_POINTS:
        return None
    body = np.median(pts[band, :2], axis=0)
    with_height = np.column_stack([pts[:, :2], heights])
    tip = farthest_point(with_height, (float(body[0]), float(body[1])))
    if tip is None:
        return None
    return ArmObservation((float(body[0]), float(body[1])), tip)
