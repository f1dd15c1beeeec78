"""Small rigid-body helpers shared by the simulator modules (pure numpy, no pybullet).

Conventions: world frame of DESIGN §3 (origin on the floor below the wide-view
camera, x forward, y left, z up); quaternions in pybullet order (x, y, z, w);
camera frames in the OpenCV optical convention (x right, y down, z forward).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Quat = tuple[float, float, float, float]


def wrap_angle(angle: float) -> float:
    """Angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def quat_from_yaw(yaw: float) -> Quat:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def rotation_from_quat(q: Sequence[float]) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_rotation(R: np.ndarray) -> Quat:
    """Quaternion (x, y, z, w) of a proper rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = (
            0.25 * s,
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (
            (m[2, 1] - m[1, 2]) / s,
            0.25 * s,
            (m[0, 1] + m[1, 0]) / s,
            (m[0, 2] + m[2, 0]) / s,
        )
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (
            (m[0, 2] - m[2, 0]) / s,
            (m[0, 1] + m[1, 0]) / s,
            0.25 * s,
            (m[1, 2] + m[2, 1]) / s,
        )
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (
            (m[1, 0] - m[0, 1]) / s,
            (m[0, 2] + m[2, 0]) / s,
            (m[1, 2] + m[2, 1]) / s,
            0.25 * s,
        )
    return (x, y, z, w)


def yaw_from_quat(q: Sequence[float]) -> float:
    """Heading of the body's x axis projected on the floor."""
    R = rotation_from_quat(q)
    return math.atan2(R[1, 0], R[0, 0])


def transform(R: np.ndarray, t: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float)
    return T


def pose_matrix(position: Sequence[float], quat: Sequence[float]) -> np.ndarray:
    return transform(rotation_from_quat(quat), position)


def footprint(center: Sequence[float], yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle on the floor, counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = length / 2.0, width / 2.0
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    R = np.array([[c, -s], [s, c]])
    return local @ R.T + np.asarray(center[:2], dtype=float)


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p))


def _inside_convex(poly: np.ndarray, p: np.ndarray) -> bool:
    """p inside (or on) a convex polygon given counter-clockwise."""
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < -1e-12:
            return False
    return True


def _segments_intersect(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < 0 and o3 * o4 < 0


def polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two convex polygons (counter-clockwise corners); 0 if they overlap."""
    if any(_inside_convex(q, v) for v in p) or any(_inside_convex(p, v) for v in q):
        return 0.0
    n, m = len(p), len(q)
    for i in range(n):
        for j in range(m):
            if _segments_intersect(p[i], p[(i + 1) % n], q[j], q[(j + 1) % m]):
                return 0.0
    best = math.inf
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        for v in q:
            best = min(best, _segment_point_distance(a, b, v))
    for j in range(m):
        a, b = q[j], q[(j + 1) % m]
        for v in p:
            best = min(best, _segment_point_distance(a, b, v))
    return best


def polygon_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise distances (N, M) between convex polygons a (N, V, 2) and b (M, W, 2),
    all counter-clockwise; 0 where they overlap (separating-axis test)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)

    def point_to_edges(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
        # points (..., P, 1, 2) against the edges of poly (..., 1, E, 2): min over both
        start = poly
        end = np.roll(poly, -1, axis=-2)
        edge = end - start
        denom = np.maximum((edge * edge).sum(-1), 1e-18)
        t = np.clip(((points - start) * edge).sum(-1) / denom, 0.0, 1.0)
        closest = start + t[..., None] * edge
        d: np.ndarray = np.sqrt(((points - closest) ** 2).sum(-1)).min(axis=(-1, -2))
        return d

    # vertices of one against edges of the other, both ways: exact for disjoint convex shapes
    d_ab = point_to_edges(a[:, None, :, None, :], b[None, :, None, :, :])
    d_ba = point_to_edges(b[None, :, :, None, :], a[:, None, None, :, :])
    dist = np.minimum(d_ab, d_ba)

    def normals(poly: np.ndarray) -> np.ndarray:
        edge = np.roll(poly, -1, axis=-2) - poly
        return np.stack([edge[..., 1], -edge[..., 0]], axis=-1)

    na = np.broadcast_to(normals(a)[:, None], (a.shape[0], b.shape[0], a.shape[1], 2))
    nb = np.broadcast_to(normals(b)[None, :], (a.shape[0], b.shape[0], b.shape[1], 2))
    axes = np.concatenate([na, nb], axis=2)  # (N, M, V + W, 2)
    proj_a = np.einsum("nmkc,nvc->nmkv", axes, a)
    proj_b = np.einsum("nmkc,mwc->nmkw", axes, b)
    separated = (proj_a.max(-1) < proj_b.min(-1)) | (proj_b.max(-1) < proj_a.min(-1))
    overlap = ~separated.any(-1)
    return np.where(overlap, 0.0, dist)


def footprints(centres: np.ndarray, yaws: np.ndarray, extents: np.ndarray) -> np.ndarray:
    """Corners (N, 4, 2) of N floor rectangles, counter-clockwise."""
    c, s = np.cos(yaws), np.sin(yaws)
    hx, hy = extents[:, 0] / 2, extents[:, 1] / 2
    local = np.stack(
        [
            np.stack([hx, hy], -1),
            np.stack([-hx, hy], -1),
            np.stack([-hx, -hy], -1),
            np.stack([hx, -hy], -1),
        ],
        axis=1,
    )  # (N, 4, 2)
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], axis=1)  # (N, 2, 2)
    out: np.ndarray = np.einsum("nij,nkj->nki", R, local) + centres[:, None, :2]
    return out
