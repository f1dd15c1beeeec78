"""RGB-D camera models and the CPU renderer (DESIGN §8).

A camera gives what a real Xtion-like sensor gives: colour, depth in metres
along the optical axis (0 where the sensor has no return: beyond range, too
close), intrinsics K and its pose world_T_camera (OpenCV optical frame). The
segmentation image is rendered alongside for ground truth only; it must never
travel to a monitor.

The floor is not rasterised: pybullet's tiny renderer spends most of its time
on pixels that are filled, and the floor fills nearly all of them. The floor
plane z = 0 is ray-cast instead (exact depth, a seeded concrete texture), which
makes a 320x240 frame about six times cheaper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

# Re-exported: the site's size is the wide camera's view; offline code imports it from here.
from agents.worker_sim.layout import SITE_HALF_X as SITE_HALF_X
from agents.worker_sim.layout import SITE_HALF_Y as SITE_HALF_Y
from team.messages import RgbdFrame

# The renderer's own clip planes: wider than the sensor's range so that colour
# still shows what is too close or too far for depth, as a real camera's does.
RENDER_NEAR = 0.02
RENDER_FAR = 12.0

# Wide-view mount (DESIGN §3): straight above the world origin, looking down,
# image "up" along +x. A 3.0 m (y) x 2.6 m (x) floor area centred on the origin
# is in view at depth 3.3 m; tilting the camera only pushes the far edge beyond
# the 3.5 m range (see test_camera_geometry).
WIDE_HEIGHT = 3.3


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Pinhole RGB-D sensor: image size, horizontal field of view, depth range."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 58.0  # Xtion PRO LIVE
    min_range: float = 0.5
    max_range: float = 3.5
    # Scale of the Kinect/Xtion axial noise model sigma(z) = 1.2 mm + 1.9 mm (z - 0.4)^2
    # (Nguyen et al., 2012); 0 gives exact depth.
    depth_noise: float = 0.0

    def intrinsics(self) -> np.ndarray:
        # Square pixels; pixel centres at integer coordinates (OpenCV), which is
        # what a symmetric OpenGL frustum gives with cx = (W - 1) / 2.
        fx = (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)
        return np.array(
            [[fx, 0.0, (self.width - 1) / 2.0], [0.0, fx, (self.height - 1) / 2.0], [0, 0, 1.0]]
        )

    def gl_projection(self) -> list[float]:
        K = self.intrinsics()
        n, f = RENDER_NEAR, RENDER_FAR
        P = np.array(
            [
                [2 * K[0, 0] / self.width, 0, 0, 0],
                [0, 2 * K[1, 1] / self.height, 0, 0],
                [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                [0, 0, -1, 0],
            ]
        )
        return [float(v) for v in P.T.reshape(-1)]  # column-major for pybullet


@dataclass(frozen=True, slots=True)
class CameraImage:
    """One rendered frame. `seg` (pybullet body uid per pixel, -1 floor) is ground truth only."""

    camera: str
    stamp: float
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres along the optical axis, 0 = no return
    seg: np.ndarray  # (H, W) int32
    K: np.ndarray  # (3, 3)
    world_T_camera: np.ndarray  # (4, 4), OpenCV optical frame


def rgbd_frame(
    image: CameraImage, seq: int, model: CameraModel, *, sent_wall: float = 0.0
) -> RgbdFrame:
    """A render as the RgbdFrame the simulator publishes on P/cam/<name>/rgbd.

    Only what a real RGB-D camera gives travels: stamp, seq, K, pose, colour, depth
    and its range. The segmentation is ground truth and never goes into a frame. The
    simulator agent and the evaluations build their frames here, so both see the same.
    """
    return RgbdFrame(
        camera=image.camera,
        stamp=float(image.stamp),
        seq=seq,
        K=np.asarray(image.K, dtype=np.float64),
        world_T_camera=np.asarray(image.world_T_camera, dtype=np.float64),
        rgb=np.ascontiguousarray(image.rgb, dtype=np.uint8),
        depth=np.ascontiguousarray(image.depth, dtype=np.float32),
        depth_range=(float(model.min_range), float(model.max_range)),
        sent_wall=sent_wall,
    )


@dataclass(frozen=True, slots=True)
class Lighting:
    """Tiny-renderer light; varied by the dataset so classifiers do not learn one light."""

    direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.45
    specular: float = 0.05


def wide_camera_pose(height: float = WIDE_HEIGHT) -> np.ndarray:
    """world_T_camera of the fixed wide-view camera: above the origin, optical axis down."""
    T = np.eye(4)
    # columns: optical x (image right) = world -y, optical y (image down) = world -x,
    # optical z (forward) = world -z
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = (0.0, 0.0, height)
    return T


def gl_view(world_T_camera: np.ndarray) -> list[float]:
    """pybullet view matrix (column-major) of an OpenCV-optical camera pose."""
    R = world_T_camera[:3, :3]
    t = world_T_camera[:3, 3]
    camera_T_world = np.eye(4)
    camera_T_world[:3, :3] = R.T
    camera_T_world[:3, 3] = -R.T @ t
    gl_T_optical = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL looks along -z with y up
    V = gl_T_optical @ camera_T_world
    return [float(v) for v in V.T.reshape(-1)]


def project(
    K: np.ndarray, world_T_camera: np.ndarray, point: np.ndarray
) -> tuple[float, float, float]:
    """Pixel (u, v) and depth of a world point."""
    R = world_T_camera[:3, :3]
    pc = R.T @ (np.asarray(point, dtype=float) - world_T_camera[:3, 3])
    u = K[0, 0] * pc[0] / pc[2] + K[0, 2]
    v = K[1, 1] * pc[1] / pc[2] + K[1, 2]
    return float(u), float(v), float(pc[2])


class FloorTexture:
    """Seeded concrete-like floor colour over a square of the floor plane."""

    def __init__(self, seed: int, base_rgb: tuple[int, int, int], half_extent: float = 5.0) -> None:
        rng = np.random.default_rng(seed)
        self.resolution = 0.01  # metres per texel
        n = int(round(2 * half_extent / self.resolution))
        self.half_extent = half_extent
        import cv2

        coarse = rng.normal(0.0, 1.0, (n // 40, n // 40)).astype(np.float32)
        mid = rng.normal(0.0, 1.0, (n // 8, n // 8)).astype(np.float32)
        fine = rng.normal(0.0, 1.0, (n, n)).astype(np.float32)
        shade = (
            6.0 * cv2.resize(coarse, (n, n), interpolation=cv2.INTER_CUBIC)
            + 4.0 * cv2.resize(mid, (n, n), interpolation=cv2.INTER_LINEAR)
            + 3.0 * fine
        )
        base = np.asarray(base_rgb, dtype=np.float32)
        self.texels = np.clip(base[None, None, :] + shade[:, :, None], 0, 255).astype(np.uint8)
        self.outside = np.asarray(base_rgb, dtype=np.uint8)
        # One texel of the base colour around the square (clipping an index onto it is the
        # "outside" test), each texel packed into 4 bytes (RGB + 0) so a gather moves words.
        padded = np.zeros((n + 2, n + 2, 4), dtype=np.uint8)
        padded[:, :, :3] = self.outside
        padded[1:-1, 1:-1, :3] = self.texels
        self._packed = padded.reshape(-1).view(np.uint32)

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """Colours (N, 3) at floor points (N, 2); the base colour outside the textured square."""
        return self.sample_packed(xy).view(np.uint8).reshape(-1, 4)[:, :3]

    def sample_packed(self, xy: np.ndarray) -> np.ndarray:
        """Colours at floor points (N, 2) as (N,) uint32, the bytes R, G, B, 0."""
        n = self.texels.shape[0]
        idx = np.floor((xy + self.half_extent) / self.resolution).astype(np.int64)
        np.clip(idx, -1, n, out=idx)
        idx += 1
        flat = idx[:, 0] * (n + 2) + idx[:, 1]  # texel rows run along world x, columns along y
        packed: np.ndarray = self._packed.take(flat)
        return packed


# Colour where a ray meets nothing (above the horizon): a dim far wall.
_BACKGROUND_RGB = np.array([58, 60, 66], dtype=np.uint8)
_BACKGROUND_PACKED = np.append(_BACKGROUND_RGB, np.uint8(0)).view(np.uint32)[0]


@dataclass(slots=True)
class _FloorCache:
    key: bytes
    hit: np.ndarray  # (H, W) bool, the ray meets the floor in front of the camera
    no_hit: np.ndarray  # (H, W) bool, its complement
    depth: np.ndarray  # (H, W) float32
    rgb: np.ndarray  # (H, W, 3) uint8


@dataclass(slots=True)
class _FloorGeometry:
    """Where the rays of a camera at one height and tilt meet the floor, whatever its place
    and heading on it: moving or turning the camera over the floor only moves those points."""

    rotation: np.ndarray  # (3, 3) world_R_camera the offsets were computed at
    pixels: np.ndarray  # (N,) flat indices of the pixels whose ray meets the floor
    offsets: np.ndarray  # (N, 2) those floor points minus the camera's (x, y), at `rotation`
    hit: np.ndarray  # (H, W) bool
    no_hit: np.ndarray  # (H, W) bool
    depth: np.ndarray  # (H, W) float32, the same at any place and heading


#: Camera poses whose floor a renderer keeps (and as many heights and tilts).
FLOOR_CACHE_POSES = 4

#: pybullet's link-level segmentation value: body uid + (link index + 1) << LINK_SHIFT.
LINK_SHIFT = 24


def link_segment(body: int, link: int) -> int:
    """The segmentation value of `link` of `body` in a frame rendered with `links=True`
    (the base link, -1, keeps the body's own value)."""
    return body + ((link + 1) << LINK_SHIFT)


def segment_body(seg: np.ndarray) -> np.ndarray:
    """Body-level segmentation from a link-level one (background stays -1)."""
    out: np.ndarray = np.where(seg >= 0, seg & ((1 << LINK_SHIFT) - 1), seg)
    return out


class Renderer:
    """Renders one camera of one pybullet client; caches the floor for a fixed pose."""

    def __init__(self, client: int, model: CameraModel, floor: FloorTexture) -> None:
        self.client = client
        self.model = model
        self.floor = floor
        self._K = model.intrinsics()
        self._projection = model.gl_projection()
        # The floor of the last few poses: a fixed camera hits one, a judge's camera moving
        # between a few fixed poses (the baselines) hits each of them.
        self._floor_cache: dict[bytes, _FloorCache] = {}
        self._floor_geometry_cache: dict[bytes, _FloorGeometry] = {}
        h, w = model.height, model.width
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        K = self._K
        self._rays = np.stack(
            [(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1
        )  # (H, W, 3), z = 1 so the ray parameter is the optical depth

    @property
    def K(self) -> np.ndarray:  # noqa: N802 (the camera matrix's own symbol)
        return self._K.copy()

    def _floor(self, world_T_camera: np.ndarray) -> _FloorCache:
        key = np.round(world_T_camera, 9).tobytes()
        cached = self._floor_cache.get(key)
        if cached is not None:
            return cached
        R = world_T_camera[:3, :3]
        c = world_T_camera[:3, 3]
        geometry = self._floor_geometry(R, float(c[2]))
        # R = turn @ geometry.rotation with `turn` about the world z axis (same third row).
        turn = (R @ geometry.rotation.T)[:2, :2]
        points = c[:2] + geometry.offsets @ turn.T
        h, w = geometry.hit.shape
        packed = np.full(h * w, _BACKGROUND_PACKED, dtype=np.uint32)
        packed[geometry.pixels] = self.floor.sample_packed(points)
        rgb = packed.view(np.uint8).reshape(h, w, 4)[:, :, :3]
        if len(self._floor_cache) >= FLOOR_CACHE_POSES:
            self._floor_cache.pop(next(iter(self._floor_cache)))  # the oldest
        floor = _FloorCache(key, geometry.hit, geometry.no_hit, geometry.depth, rgb)
        self._floor_cache[key] = floor
        return floor

    def _floor_geometry(self, R: np.ndarray, height: float) -> _FloorGeometry:
        """The floor's rays for a camera `height` above it whose axes have R's z components
        (its tilt and roll): the local camera keeps both as its base drives and turns."""
        key = np.round(np.append(R[2], height), 9).tobytes()
        cached = self._floor_geometry_cache.get(key)
        if cached is not None:
            return cached
        dirs = self._rays @ R.T  # world directions, (H, W, 3)
        dz = dirs[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz < -1e-9, -height / dz, np.inf)
        hit = np.isfinite(t) & (t > 0)
        depth = np.where(hit, t, 0.0).astype(np.float32)
        geometry = _FloorGeometry(
            rotation=R.copy(),
            pixels=np.flatnonzero(hit),
            offsets=dirs[..., :2][hit] * t[hit][:, None],
            hit=hit,
            no_hit=~hit,
            depth=depth,
        )
        if len(self._floor_geometry_cache) >= FLOOR_CACHE_POSES:
            self._floor_geometry_cache.pop(next(iter(self._floor_geometry_cache)))
        self._floor_geometry_cache[key] = geometry
        return geometry

    def render(
        self,
        name: str,
        stamp: float,
        world_T_camera: np.ndarray,
        lighting: Lighting,
        rng: np.random.Generator | None,
        *,
        links: bool = False,
    ) -> CameraImage:
        """One frame; with `links` the segmentation tells the links of a body apart
        (`segment_body` recovers the body), as a judge of what occludes what needs."""
        model = self.model
        _, _, rgba, zbuf, seg = p.getCameraImage(
            model.width,
            model.height,
            viewMatrix=gl_view(world_T_camera),
            projectionMatrix=self._projection,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=list(lighting.direction),
            lightAmbientCoeff=lighting.ambient,
            lightDiffuseCoeff=lighting.diffuse,
            lightSpecularCoeff=lighting.specular,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if links else 0,
            physicsClientId=self.client,
        )
        shape = (model.height, model.width)
        seg = np.asarray(seg, dtype=np.int32).reshape(shape)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(shape)
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape((*shape, 4))[:, :, :3])
        n, f = np.float32(RENDER_NEAR), np.float32(RENDER_FAR)
        depth = (f * n) / (f - (f - n) * zbuf)
        floor = self._floor(world_T_camera)
        background = seg < 0
        np.copyto(rgb, floor.rgb, where=background[:, :, None])
        np.copyto(depth, floor.depth, where=background)
        if rng is not None and model.depth_noise > 0:
            sigma = np.float32(model.depth_noise) * (
                np.float32(0.0012) + np.float32(0.0019) * np.square(depth - np.float32(0.4))
            )
            depth += rng.standard_normal(shape, dtype=np.float32) * sigma
        no_return = (depth < model.min_range) | (depth > model.max_range)
        no_return |= floor.no_hit & background
        depth[no_return] = 0.0
        return CameraImage(
            camera=name,
            stamp=stamp,
            rgb=rgb,
            depth=depth,
            seg=seg,
            K=self._K.copy(),
            world_T_camera=world_T_camera.copy(),
        )
