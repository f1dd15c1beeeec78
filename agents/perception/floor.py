"""Floor plane: RANSAC fit on the depth point cloud, or the known floor z = 0.

A fixed camera (the wide view) fits the plane once and caches it; the cache
is checked now and then and refitted when it no longer explains the image, when
the camera pose changes, or on demand (`FloorModel.invalidate`). A moving camera
(the local view) can skip RANSAC and take the floor z = 0 through its known pose.
Planes live in the camera frame: n·p + d = 0, |n| = 1, n pointing up (towards
the camera), so n·p + d is the height of p above the floor.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from agents.perception.geometry import FloatArray


class FloorNotFoundError(RuntimeError):
    """No plane in the image explains enough of it to be the floor."""


@dataclass(frozen=True, slots=True)
class Plane:
    normal: FloatArray  # (3,), unit, camera frame, pointing to the camera's side
    offset: float

    def height(self, points: FloatArray) -> FloatArray:
        return points @ self.normal + self.offset

    @staticmethod
    def from_world_floor(world_T_camera: FloatArray) -> Plane:
        """The world floor z = 0 in the camera frame: height = (R p + t)_z."""
        return Plane(normal=world_T_camera[2, :3].copy(), offset=float(world_T_camera[2, 3]))


def fit_plane_ransac(
    points: FloatArray,
    *,
    rng: np.random.Generator,
    iterations: int = 256,
    inlier_tol: float = 0.01,
    sample_size: int = 4000,
    up_hint: FloatArray | None = None,
    max_tilt_deg: float = 25.0,
) -> tuple[Plane, float]:
    """Best plane through (N, 3) finite points and the fraction of points within `inlier_tol`.

    All hypotheses are scored at once against a random subsample (one matrix
    product), the winner is refined by least squares on its inliers in the full
    set. `up_hint` (camera frame) rejects planes tilted more than `max_tilt_deg`
    from it, so a wall or a big box top cannot win.
    """
    n = len(points)
    if n < 3:
        raise FloorNotFoundError(f"only {n} valid depth points")
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    normals[ok] /= norms[ok, None]
    if up_hint is not None:
        flip = normals @ up_hint < 0
        normals[flip] *= -1
        ok &= normals @ up_hint >= np.cos(np.radians(max_tilt_deg))
    if not ok.any():
        raise FloorNotFoundError("no plane hypothesis close to the expected floor orientation")
    normals, a = normals[ok], a[ok]
    offsets = -np.einsum("ij,ij->i", normals, a)
    sub = points[rng.integers(0, n, size=min(sample_size, n))]
    dist = np.abs(sub @ normals.T + offsets)  # (S, H)
    best = int(np.argmax((dist < inlier_tol).sum(axis=0)))
    plane = _refine(points, normals[best], float(offsets[best]), inlier_tol)
    if up_hint is not None and plane.normal @ up_hint < 0 or up_hint is None and plane.offset < 0:
        plane = Plane(-plane.normal, -plane.offset)
    inliers = float(np.mean(np.abs(plane.height(points)) < inlier_tol))
    return plane, inliers


def _refine(points: FloatArray, normal: FloatArray, offset: float, tol: float) -> Plane:
    inl = points[np.abs(points @ normal + offset) < tol]
    if len(inl) < 3:
        return Plane(normal, offset)
    centre = inl.mean(axis=0)
    _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
    n = vt[2]
    if n @ normal < 0:
        n = -n
    return Plane(n, float(-n @ centre))


@dataclass(slots=True)
class FloorModel:
    """The floor of one camera: cached RANSAC plane, or the known floor z = 0.

    `mode="ransac"` suits a fixed camera; `mode="known_pose"` a moving one whose
    pose is trusted. A cached plane is re-checked every `check_every` frames and
    refitted if fewer than `min_inliers_cached` of the points it explained
    before still lie on it (the camera moved, the floor changed).
    """

    mode: Literal["ransac", "known_pose"] = "ransac"
    inlier_tol: float = 0.01  # m; the depth noise of the floor plus its unevenness
    min_inlier_fraction: float = 0.2  # of valid pixels: less and it is not the floor
    check_every: int = 30  # frames between checks of the cached plane
    min_inliers_cached: float = 0.8  # of the inlier fraction at fit time
    max_points: int = 40000  # subsample for fitting; more adds time, not accuracy
    seed: int = 0
    _plane: Plane | None = None
    _fit_inliers: float = 0.0
    _fit_pose: FloatArray | None = None
    _frames: int = 0
    fits: int = 0

    @property
    def plane(self) -> Plane | None:
        return self._plane

    def invalidate(self) -> None:
        self._plane = None

    def update(
        self, points_cam: FloatArray, valid: NDArray[np.bool_], world_T_camera: FloatArray
    ) -> Plane:
        """The floor plane for this frame (camera frame), fitting it when needed."""
        known = Plane.from_world_floor(world_T_camera)
        if self.mode == "known_pose":
            return known
        self._frames += 1
        if self._plane is not None and self._fit_pose is not None:
            moved = not np.allclose(self._fit_pose, world_T_camera, atol=1e-4)
            if moved:
                self._plane = None
            elif self._frames % self.check_every == 0:
                pts = self._sample(points_cam, valid, 4000)
                frac = float(np.mean(np.abs(self._plane.height(pts)) < self.inlier_tol))
                if frac < self.min_inliers_cached * self._fit_inliers:
                    self._plane = None
        if self._plane is None:
            pts = self._sample(points_cam, valid, self.max_points)
            rng = np.random.default_rng(self.seed + self.fits)
            plane, frac = fit_plane_ransac(
                pts, rng=rng, inlier_tol=self.inlier_tol, up_hint=known.normal
            )
            if frac < self.min_inlier_fraction:
                raise FloorNotFoundError(f"best plane explains only {frac:.0%} of the depth points")
            self._plane, self._fit_inliers = plane, frac
            self._fit_pose = world_T_camera.copy()
            self.fits += 1
        return self._plane

    def _sample(self, points_cam: FloatArray, valid: NDArray[np.bool_], k: int) -> FloatArray:
        flat = np.flatnonzero(valid)
        if len(flat) > k:
            step = len(flat) / k
            flat = flat[(np.arange(k) * step).astype(np.int64)]
        return points_cam.reshape(-1, 3)[flat]
