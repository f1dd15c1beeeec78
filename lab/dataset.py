"""The data step of `team train`: labelled renders from the same site code.

Each scene is a fresh random site (objects of every class, learned and
unlearned, random poses, colours, sizes; the working robot anywhere, its arm
anywhere, sometimes carrying an object; sometimes objects crowding the robot
or each other; the local robot sometimes in view; random light and floor)
rendered by the wide-view camera, and optionally by the local robot's camera
looking at part of the site. The labels come from the renderer's
segmentation, which the monitors never see at run time.

Instance ids are segmentation values: `seg == instance_id` is the instance's
mask; -1 is the floor and whatever is beyond it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from agents.worker_sim import robots as rb
from agents.worker_sim.camera import SITE_HALF_X, SITE_HALF_Y, CameraModel, Lighting
from agents.worker_sim.catalog import LEARNED_CLASSES, UNLEARNED_CLASSES, is_learned, sample_colour
from agents.worker_sim.layout import Layout, PlacedObject
from agents.worker_sim.site import LOCAL, WIDE, CameraConfig, Site, SiteConfig
from team.messages import Situation

Box = tuple[float, float, float, float]

# Rough footprint radius per class at scale 1 (the largest the class draws), for spacing.
_RADIUS = {
    "pipe": 0.42,
    "valve": 0.2,
    "debris": 0.27,
    "pencil": 0.16,
    "crate": 0.3,
    "spray_can": 0.06,
    "wrench": 0.19,
    "bucket": 0.17,
    "cone": 0.26,
    "holder": 0.08,
    "duck": 0.17,
    "teddy": 0.2,
    "soccer_ball": 0.15,
    "random_object": 0.2,
}
# What the gripper can carry in a dataset scene.
_CARRIABLE = (
    "pipe",
    "pencil",
    "spray_can",
    "wrench",
    "bucket",
    "duck",
    "soccer_ball",
    "random_object",
)
_FLOOR_RGB = (
    (150, 148, 142),
    (120, 120, 122),
    (170, 165, 150),
    (110, 105, 95),
    (140, 145, 150),
    (185, 182, 175),
)
_ROBOT_RADIUS = 0.45  # around the cart centre, arm stowed


@dataclass(frozen=True, slots=True)
class LabelledInstance:
    instance_id: int  # segmentation value
    cls: str
    learned: bool
    box: Box  # x0, y0, x1, y1 pixels (x1, y1 exclusive)
    visible_px: int
    position: tuple[float, float, float]  # world, box centre
    size: tuple[float, float, float]
    carried: bool = False


@dataclass(frozen=True, slots=True)
class LabelledScene:
    camera: str  # "wide" or "local"
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 m, 0 = no return
    K: np.ndarray  # (3, 3)
    world_T_camera: np.ndarray  # (4, 4) OpenCV optical
    seg: np.ndarray  # (H, W) int32 instance mask, -1 floor/background
    instances: list[LabelledInstance]  # objects in view (visible_px > 0)
    robot_box: Box | None  # the working robot (cart, arm, gripper; not what it carries)
    robot_instance_ids: list[int]  # seg values of the working robot
    carried_id: int | None  # seg value of the carried object, if any
    local_robot_instance_ids: list[int]  # seg values of the local monitoring robot
    local_robot_box: Box | None
    scene_index: int = 0


def _free(xy: np.ndarray, r: float, taken: Sequence[tuple[np.ndarray, float]], gap: float) -> bool:
    return all(float(np.linalg.norm(xy - q)) >= r + rq + gap for q, rq in taken)


def _sample_xy(rng: np.random.Generator, r: float, margin: float = 0.0) -> np.ndarray:
    hx, hy = SITE_HALF_X - 0.1 - margin, SITE_HALF_Y - 0.1 - margin
    return np.array([rng.uniform(-hx, hx), rng.uniform(-hy, hy)])


def random_arm(rng: np.random.Generator) -> tuple[float, ...]:
    """An arm pose an operator would use: stowed, reaching down, carrying, or any safe one."""
    kind = rng.choice(["stow", "reach", "carry", "free"], p=[0.25, 0.3, 0.25, 0.2])
    roll = float(rng.uniform(-0.6, 0.6))
    if kind == "stow":
        q = rb.arm_inverse(rb.STOW_POINT, roll)
    elif kind == "carry":
        x, y, z = rb.CARRY_POINT
        q = rb.arm_inverse(
            (x + rng.uniform(-0.08, 0.08), rng.uniform(-0.1, 0.1), z + rng.uniform(-0.08, 0.1)),
            roll,
        )
    elif kind == "reach":
        a = rng.uniform(-0.8, 0.8)
        r = rng.uniform(0.35, 0.58)
        q = rb.arm_inverse(
            (rb.TURRET_X + r * math.cos(a), r * math.sin(a), rng.uniform(0.04, 0.3)), roll
        )
    else:
        for _ in range(20):
            cand = tuple(float(v) for v in rng.uniform(rb.ARM_LOWER, rb.ARM_UPPER))
            cand = (cand[0] * 0.5, *cand[1:])
            if rb.arm_forward(cand)[2] > 0.1:
                return cand
        q = None
    if q is None:
        q = rb.arm_inverse(rb.STOW_POINT, roll)
    assert q is not None
    return q


def random_layout(
    rng: np.random.Generator, *, include_unlearned: bool = True, index: int = 0
) -> Layout:
    """A random site: 4-14 objects, robots anywhere, nothing interpenetrating."""
    taken: list[tuple[np.ndarray, float]] = []
    robot_xy = _sample_xy(rng, _ROBOT_RADIUS, 0.1)
    robot_pose = (float(robot_xy[0]), float(robot_xy[1]), float(rng.uniform(-math.pi, math.pi)))
    taken.append((robot_xy, _ROBOT_RADIUS))
    local_present = bool(rng.random() < 0.6)
    local_pose = (2.5, 2.5, 0.0)  # out of the way when absent
    if local_present:
        for _ in range(50):
            xy = _sample_xy(rng, 0.2)
            if _free(xy, 0.22, taken, 0.05):
                local_pose = (float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi)))
                taken.append((xy, 0.22))
                break
    objects: list[PlacedObject] = []
    n = int(rng.integers(4, 15))
    crowd = rng.random() < 0.4  # pack objects near the robot: the detector must separate them
    for k in range(n):
        if include_unlearned and rng.random() < 0.22:
            cls = str(rng.choice(list(UNLEARNED_CLASSES)))
        else:
            cls = str(rng.choice(LEARNED_CLASSES))
        scale = float(rng.uniform(0.85, 1.15))
        r = _RADIUS[cls] * scale
        for _ in range(60):
            if crowd and rng.random() < 0.5:
                a = rng.uniform(-math.pi, math.pi)
                d = _ROBOT_RADIUS + r + rng.uniform(0.02, 0.25)
                xy = robot_xy + d * np.array([math.cos(a), math.sin(a)])
                if np.any(np.abs(xy) > [SITE_HALF_X - 0.1, SITE_HALF_Y - 0.1]):
                    continue
            else:
                xy = _sample_xy(rng, r)
            if _free(xy, r, taken, 0.02):
                taken.append((xy, r))
                objects.append(
                    PlacedObject(
                        name=f"{cls}_{k}",
                        cls=cls,
                        position=(float(xy[0]), float(xy[1])),
                        yaw=float(rng.uniform(-math.pi, math.pi)),
                        colour=sample_colour(cls, rng),
                        scale=scale,
                        shape_seed=int(rng.integers(2**31)),
                        upright=cls == "pencil" and bool(rng.random() < 0.5),
                    )
                )
                break
    # an object to carry, spawned out of the way and moved into the gripper by the scene
    if rng.random() < 0.35:
        pool = [c for c in _CARRIABLE if include_unlearned or is_learned(c)]
        cls = str(rng.choice(pool))
        objects.append(
            PlacedObject(
                name="carried",
                cls=cls,
                position=(3.0, 3.0),
                yaw=0.0,
                colour=sample_colour(cls, rng),
                scale=float(rng.uniform(0.85, 1.05)),
                shape_seed=int(rng.integers(2**31)),
                upright=cls == "pencil" and bool(rng.random() < 0.5),
            )
        )
    return Layout(
        scenario="dataset",
        situation=Situation.TRANSPORTATION,
        seed=index,
        objects=tuple(objects),
        robot_start=robot_pose,
        local_start=local_pose,
        floor_seed=int(rng.integers(16)),  # a few floors, cached by the renderer
        floor_rgb=_FLOOR_RGB[int(rng.integers(len(_FLOOR_RGB)))],
        local_robot=local_present,
    )


def random_lighting(rng: np.random.Generator) -> Lighting:
    d = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(0.8, 2.0)))
    return Lighting(
        direction=d,
        ambient=float(rng.uniform(0.45, 0.75)),
        diffuse=float(rng.uniform(0.3, 0.6)),
        specular=float(rng.uniform(0.0, 0.1)),
    )


def _look_at_pose(
    rng: np.random.Generator, obstacles: Sequence[tuple[float, float]], target: np.ndarray
) -> tuple[float, float, float]:
    """A local-robot pose 1-2.5 m from a point, facing it, clear of the other bodies."""
    pose = (float(target[0]) - 1.5, float(target[1]), 0.0)
    for _ in range(30):
        a = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(1.0, 2.5)
        x, y = target[0] - d * math.cos(a), target[1] - d * math.sin(a)
        pose = (float(x), float(y), float(a + rng.uniform(-0.25, 0.25)))
        if all(math.hypot(x - ox, y - oy) > 0.45 for ox, oy in obstacles):
            break
    return pose


def _scene(
    site: Site, camera: str, lighting: Lighting, carried_uid: int | None, index: int
) -> LabelledScene:
    image = site.render(camera, lighting)
    truth = site.truth()
    instances = []
    for obj, tobj in zip(site.objects, truth.objects, strict=True):
        px = tobj.visible_px.get(camera, 0)
        if px <= 0:
            continue
        instances.append(
            LabelledInstance(
                instance_id=obj.uid,
                cls=obj.cls,
                learned=tobj.learned,
                box=tobj.boxes[camera],
                visible_px=px,
                position=tobj.position,
                size=tobj.size,
                carried=obj.uid == carried_uid,
            )
        )
    return LabelledScene(
        camera=camera,
        rgb=image.rgb,
        depth=image.depth,
        K=image.K,
        world_T_camera=image.world_T_camera,
        seg=image.seg,
        instances=instances,
        robot_box=truth.robot_boxes.get(camera),
        robot_instance_ids=[site.robot_uid],
        carried_id=carried_uid,
        local_robot_instance_ids=[site.local_uid] if site.local_uid >= 0 else [],
        local_robot_box=truth.local_boxes.get(camera),
        scene_index=index,
    )


def render_dataset(
    n_scenes: int,
    seed: int,
    *,
    width: int = 320,
    height: int = 240,
    include_unlearned: bool = True,
    cameras: Sequence[str] = (WIDE,),
    depth_noise: float = 1.0,
    robot_free_every: int = 0,
) -> Iterator[LabelledScene]:
    """`n_scenes` random sites, each rendered by every camera in `cameras` (one scene each).

    robot_free_every: every n-th site (0: none) is rendered with the working robot driven
    off the site, so that a detector is also scored where there is no robot to find."""
    rng = np.random.default_rng(seed)
    model = CameraModel(width=width, height=height, depth_noise=depth_noise)
    config = SiteConfig(cameras={WIDE: CameraConfig(model), LOCAL: CameraConfig(model)})
    for index in range(n_scenes):
        layout = random_layout(rng, include_unlearned=include_unlearned, index=index)
        if LOCAL in cameras and not layout.local_robot:
            layout = replace(layout, local_robot=True)
        with Site(layout, config, noise_seed=int(rng.integers(2**31))) as site:
            site.set_worker(layout.robot_start, random_arm(rng), float(rng.uniform(0.0, 0.3)))
            carried_uid = None
            if layout.objects and layout.objects[-1].name == "carried":
                obj = site.objects[-1]
                arm = (
                    rb.arm_inverse(_carry_point(rng), float(rng.uniform(-0.5, 0.5)))
                    or rb.stow_pose()
                )
                site.set_worker(layout.robot_start, arm)
                site.place_in_gripper(obj.id)
                carried_uid = obj.uid
            if robot_free_every and index % robot_free_every == robot_free_every - 1:
                site.set_worker((50.0, 50.0, 0.0))  # off the site, its load with it
            # let stacked debris pieces and tipping shapes come to rest before the picture
            for _ in range(6):
                site.step()
            lighting = random_lighting(rng)
            for camera in cameras:
                if camera == LOCAL:
                    targets = [
                        o.placed.position for o in site.objects if o.placed.name != "carried"
                    ]
                    target = (
                        np.array(targets[int(rng.integers(len(targets)))])
                        if targets
                        else np.zeros(2)
                    )
                    if rng.random() < 0.4:
                        target = np.array(layout.robot_start[:2])
                    bodies = [(float(o[0]), float(o[1])) for o in targets]
                    bodies.append((layout.robot_start[0], layout.robot_start[1]))
                    site.set_local(_look_at_pose(rng, bodies, target))
                yield _scene(site, camera, lighting, carried_uid, index)


def _carry_point(rng: np.random.Generator) -> tuple[float, float, float]:
    x, y, z = rb.CARRY_POINT
    return (
        x + float(rng.uniform(-0.08, 0.05)),
        float(rng.uniform(-0.08, 0.08)),
        z + float(rng.uniform(-0.05, 0.12)),
    )
