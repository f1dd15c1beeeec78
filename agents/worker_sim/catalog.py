"""The site's object classes: learned ones (the classifier is trained on them)
and unlearned ones (shapes it never sees, from pybullet_data).

Learned class names are WordNet 3.0 nouns (DESIGN §5 measures semantic
similarity on them); multi-word names use underscores. Every class draws its
size and shape from a seeded generator, and its colour from a palette, so that
one seed gives one site and many seeds give a wide training set.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agents.worker_sim.urdf import Box, Cylinder, Link, Part, Rgba, robot_urdf

Rgb = tuple[float, float, float]

LEARNED_CLASSES = (
    "pipe",
    "valve",
    "debris",
    "pencil",
    "crate",
    "spray_can",
    "wrench",
    "bucket",
    "cone",
    "holder",
)
# name -> (pybullet_data file or directory pattern, scale range)
UNLEARNED_CLASSES: dict[str, tuple[str, tuple[float, float]]] = {
    "duck": ("duck_vhacd.urdf", (2.4, 3.4)),
    "teddy": ("teddy_vhacd.urdf", (2.4, 3.4)),
    "soccer_ball": ("soccerball.urdf", (0.2, 0.28)),
    "random_object": ("random_urdfs/{:03d}/{:03d}.urdf", (2.0, 3.2)),
}
N_RANDOM_URDFS = 1000


def is_learned(cls: str) -> bool:
    return cls in LEARNED_CLASSES


def known_class(cls: str) -> bool:
    return cls in LEARNED_CLASSES or cls in UNLEARNED_CLASSES


PALETTES: dict[str, tuple[Rgb, ...]] = {
    "pipe": (
        (0.55, 0.57, 0.6),
        (0.85, 0.45, 0.12),
        (0.15, 0.35, 0.7),
        (0.2, 0.55, 0.3),
        (0.92, 0.92, 0.9),
        (0.35, 0.3, 0.28),
    ),
    "valve": (
        (0.8, 0.1, 0.1),
        (0.85, 0.2, 0.15),
        (0.1, 0.3, 0.75),
        (0.15, 0.55, 0.25),
        (0.9, 0.75, 0.1),
    ),
    "debris": (
        (0.55, 0.53, 0.5),
        (0.45, 0.38, 0.3),
        (0.62, 0.58, 0.52),
        (0.38, 0.36, 0.35),
        (0.6, 0.45, 0.35),
    ),
    "pencil": (
        (0.95, 0.78, 0.1),
        (0.9, 0.2, 0.2),
        (0.2, 0.45, 0.85),
        (0.25, 0.6, 0.3),
        (0.95, 0.55, 0.15),
    ),
    "crate": (
        (0.62, 0.45, 0.25),
        (0.15, 0.35, 0.7),
        (0.75, 0.2, 0.15),
        (0.2, 0.55, 0.3),
        (0.3, 0.3, 0.32),
    ),
    "spray_can": (
        (0.85, 0.1, 0.1),
        (0.1, 0.4, 0.85),
        (0.95, 0.85, 0.1),
        (0.15, 0.6, 0.25),
        (0.9, 0.9, 0.92),
        (0.1, 0.1, 0.12),
    ),
    "wrench": ((0.7, 0.72, 0.75), (0.8, 0.15, 0.12), (0.15, 0.3, 0.7), (0.2, 0.2, 0.22)),
    "bucket": (
        (0.15, 0.4, 0.8),
        (0.85, 0.2, 0.15),
        (0.95, 0.6, 0.1),
        (0.2, 0.6, 0.3),
        (0.9, 0.9, 0.88),
        (0.5, 0.5, 0.52),
    ),
    "cone": ((0.98, 0.42, 0.05), (0.95, 0.3, 0.05), (0.95, 0.8, 0.1)),
    "holder": ((0.3, 0.3, 0.33), (0.6, 0.62, 0.65), (0.15, 0.35, 0.6), (0.55, 0.15, 0.15)),
    "duck": ((1.0, 1.0, 0.4), (1.0, 0.85, 0.2), (0.95, 0.95, 0.95)),
    "teddy": ((1.0, 0.4, 0.4), (0.6, 0.4, 0.25), (0.85, 0.75, 0.6)),
    "soccer_ball": ((1.0, 1.0, 1.0), (0.9, 0.9, 0.2), (0.2, 0.5, 0.9)),
    "random_object": (
        (0.4, 0.1, 0.6),
        (0.1, 0.7, 0.7),
        (0.8, 0.3, 0.6),
        (0.5, 0.8, 0.2),
        (0.9, 0.5, 0.3),
    ),
}


def sample_colour(cls: str, rng: np.random.Generator) -> Rgb:
    """A palette colour with a little jitter: varied, yet still looks like its class."""
    palette = PALETTES[cls]
    base = np.asarray(palette[int(rng.integers(len(palette)))])
    # mostly brightness (dirt, light, wear), a little hue: greys stay grey
    c = np.clip(base * rng.uniform(0.85, 1.15) + rng.uniform(-0.03, 0.03, 3), 0.0, 1.0)
    return (float(c[0]), float(c[1]), float(c[2]))


@dataclass(frozen=True, slots=True)
class Shape:
    """A learned object's generated body. The link frame is the centre of its box."""

    urdf: str
    size: tuple[float, float, float]  # box extents in the object frame (x along its length)
    mass: float  # 0: fixed to the floor (valve, holder are mounted)
    grip_width: float  # across the fingers when grasped
    grip_height: float  # grasp point above the floor when it rests as built


def _shade(rgb: Rgb, factor: float) -> Rgba:
    return (min(rgb[0] * factor, 1.0), min(rgb[1] * factor, 1.0), min(rgb[2] * factor, 1.0), 1.0)


def _rgba(rgb: Rgb) -> Rgba:
    return (rgb[0], rgb[1], rgb[2], 1.0)


def _single(name: str, parts: list[Part], mass: float) -> str:
    inertia = max(mass, 0.1) * 0.01
    return robot_urdf(name, [Link("body", parts, mass=mass, inertia=inertia)])


def _pipe(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    length = rng.uniform(0.5, 0.8) * s
    radius = rng.uniform(0.03, 0.05) * s
    along_x = (0.0, math.pi / 2, 0.0)
    parts = [Part(Cylinder(radius, length), rpy=along_x, rgba=_rgba(rgb))]
    # a flange or coupling at one or both ends, sometimes
    for end in (-1, 1):
        if rng.random() < 0.5:
            parts.append(
                Part(
                    Cylinder(radius * 1.3, 0.03 * s),
                    xyz=(end * (length / 2 - 0.015 * s), 0, 0),
                    rpy=along_x,
                    rgba=_shade(rgb, 0.75),
                )
            )
    d = 2 * radius * 1.3
    return Shape(_single("pipe", parts, 1.5), (length, d, d), 1.5, 2 * radius, d / 2)


def _valve(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    wheel_r = rng.uniform(0.12, 0.17) * s
    body_len = rng.uniform(0.26, 0.36) * s
    body_r = rng.uniform(0.05, 0.07) * s
    height = rng.uniform(0.38, 0.52) * s
    metal = (0.45, 0.46, 0.48)
    half_h = height / 2
    parts = [
        # the valve body: a short pipe run with flanges, lying along x
        Part(
            Cylinder(body_r, body_len),
            xyz=(0, 0, -half_h + body_r * 1.4),
            rpy=(0, math.pi / 2, 0),
            rgba=_rgba(metal),
        ),
        Part(
            Box((body_r * 2.2, body_r * 2.2, body_r * 1.2)),
            xyz=(0, 0, -half_h + body_r * 0.6),
            rgba=_shade(metal, 0.8),
        ),
    ]
    for end in (-1, 1):
        parts.append(
            Part(
                Cylinder(body_r * 1.5, 0.025 * s),
                xyz=(end * body_len / 2, 0, -half_h + body_r * 1.4),
                rpy=(0, math.pi / 2, 0),
                rgba=_shade(metal, 0.7),
            )
        )
    bonnet_base = -half_h + body_r * 2.4
    wheel_z = half_h - 0.02 * s
    parts.append(
        Part(
            Cylinder(body_r * 0.8, wheel_z - bonnet_base),
            xyz=(0, 0, (wheel_z + bonnet_base) / 2),
            rgba=_shade(metal, 1.1),
        )
    )
    # the hand wheel: rim of short bars, spokes, hub
    n_rim = 12
    seg = 2 * wheel_r * math.tan(math.pi / n_rim) * 1.05
    for i in range(n_rim):
        a = 2 * math.pi * i / n_rim
        parts.append(
            Part(
                Box((0.028 * s, seg, 0.028 * s)),
                xyz=(wheel_r * math.cos(a), wheel_r * math.sin(a), wheel_z),
                rpy=(0, 0, a),
                rgba=_rgba(rgb),
            )
        )
    n_spokes = int(rng.integers(3, 6))
    for i in range(n_spokes):
        a = math.pi * i / n_spokes
        parts.append(
            Part(
                Box((2 * wheel_r, 0.018 * s, 0.015 * s)),
                xyz=(0, 0, wheel_z),
                rpy=(0, 0, a),
                rgba=_rgba(rgb),
                collide=False,
            )
        )
    parts.append(Part(Cylinder(0.03 * s, 0.04 * s), xyz=(0, 0, wheel_z), rgba=_shade(rgb, 0.7)))
    width = max(2 * wheel_r + 0.03 * s, body_len + 0.05 * s)
    size = (width, max(2 * wheel_r + 0.03 * s, body_r * 3), height)
    return Shape(_single("valve", parts, 0.0), size, 0.0, 0.04 * s, height - 0.02 * s)


def _debris(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    n = int(rng.integers(4, 8))
    parts = []
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    pieces = []
    for _ in range(n):
        ext = rng.uniform([0.07, 0.05, 0.03], [0.2, 0.15, 0.1]) * s
        off = rng.uniform(-0.14, 0.14, 2) * s
        yaw = rng.uniform(-math.pi, math.pi)
        tilt = rng.uniform(-0.35, 0.35, 2)
        pieces.append((ext, off, yaw, tilt))
        # conservative bounds: the piece's bounding sphere in xy, its extent in z
        r = 0.5 * float(np.hypot(ext[0], ext[1]))
        lo = np.minimum(lo, [off[0] - r, off[1] - r, 0.0])
        hi = np.maximum(hi, [off[0] + r, off[1] + r, float(ext.max()) * 0.8])
    centre = (lo + hi) / 2
    for i, (ext, off, yaw, tilt) in enumerate(pieces):
        z = float(ext[2]) / 2 + 0.2 * float(ext.max()) * float(np.abs(tilt).max())
        shade = 0.8 + 0.4 * ((i * 0.37) % 1.0)
        parts.append(
            Part(
                Box((float(ext[0]), float(ext[1]), float(ext[2]))),
                xyz=(float(off[0] - centre[0]), float(off[1] - centre[1]), z - float(centre[2])),
                rpy=(float(tilt[0]), float(tilt[1]), float(yaw)),
                rgba=_shade(rgb, shade),
            )
        )
    size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(hi[2] - lo[2]))
    return Shape(_single("debris", parts, 3.0), size, 3.0, 0.08 * s, size[2] / 2)


def _pencil(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    # Oversized on purpose (a marker-sized pencil): at 3.3 m a real one is a few pixels.
    length = rng.uniform(0.24, 0.30) * s
    radius = rng.uniform(0.018, 0.023) * s
    tip = 0.035 * s
    eraser = 0.025 * s
    body = length - tip - eraser
    # built along z (standing); a lying pencil is rotated about y
    rot = (0.0, 0.0, 0.0) if upright else (0.0, math.pi / 2, 0.0)

    def at(z: float) -> tuple[float, float, float]:
        return (0.0, 0.0, z) if upright else (z, 0.0, 0.0)

    parts = [
        Part(
            Cylinder(radius, body),
            xyz=at(-length / 2 + eraser + body / 2),
            rpy=rot,
            rgba=_rgba(rgb),
        ),
        Part(
            Cylinder(radius * 0.95, eraser * 0.4),
            xyz=at(-length / 2 + eraser * 0.8),
            rpy=rot,
            rgba=(0.75, 0.75, 0.72, 1),
        ),
        Part(
            Cylinder(radius * 0.95, eraser * 0.6),
            xyz=at(-length / 2 + eraser * 0.3),
            rpy=rot,
            rgba=(0.95, 0.55, 0.6, 1),
        ),
        Part(
            Cylinder(radius * 0.7, tip * 0.6),
            xyz=at(length / 2 - tip * 0.7),
            rpy=rot,
            rgba=(0.93, 0.8, 0.6, 1),
        ),
        Part(
            Cylinder(radius * 0.35, tip * 0.4),
            xyz=at(length / 2 - tip * 0.2),
            rpy=rot,
            rgba=(0.15, 0.15, 0.15, 1),
        ),
    ]
    d = 2 * radius
    if upright:
        # eraser end down, so the writing tip points up and the pencil stands on its flat end
        parts = [
            Part(pt.geometry, xyz=(pt.xyz[0], pt.xyz[1], -pt.xyz[2]), rpy=pt.rpy, rgba=pt.rgba)
            for pt in parts
        ]
        # held just below its top, so the tip stays clear of the palm
        return Shape(_single("pencil", parts, 0.2), (d, d, length), 0.2, d, length - 0.075)
    return Shape(_single("pencil", parts, 0.2), (length, d, d), 0.2, d, radius)


def _crate(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    lx, ly, lz = rng.uniform([0.3, 0.25, 0.2], [0.45, 0.4, 0.32]) * s
    parts = [Part(Box((lx, ly, lz)), rgba=_rgba(rgb))]
    dark = _shade(rgb, 0.6)
    t = 0.02 * s
    # slats on top and the vertical edges: what makes a crate look like one from above
    n_slats = int(rng.integers(2, 5))
    for i in range(n_slats):
        y = -ly / 2 + ly * (i + 1) / (n_slats + 1)
        parts.append(
            Part(Box((lx, t, 0.004)), xyz=(0, y, lz / 2 + 0.002), rgba=dark, collide=False)
        )
    for sx in (-1, 1):
        parts.append(
            Part(
                Box((t, ly, 0.006)),
                xyz=(sx * (lx / 2 - t / 2), 0, lz / 2 + 0.003),
                rgba=dark,
                collide=False,
            )
        )
        for sy in (-1, 1):
            parts.append(
                Part(
                    Box((t, t, lz)),
                    xyz=(sx * (lx / 2 - t / 2 + 0.003), sy * (ly / 2 - t / 2 + 0.003), 0),
                    rgba=dark,
                    collide=False,
                )
            )
    return Shape(_single("crate", parts, 4.0), (lx, ly, lz), 4.0, 0.1, lz / 2)


def _spray_can(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    r = rng.uniform(0.04, 0.05) * s
    h = rng.uniform(0.18, 0.24) * s
    cap_h = 0.045 * s
    body_h = h - cap_h
    cap_rgb = _rgba((0.9, 0.9, 0.92)) if rng.random() < 0.5 else _shade(rgb, 0.6)
    parts = [
        Part(Cylinder(r, body_h), xyz=(0, 0, -h / 2 + body_h / 2), rgba=_rgba(rgb)),
        Part(
            Cylinder(r * 0.98, 0.02 * s),
            xyz=(0, 0, -h / 2 + body_h * 0.6),
            rgba=(0.95, 0.95, 0.95, 1),
            collide=False,
        ),
        Part(Cylinder(r * 0.85, cap_h), xyz=(0, 0, h / 2 - cap_h / 2), rgba=cap_rgb),
        Part(
            Box((0.018 * s, 0.012 * s, 0.012 * s)),
            xyz=(r * 0.5, 0, h / 2 + 0.004),
            rgba=(0.1, 0.1, 0.1, 1),
            collide=False,
        ),
    ]
    return Shape(_single("spray_can", parts, 0.4), (2 * r, 2 * r, h), 0.4, 2 * r, h * 0.75)


def _wrench(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    length = rng.uniform(0.25, 0.35) * s
    w = rng.uniform(0.028, 0.036) * s
    t = 0.018 * s
    head = 2.4 * w
    steel = (0.72, 0.73, 0.76)
    handle_rgb = _rgba(rgb)
    parts = [Part(Box((length - 2 * head, w, t)), rgba=handle_rgb)]
    x_open = length / 2 - head / 2
    # open end: a jaw with two prongs
    parts.append(
        Part(Box((head * 0.35, head, t)), xyz=(x_open - head * 0.3, 0, 0), rgba=_rgba(steel))
    )
    for sy in (-1, 1):
        parts.append(
            Part(
                Box((head * 0.7, head * 0.28, t)),
                xyz=(x_open + head * 0.2, sy * head * 0.36, 0),
                rgba=_rgba(steel),
            )
        )
    # ring end: a polygon of short bars
    x_ring = -length / 2 + head / 2
    for i in range(8):
        a = 2 * math.pi * i / 8
        parts.append(
            Part(
                Box((head * 0.22, head * 0.45, t)),
                xyz=(x_ring + head * 0.38 * math.cos(a), head * 0.38 * math.sin(a), 0),
                rpy=(0, 0, a),
                rgba=_rgba(steel),
            )
        )
    return Shape(_single("wrench", parts, 0.5), (length, head, t), 0.5, t, t / 2)


def _bucket(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    r = rng.uniform(0.12, 0.16) * s
    h = rng.uniform(0.22, 0.3) * s
    parts = [
        Part(Cylinder(r * 0.92, h), rgba=_rgba(rgb)),
        Part(Cylinder(r, 0.02 * s), xyz=(0, 0, h / 2 - 0.01 * s), rgba=_shade(rgb, 1.15)),
        # the dark inside seen from above
        Part(
            Cylinder(r * 0.82, 0.004),
            xyz=(0, 0, h / 2 + 0.001),
            rgba=_shade(rgb, 0.35),
            collide=False,
        ),
        Part(
            Box((0.01 * s, 2 * r, 0.01 * s)),
            xyz=(0, 0, h / 2 + 0.008),
            rgba=(0.2, 0.2, 0.2, 1),
            collide=False,
        ),
    ]
    return Shape(_single("bucket", parts, 1.0), (2 * r, 2 * r, h + 0.013 * s), 1.0, 0.02, h * 0.9)


def _cone(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    h = rng.uniform(0.35, 0.45) * s
    base = rng.uniform(0.3, 0.36) * s
    plate = 0.025 * s
    r0, r1 = 0.12 * s, 0.03 * s
    n = 6
    seg_h = (h - plate) / n
    band = int(rng.integers(2, 4))
    parts = [
        Part(Box((base, base, plate)), xyz=(0, 0, -h / 2 + plate / 2), rgba=(0.12, 0.12, 0.12, 1))
    ]
    for i in range(n):
        r = r0 + (r1 - r0) * (i + 0.5) / n
        colour = (0.95, 0.95, 0.95, 1.0) if i == band else _rgba(rgb)
        parts.append(
            Part(Cylinder(r, seg_h), xyz=(0, 0, -h / 2 + plate + seg_h * (i + 0.5)), rgba=colour)
        )
    return Shape(_single("cone", parts, 1.0), (base, base, h), 1.0, 0.06, h * 0.8)


# holder geometry shared with the peg-in-hole judge
HOLDER_INNER_RADIUS = 0.045


def _holder(rng: np.random.Generator, s: float, rgb: Rgb, upright: bool) -> Shape:
    outer = 0.075 * s
    inner = HOLDER_INNER_RADIUS * s
    h = rng.uniform(0.09, 0.12) * s
    wall = outer - inner
    base_t = 0.015 * s
    n = 14
    seg = 2 * (inner + wall / 2) * math.tan(math.pi / n) * 1.08
    parts = [Part(Cylinder(outer, base_t), xyz=(0, 0, -h / 2 + base_t / 2), rgba=_shade(rgb, 0.8))]
    for i in range(n):
        a = 2 * math.pi * i / n
        rr = inner + wall / 2
        parts.append(
            Part(
                Box((wall, seg, h - base_t)),
                xyz=(rr * math.cos(a), rr * math.sin(a), base_t / 2),
                rpy=(0, 0, a),
                rgba=_rgba(rgb),
            )
        )
    parts.append(
        Part(
            Cylinder(inner * 0.98, 0.003),
            xyz=(0, 0, -h / 2 + base_t + 0.002),
            rgba=(0.05, 0.05, 0.05, 1),
            collide=False,
        )
    )
    return Shape(_single("holder", parts, 0.0), (2 * outer, 2 * outer, h), 0.0, 2 * outer, h / 2)


BUILDERS: dict[str, Callable[[np.random.Generator, float, Rgb, bool], Shape]] = {
    "pipe": _pipe,
    "valve": _valve,
    "debris": _debris,
    "pencil": _pencil,
    "crate": _crate,
    "spray_can": _spray_can,
    "wrench": _wrench,
    "bucket": _bucket,
    "cone": _cone,
    "holder": _holder,
}
assert set(BUILDERS) == set(LEARNED_CLASSES)


def build_learned(cls: str, shape_seed: int, scale: float, colour: Rgb, upright: bool) -> Shape:
    rng = np.random.default_rng(shape_seed)
    return BUILDERS[cls](rng, scale, colour, upright)


def unlearned_source(cls: str, shape_seed: int) -> tuple[str, float]:
    """pybullet_data file and global scaling of an unlearned object."""
    pattern, (lo, hi) = UNLEARNED_CLASSES[cls]
    rng = np.random.default_rng(shape_seed)
    scale = float(rng.uniform(lo, hi))
    if "{" in pattern:
        k = int(rng.integers(N_RANDOM_URDFS))
        return pattern.format(k, k), scale
    return pattern, scale
