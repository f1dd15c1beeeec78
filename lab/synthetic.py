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


@dataclass(frozen=True)
class StampedFrame:
    """What the wide perception's `step` reads of a camera frame (a stand-in for RgbdFrame)."""

    stamp: float
    K: FloatArray
    world_T_camera: FloatArray
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]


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


@dataclass(frozen=True, slots=True)
class SyntheticInstance:
    instance_id: int
    cls: str
    learned: bool
    box: tuple[float, float, float, float] | None
    visible_px: int
    position: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SyntheticScene:
    """Shaped like the simulator's labelled scenes, for training smoke tests without it."""

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    K: FloatArray
    world_T_camera: FloatArray
    seg: NDArray[np.int32]
    instances: list[SyntheticInstance]
    robot_box: tuple[float, float, float, float] | None
    robot_instance_ids: list[int]
    carried_id: int | None = None


# name -> (size range low, size range high, base colour); sizes along x, y, z in m
SYNTHETIC_CLASSES: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[int, int, int]]] = {
    "crate": ((0.18, 0.18, 0.15), (0.25, 0.25, 0.22), (150, 100, 50)),
    "plank": ((0.4, 0.06, 0.03), (0.6, 0.1, 0.05), (200, 180, 120)),
    "pillar": ((0.06, 0.06, 0.3), (0.09, 0.09, 0.45), (70, 160, 70)),
}
SYNTHETIC_UNLEARNED = ("slab", ((0.3, 0.3, 0.02), (0.35, 0.35, 0.04), (160, 40, 160)))


def synthetic_scenes(
    n_scenes: int, seed: int, *, width: int = 320, height: int = 240, include_unlearned: bool = True
) -> list[SyntheticScene]:
    """Random layouts of the synthetic classes around a two-box "robot"."""
    rng = np.random.default_rng(seed)
    K, T = wide_camera(width, height)
    scenes = []
    for _ in range(n_scenes):
        boxes: list[SyntheticBox] = []
        kinds: list[tuple[str, bool]] = []
        rx, ry = float(rng.uniform(1.2, 2.4)), float(rng.uniform(-0.8, 0.8))
        boxes.append(SyntheticBox((rx, ry, 0.15), (0.5, 0.4, 0.3), 0.0, (60, 60, 190)))
        boxes.append(SyntheticBox((rx, ry, 0.45), (0.1, 0.1, 0.3), 0.0, (230, 130, 20)))
        kinds += [("robot", True), ("robot", True)]
        entries = list(SYNTHETIC_CLASSES.items())
        if include_unlearned:
            entries.append(SYNTHETIC_UNLEARNED)
        taken = [(rx, ry, 0.45)]
        for _ in range(int(rng.integers(4, 9))):
            name, (lo, hi, colour) = entries[int(rng.integers(len(entries)))]
            for _attempt in range(20):
                x, y = float(rng.uniform(0.8, 3.0)), float(rng.uniform(-1.3, 1.3))
                if all(np.hypot(x - a, y - b) > r + 0.3 for a, b, r in taken):
                    break
            else:
                continue
            size = tuple(float(v) for v in rng.uniform(lo, hi))
            shade = rng.uniform(0.8, 1.2, size=3)
            col = tuple(int(c) for c in np.clip(np.array(colour) * shade, 0, 255))
            yaw = float(rng.uniform(0, np.pi))
            boxes.append(SyntheticBox((x, y, size[2] / 2), size, yaw, col))  # type: ignore[arg-type]
            kinds.append((name, name in SYNTHETIC_CLASSES))
            taken.append((x, y, 0.5 * max(size[:2])))
        f = render_boxes(K, T, width, height, boxes)
        instances = []
        for i, ((name, learned), b) in enumerate(zip(kinds, boxes, strict=True)):
            if name == "robot":
                continue
            ys, xs = np.nonzero(f.seg == i)
            box = (
                (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
                if len(xs)
                else None
            )
            instances.append(SyntheticInstance(i, name, learned, box, len(xs), b.centre, b.size))
        ys, xs = np.nonzero((f.seg == 0) | (f.seg == 1))
        robot_box = (
            (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
            if len(xs)
            else None
        )
        scenes.append(SyntheticScene(f.rgb, f.depth, K, T, f.seg, instances, robot_box, [0, 1]))
    return scenes
