"""Ground-truth visibility of the ROI in a rendered frame, for `team eval viewpoint` only.

A member is *visible and unoccluded* in a frame when its segmentation mask has enough pixels
with depth, it is not cut by the image border, and almost none of its outline borders a body
nearer to the camera (an occluding contour: the neighbour pixel belongs to another body whose
depth is smaller). Background (floor, beyond range) and bodies behind it do not occlude.
This reads the simulator's segmentation: it must never run inside a monitor.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class VisibilityParams:
    min_pixels: int = 15  # fewer is not "seen" at 320 x 240
    max_occluded: float = 0.1  # share of the outline bordering a nearer body
    max_cut: float = 0.05  # share of the outline on the image border
    min_depth_share: float = 0.5  # share of its pixels with a depth return (in range)
    depth_tolerance_m: float = 0.02  # nearer by more than this occludes


def member_visible(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    body: int,
    params: VisibilityParams | None = None,
    *,
    not_occluders: Iterable[int] = (),
) -> bool:
    """Whether segmentation value `body` is visible and unoccluded (see module doc)."""
    return why_not_visible(seg, depth, body, params, not_occluders=not_occluders) is None


def why_not_visible(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    body: int,
    params: VisibilityParams | None = None,
    *,
    not_occluders: Iterable[int] = (),
) -> str | None:
    """None when `body` is visible and unoccluded, else the reason: "unseen" (too few
    pixels), "no_depth" (out of range), "cut" (by the image border) or "occluded".

    not_occluders: bodies that do not count as hiding it — the gripper's fingers across an
    object it carries are how it is held, not something in the way.
    """
    ignored = np.asarray(sorted(set(not_occluders)), dtype=np.int64)
    p = params or VisibilityParams()
    mask = seg == body
    count = int(mask.sum())
    if count < p.min_pixels:
        return "unseen"
    if float((depth[mask] > 0).mean()) < p.min_depth_share:
        return "no_depth"
    h, w = seg.shape
    outline = 0
    occluded = 0
    cut = 0
    # The four neighbours of every mask pixel: outside the image (cut), or another value.
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        ys, xs = np.nonzero(mask)
        ny, nx = ys + dy, xs + dx
        inside = (ny >= 0) & (ny < h) & (nx >= 0) & (nx < w)
        cut += int((~inside).sum())
        ys, xs, ny, nx = ys[inside], xs[inside], ny[inside], nx[inside]
        other = seg[ny, nx] != body
        outline += int(other.sum())
        ys, xs, ny, nx = ys[other], xs[other], ny[other], nx[other]
        neighbour = seg[ny, nx]
        nd = depth[ny, nx]
        md = depth[ys, xs]
        nearer = (neighbour >= 0) & (nd > 0) & (md > 0) & (nd < md - p.depth_tolerance_m)
        if ignored.size:
            nearer &= ~np.isin(neighbour, ignored)
        occluded += int(nearer.sum())
    total = outline + cut
    if total == 0:
        return None
    if cut / total > p.max_cut:
        return "cut"
    if occluded / total > p.max_occluded:
        return "occluded"
    return None


def main_occluder(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    body: int,
    params: VisibilityParams | None = None,
    *,
    not_occluders: Iterable[int] = (),
) -> int | None:
    """The body nearer to the camera that borders most of `body`'s outline (None: none does).

    For the evaluation's breakdown of why a member was missed: who hid it.
    """
    p = params or VisibilityParams()
    ignored = set(not_occluders)
    mask = seg == body
    h, w = seg.shape
    counts: dict[int, int] = {}
    ys0, xs0 = np.nonzero(mask)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        ny, nx = ys0 + dy, xs0 + dx
        inside = (ny >= 0) & (ny < h) & (nx >= 0) & (nx < w)
        ys, xs, ny, nx = ys0[inside], xs0[inside], ny[inside], nx[inside]
        neighbour = seg[ny, nx]
        nd = depth[ny, nx]
        md = depth[ys, xs]
        nearer = (neighbour >= 0) & (neighbour != body) & (nd > 0) & (md > 0)
        nearer &= nd < md - p.depth_tolerance_m
        values, n = np.unique(neighbour[nearer], return_counts=True)
        for value, count in zip(values.tolist(), n.tolist(), strict=True):
            if value not in ignored:
                counts[value] = counts.get(value, 0) + count
    if not counts:
        return None
    return max(counts, key=lambda k: counts[k])


def project(
    point_world: FloatArray, K: FloatArray, world_T_camera: FloatArray
) -> tuple[float, float, float]:
    """(u, v, depth along the optical axis) of a world point; depth <= 0 behind the camera."""
    R, t = world_T_camera[:3, :3], world_T_camera[:3, 3]
    pc = R.T @ (np.asarray(point_world, dtype=np.float64) - t)
    if pc[2] <= 1e-9:
        return (math.nan, math.nan, float(pc[2]))
    return (
        float(K[0, 0] * pc[0] / pc[2] + K[0, 2]),
        float(K[1, 1] * pc[1] / pc[2] + K[1, 2]),
        float(pc[2]),
    )


def all_visible(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    bodies: Iterable[int],
    params: VisibilityParams | None = None,
) -> bool:
    """Every body visible and unoccluded; False for an empty set is never asked (callers skip)."""
    return all(member_visible(seg, depth, b, params) for b in bodies)


def centred(
    point_world: FloatArray, K: FloatArray, world_T_camera: FloatArray, width: int, height: int
) -> bool:
    """The point projects into the middle third of the image, both across and down."""
    R, t = world_T_camera[:3, :3], world_T_camera[:3, 3]
    pc = R.T @ (np.asarray(point_world, dtype=np.float64) - t)
    if pc[2] <= 0:
        return False
    u = K[0, 0] * pc[0] / pc[2] + K[0, 2]
    v = K[1, 1] * pc[1] / pc[2] + K[1, 2]
    return bool(width / 3 <= u <= 2 * width / 3 and height / 3 <= v <= 2 * height / 3)


def jerk_rms(velocities: FloatArray, dt: float) -> float:
    """RMS of the planar jerk (m/s³) of (N, ≥2) velocities sampled every dt; 0 for N < 3."""
    v = np.asarray(velocities, dtype=np.float64)
    if len(v) < 3:
        return 0.0
    jerk = np.diff(v[:, :2], n=2, axis=0) / (dt * dt)
    return float(np.sqrt(np.mean(np.sum(jerk * jerk, axis=1))))
