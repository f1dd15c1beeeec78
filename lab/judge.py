"""The judges' geometry: ground-truth visibility of a ROI in a render, why a member was
missed, and the local robot's clearance. Evaluation only (`team eval viewpoint`).

A member is *visible and unoccluded* in a frame when its segmentation mask has enough pixels
with depth, it is not cut by the image border, and almost none of its outline borders a body
nearer to the camera (an occluding contour: the neighbour pixel belongs to another body whose
depth is smaller). Background (floor, beyond range) and bodies behind it do not occlude.
Renders come with link-level segmentation (`Site.render(links=True)`, `Site.render_from`):
the working robot's cart, arm and palm are occluders like any body; only the fingers are
spared, and only as occluders of what they hold (`Site.finger_segments`).
This reads the simulator's segmentation: it must never run inside a monitor.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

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


def roi_misses(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    members: Iterable[int],
    held: Iterable[int],
    fingers: Iterable[int],
    params: VisibilityParams | None = None,
) -> dict[int, str]:
    """Segmentation value -> why that member is not seen whole (members seen are left out).

    held: the members in the gripper, whose fingers do not count as hiding them."""
    spared = tuple(fingers)
    held_set = set(held)
    out = {}
    for body in members:
        why = why_not_visible(
            seg, depth, body, params, not_occluders=spared if body in held_set else ()
        )
        if why is not None:
            out[body] = why
    return out


def miss_cause(
    seg: NDArray[np.integer],
    depth: NDArray[np.floating],
    body: int,
    centre_world: Iterable[float],
    K: FloatArray,
    world_T_camera: FloatArray,
    depth_range: tuple[float, float],
    robot_body: int,
    params: VisibilityParams | None = None,
    spare: Iterable[int] = (),
) -> str | None:
    """None when `body` is seen whole, else the cause: outside_fov, cut, occluded_by_robot /
    occluded_by_object (its outline borders a nearer body), hidden_by_robot /
    hidden_by_object (too few pixels and a nearer body covers its centre), too_far /
    too_near (no depth return), too_small. `seg` may be link-level: any link of
    `robot_body` is the robot."""
    spare = tuple(spare)
    why = why_not_visible(seg, depth, body, params, not_occluders=spare)
    if why is None:
        return None

    def is_robot(value: int) -> bool:
        return value >= 0 and (value & ((1 << 24) - 1)) == robot_body

    h, w = seg.shape
    u, v, z = project(np.asarray(list(centre_world), dtype=np.float64), K, world_T_camera)
    in_image = z > 0 and 0 <= u < w and 0 <= v < h
    if why == "cut":
        return "cut"
    if why == "occluded":
        who = main_occluder(seg, depth, body, params, not_occluders=spare)
        return "occluded_by_robot" if who is not None and is_robot(who) else "occluded_by_object"
    if not in_image:
        return "outside_fov"
    if z > depth_range[1]:
        return "too_far"
    if z < depth_range[0]:
        return "too_near"
    if why == "no_depth":
        return "too_far" if z > 0.5 * sum(depth_range) else "too_near"
    at = int(seg[int(round(v)), int(round(u))])
    d_at = float(depth[int(round(v)), int(round(u))])
    if at not in (-1, body) and (d_at == 0.0 or d_at < z):
        return "hidden_by_robot" if is_robot(at) else "hidden_by_object"
    return "too_small"


@dataclass(slots=True)
class ClearanceMeter:
    """The least clearance of one episode's local robot.

    A base the scenario starts inside the safety distance of an object (or overlapping it)
    is judged from the moment it first stands clear by the safety distance: getting there
    is the scenario's doing, and `start` says how deep it began.
    """

    safety_distance: float
    start: float | None = None
    cleared: bool = False
    since_clear: float = math.inf  # the least since the base first stood clear
    overall: float = math.inf  # the least of all, for a base that never got clear

    @property
    def start_inside(self) -> bool:
        return self.start is not None and self.start < self.safety_distance

    @property
    def minimum(self) -> float:
        return self.since_clear if self.cleared else self.overall

    def add(self, clearance: float) -> None:
        if self.start is None:
            self.start = clearance
        self.overall = min(self.overall, clearance)
        self.cleared = self.cleared or clearance >= self.safety_distance
        if self.cleared:
            self.since_clear = min(self.since_clear, clearance)


def point_polygon_distance(point: FloatArray, polygon: FloatArray) -> float:
    """Distance from a point to a convex polygon (counter-clockwise corners); 0 inside."""
    n = len(polygon)
    inside = True
    best = math.inf
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        edge = b - a
        if edge[0] * (point[1] - a[1]) - edge[1] * (point[0] - a[0]) < 0:
            inside = False
        t = float(np.clip((point - a) @ edge / max(float(edge @ edge), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(a + t * edge - point)))
    return 0.0 if inside else best


def points_polygon_distance(points: FloatArray, polygon: FloatArray) -> FloatArray:
    """`point_polygon_distance` of many points (N, 2) at once; 0 inside."""
    pts = np.asarray(points, dtype=np.float64)
    a = np.asarray(polygon, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    edge = b - a  # (E, 2)
    rel = pts[:, None, :] - a[None, :, :]  # (N, E, 2)
    t = np.clip((rel * edge).sum(-1) / np.maximum((edge * edge).sum(-1), 1e-12), 0.0, 1.0)
    nearest = a[None] + t[..., None] * edge[None]
    gaps = np.linalg.norm(nearest - pts[:, None, :], axis=-1).min(axis=1)
    cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
    inside = (cross >= 0).all(axis=1)
    out: FloatArray = np.where(inside, 0.0, gaps)
    return out


def robot_polygon(pose: Iterable[float], grasp_point: Iterable[float]) -> FloatArray:
    """The working robot's footprint: its cart, stretched to cover the gripper (5 cm round
    it), as the simulator's reference ROI draws it."""
    from agents.worker_sim.geometry import footprint
    from agents.worker_sim.reference_roi import cart_rectangle

    x, y, yaw = (float(v) for v in pose)
    (cx, cy), (length, width) = cart_rectangle((x, y, yaw), list(grasp_point))
    c, s = math.cos(yaw), math.sin(yaw)
    centre = (x + c * cx - s * cy, y + s * cx + c * cy)
    polygon: FloatArray = footprint(centre, yaw, float(length), float(width))
    return polygon


def nearest_obstacle(
    site: Any, local_radius: float, pose: Sequence[float] | None = None
) -> tuple[float, str]:
    """Free distance between the local robot's footprint (the first's, or one at `pose`) and
    every object's and the working robot's footprints (the simulator's state), and what it
    is measured to ("robot" or the object's class)."""
    from agents.worker_sim.geometry import footprint

    where = site.local.pose if pose is None else pose
    centre = np.array([float(where[0]), float(where[1])])
    polygons = [("robot", robot_polygon(site.worker.pose, site.grasp_point()))]
    for obj in site.objects:
        T = site.object_pose(obj)
        yaw = math.atan2(T[1, 0], T[0, 0])
        polygons.append((obj.cls, footprint(T[:3, 3], yaw, obj.size[0], obj.size[1])))
    gap, name = min((point_polygon_distance(centre, poly), name) for name, poly in polygons)
    return gap - local_radius, name
