"""Viewpoint selection of DESIGN §7: candidates around the merged ROI, scored by composition.

Candidates sit on rings around the ROI centroid (radii within the camera's useful range, many
bearings), each facing the centroid. Candidates inside the safety distance of an object or the
working robot, outside the site, or on floor the scene keeps clear (`KeepClear`: another
monitor's line of sight or way), are discarded. The rest are scored on the scene as it will
be when the base gets there (members and the robot moved on at their velocities for the
travel time, capped), with the camera facing the ROI's centroid then:

- visibility: every member's box (centre, top, eight corners) projected inside the image with
  a margin, all of it within the depth range, and nearly all its lines of sight not blocked
  by another object or the working robot — the test `team eval viewpoint` judges by (hardly
  any outline on the image border or bordering a nearer body), made from what the local view
  knows. Obstacles are vertical cylinders over their footprints (2.5-D: a line of sight
  passes over a low box); an obstacle whose footprint contains the member's centre does not
  block it (a carried object inside the robot's footprint is not hidden by the robot's own
  disc), but one that merely touches it does (a robot pushing a crate hides its near side);
- framing: the ROI's angular extent as a share of the horizontal field of view;
- centring: how far the ROI centroid projects from the image centre;
- side: the viewing direction perpendicular to the line from the robot to the ROI (a side
  view of the robot–target interaction);
- travel: how far the base has to go;
- anticipation: the visibility, judged the same way, of the objects that may join the ROI
  soon (near the working robot's way ahead, `objects_ahead`), so that the base need not
  move when they do.

`ViewpointSelector` keeps the current target and switches only when the best candidate beats
it by a margin (no jitter). A target is a place relative to the ROI (ring, bearing), so while
the ROI moves the target moves with it without counting as a switch; when a member joins or
leaves (the centroid jumps), the target stays where it is in the world instead.

Pure numpy, vectorised over candidates × members × sight lines × obstacles; no bus, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Final

import numpy as np
from numpy.typing import NDArray

from agents.local_view.safety import SafetyParams
from team.messages import Pose2, Vec2, Vec3, ViewCandidate

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: The score's parts, in the order they are reported.
COMPONENTS = ("visibility", "framing", "centring", "side", "travel", "anticipation")


@dataclass(frozen=True, slots=True)
class SceneObject:
    id: int
    position: Vec3  # centre, world, m
    size: Vec3  # extent along x, y, z, m
    velocity: Vec2 = (0.0, 0.0)  # floor, world, m/s

    @property
    def footprint_radius(self) -> float:
        # The circumscribed circle: conservative for both clearance and occlusion.
        return 0.5 * math.hypot(self.size[0], self.size[1])


@dataclass(frozen=True, slots=True)
class WorkingRobot:
    position: Vec2  # floor, world
    velocity: Vec2 = (0.0, 0.0)  # world, m/s
    # Circle kept clear of (m): the cart and the reach of its arm, whatever its heading.
    radius: float = 0.35
    height: float = 0.9  # top of the cylinder that hides things behind it, m
    # Circle that hides things behind it (m); None: `radius`. The arm hides little, so the
    # body alone is a better occluder than the whole reach.
    body_radius: float | None = None


@dataclass(frozen=True, slots=True)
class KeepClear:
    """A strip of floor a candidate's base centre must stay `width` (m) away from: the
    segment from `start` to `end` (a disc when they coincide). Another monitor's line of
    sight to what it shows, or its way to its target: standing there would hide the ROI
    from it or block it, though nothing physical stands there now."""

    start: Vec2
    end: Vec2
    width: float


@dataclass(frozen=True, slots=True)
class Scene:
    members: Sequence[SceneObject]  # the merged ROI
    others: Sequence[SceneObject] = ()  # every other object the monitors know of
    robot: WorkingRobot | None = None
    # Those of `others` that may join the ROI soon (`objects_ahead`): a view that has them
    # in frame too need not move when they do.
    watch: Sequence[SceneObject] = ()
    # Floor no candidate may stand on, though it hides nothing and blocks nothing.
    keep_clear: Sequence[KeepClear] = ()


@dataclass(frozen=True, slots=True)
class CameraModel:
    """The local robot's camera as far as composition needs it.

    The defaults are the simulated robot's mast camera (320 x 240, 58° across, 0.88 m up,
    tilted 20° down); the agent refreshes them from each frame's K and camera pose.
    """

    hfov: float = math.radians(58.0)  # horizontal field of view, rad
    vfov: float = 2.0 * math.atan(math.tan(math.radians(29.0)) * 240.0 / 320.0)  # rad
    height: float = 0.88  # optical centre above the floor, m
    pitch: float = math.radians(20.0)  # downward tilt of the optical axis, rad
    forward: float = 0.05  # optical centre ahead of the base centre, m
    depth_range: tuple[float, float] = (0.5, 3.5)  # m; outside it the depth has no return

    @staticmethod
    def mount_from_pose(world_T_camera: FloatArray, base_pose: Pose2) -> tuple[float, float, float]:
        """(height, pitch down, forward offset) of a camera pose on a base at `base_pose`."""
        forward_axis = world_T_camera[:3, 2]
        pitch = -math.asin(max(-1.0, min(1.0, float(forward_axis[2]))))
        offset = world_T_camera[:2, 3] - np.array(base_pose[:2])
        ahead = float(offset[0] * math.cos(base_pose[2]) + offset[1] * math.sin(base_pose[2]))
        return float(world_T_camera[2, 3]), pitch, ahead

    @staticmethod
    def fov_from_intrinsics(K: FloatArray, width: int, height: int) -> tuple[float, float]:
        """(hfov, vfov) of a pinhole with intrinsics K and that image size."""
        return (
            2.0 * math.atan(0.5 * width / float(K[0, 0])),
            2.0 * math.atan(0.5 * height / float(K[1, 1])),
        )


@dataclass(frozen=True, slots=True)
class ViewpointParams:
    # m from the ROI centroid; the mast camera (0.88 m, 20° down) centres the floor best
    # at 1.5–2.5 m, and the depth range ends at 3.5 m.
    radii: tuple[float, ...] = (1.5, 2.0, 2.5)
    bearings: int = 24  # candidates per ring
    # Fraction of each half field of view kept free at the image edges: checked against
    # renders of true scenes, a wider margin rejects many views that do see the whole ROI
    # and keeps about as many that do not (docs/tuning.md).
    fov_margin: float = 0.1
    # Share of a member's sight lines (to its box's centre, top and corners) that may be
    # blocked and it still counts as seen.
    occlusion_tolerance: float = 0.15
    # Candidates are judged on the scene as it will be when the base arrives there (at
    # cruise_speed, m/s), at most predict_s ahead (s; 0: the scene as it is now).
    predict_s: float = 0.0
    cruise_speed: float = 0.4
    # Visibility is judged on the way there at cruise_speed (at transit_samples points along
    # the line) for the travel time, then at the view for view_hold_s (s): the ROI changes
    # every few seconds, so a view is worth what it shows until then. 0: the view alone.
    view_hold_s: float = 4.0
    transit_samples: int = 2
    # Candidates within the safety distance (SafetyParams) of an object, or of where the
    # working robot will be this far ahead (s) at its velocity, are discarded: the base
    # leaves the robot's path by a planned move, not by the safety filter's push.
    robot_lookahead_s: float = 1.0
    # The floor the local robot may use (x_min, y_min, x_max, y_max), m; the whole base must
    # stay inside. The wide view's site is 2.6 m x 3.0 m about the origin; the local robot
    # may stand around it.
    site: tuple[float, float, float, float] = (-2.5, -2.7, 2.5, 2.7)
    # The ROI's ideal share of the horizontal field of view: less than half leaves room at
    # the edges for what the ROI's boxes do not tell (members joining, moving, small).
    framing_share: float = 0.35
    travel_scale_m: float = 1.5  # travel score exp(-d / scale)
    # Visibility first (it is what the view is for); travel next, since the ROI is badly
    # seen while the base is on its way (tuned on the scenarios, see evaluation.py).
    weights: dict[str, float] = field(
        default_factory=lambda: {
            "visibility": 0.45,
            "framing": 0.10,
            "centring": 0.15,
            "side": 0.10,
            "travel": 0.20,
            # What may join the ROI next (Scene.watch) in frame too: none watched, none counts.
            "anticipation": 0.15,
        }
    )
    hysteresis: float = 0.08  # the best must beat the current target by this to win
    # After a switch, keep the new target at least this long (s) unless it becomes unsafe:
    # an ROI whose members flicker must not send the base back and forth across the site.
    min_dwell_s: float = 1.5
    top_k: int = 5  # candidates reported with the choice

    def __post_init__(self) -> None:
        if not self.radii or any(not (math.isfinite(r) and r > 0) for r in self.radii):
            raise ValueError(f"radii must be positive, got {self.radii!r}")
        if self.bearings < 1:
            raise ValueError("bearings must be >= 1")
        if not (math.isfinite(self.robot_lookahead_s) and 0.0 <= self.robot_lookahead_s <= 10.0):
            raise ValueError(
                f"robot_lookahead_s must be within [0, 10] s, got {self.robot_lookahead_s!r}"
            )
        if not (math.isfinite(self.view_hold_s) and 0.0 <= self.view_hold_s <= 60.0):
            raise ValueError(f"view_hold_s must be within [0, 60] s, got {self.view_hold_s!r}")
        if not 1 <= self.transit_samples <= 16:
            raise ValueError(f"transit_samples must be 1..16, got {self.transit_samples!r}")
        if not 0.0 <= self.fov_margin < 1.0:
            raise ValueError("fov_margin must lie in [0, 1)")
        if set(self.weights) != set(COMPONENTS) or any(w < 0 for w in self.weights.values()):
            raise ValueError(f"weights must give each of {COMPONENTS} a weight >= 0")
        x0, y0, x1, y1 = self.site
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"site {self.site!r} must be (x_min, y_min, x_max, y_max)")


@dataclass(frozen=True, slots=True)
class Scores:
    """Scores of K poses: the total, each component, validity and clearance."""

    poses: FloatArray  # (K, 3) x, y, yaw of the base
    total: FloatArray  # (K,); −inf where invalid
    components: dict[str, FloatArray]  # name -> (K,)
    all_visible: BoolArray  # (K,)
    clearance: FloatArray  # (K,) m between footprints, the nearest obstacle
    valid: BoolArray  # (K,)

    def breakdown(self, k: int) -> dict[str, float]:
        out = {name: round(float(self.components[name][k]), 4) for name in COMPONENTS}
        out["all_visible"] = float(self.all_visible[k])
        out["clearance_m"] = round(float(self.clearance[k]), 4)
        return out


def objects_ahead(
    objects: Sequence[SceneObject], robot: WorkingRobot, horizon_s: float, gap_m: float
) -> list[SceneObject]:
    """The objects whose footprint comes within gap_m of the robot's body along its way over
    the next horizon_s at its present velocity: what the ROI (which looks about 2 s ahead)
    may take in next. A straight-line guess, so it only adds to what is watched."""
    start = np.asarray(robot.position, dtype=np.float64)
    way = horizon_s * np.asarray(robot.velocity, dtype=np.float64)
    reach = (robot.body_radius if robot.body_radius is not None else robot.radius) + gap_m
    length2 = float(way @ way)
    ahead = []
    for o in objects:
        rel = np.asarray(o.position[:2], dtype=np.float64) - start
        along = min(max(float(rel @ way) / length2, 0.0), 1.0) if length2 > 1e-12 else 0.0
        if float(np.linalg.norm(rel - along * way)) <= reach + o.footprint_radius:
            ahead.append(o)
    return ahead


def roi_centroid(members: Sequence[SceneObject]) -> FloatArray:
    return np.mean(np.array([m.position for m in members], dtype=np.float64), axis=0)


def candidate_poses(
    centroid_xy: FloatArray, params: ViewpointParams
) -> tuple[FloatArray, list[tuple[int, int]]]:
    """(K, 3) base poses on the rings, each facing the centroid, and their (ring, bearing)."""
    n = params.bearings
    keys = [(i, b) for i in range(len(params.radii)) for b in range(n)]
    radius = np.array([params.radii[i] for i, _ in keys])
    bearing = np.array([2.0 * math.pi * b / n for _, b in keys])
    poses = np.stack(
        [
            centroid_xy[0] + radius * np.cos(bearing),
            centroid_xy[1] + radius * np.sin(bearing),
            np.arctan2(-np.sin(bearing), -np.cos(bearing)),  # facing back at the centre
        ],
        axis=1,
    )
    return poses, keys


def pose_at(centroid_xy: FloatArray, key: tuple[int, int], params: ViewpointParams) -> FloatArray:
    ring, b = key
    bearing = 2.0 * math.pi * b / params.bearings
    r = params.radii[ring]
    return np.array(
        [
            centroid_xy[0] + r * math.cos(bearing),
            centroid_xy[1] + r * math.sin(bearing),
            math.atan2(-math.sin(bearing), -math.cos(bearing)),
        ]
    )


def _obstacles(
    scene: Scene, *, sight: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray]:
    """Footprint centres (J, 2), radii, z ranges, and the member index of each (−1: not one).

    sight: the robot as an occluder (its body) rather than as something to keep clear of.
    """
    objs = [*scene.members, *scene.others]
    xy = [(o.position[0], o.position[1]) for o in objs]
    radius = [o.footprint_radius for o in objs]
    z_lo = [o.position[2] - 0.5 * o.size[2] for o in objs]
    z_hi = [o.position[2] + 0.5 * o.size[2] for o in objs]
    owner = list(range(len(scene.members))) + [-1] * len(scene.others)
    if scene.robot is not None:
        xy.append(scene.robot.position)
        robot = scene.robot
        body = robot.body_radius if sight and robot.body_radius is not None else robot.radius
        radius.append(body)
        z_lo.append(0.0)
        z_hi.append(scene.robot.height)
        owner.append(-1)
    return (
        np.array(xy, dtype=np.float64).reshape(-1, 2),
        np.array(radius, dtype=np.float64),
        np.array(z_lo, dtype=np.float64),
        np.array(z_hi, dtype=np.float64),
        np.array(owner, dtype=np.int64),
    )


def clearance_of(xy: FloatArray, scene: Scene, base_radius: float) -> FloatArray:
    """(K,) free distance between the base's footprint at each xy and the nearest obstacle's."""
    o_xy, o_r, _, _, _ = _obstacles(scene)
    points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(o_xy) == 0:
        return np.full(len(points), np.inf)
    gap = np.linalg.norm(points[:, None, :] - o_xy[None], axis=2) - o_r[None] - base_radius
    result: FloatArray = gap.min(axis=1)
    return result


def distance_to_segments(xy: FloatArray, strips: Sequence[KeepClear]) -> FloatArray:
    """(K, S) distance (m) from each point (K, 2) to each strip's segment."""
    points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if not strips:
        return np.zeros((len(points), 0))
    a = np.array([s.start for s in strips], dtype=np.float64)  # (S, 2)
    ab = np.array([s.end for s in strips], dtype=np.float64) - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    rel = points[:, None, :] - a[None]  # (K, S, 2)
    t = np.clip(np.sum(rel * ab[None], axis=2) / length2[None], 0.0, 1.0)
    result: FloatArray = np.linalg.norm(rel - t[..., None] * ab[None], axis=2)
    return result


def sight_blocked(
    cam: FloatArray,
    point: FloatArray,
    o_xy: FloatArray,
    o_r: FloatArray,
    z_lo: FloatArray,
    z_hi: FloatArray,
    anchor: FloatArray | None = None,
) -> BoolArray:
    """Whether each obstacle blocks each line of sight from `cam` to `point`.

    cam, point: (..., 3); obstacles (J,). Returns (..., J). A line of sight is blocked where
    its floor projection crosses the footprint circle at a height inside the cylinder's z
    range. An obstacle whose footprint contains `anchor` (..., 2 or 3; default the sighted
    point itself) is ignored: the member's centre, for the sight lines to its sides.
    """
    c2 = cam[..., None, :2]
    d = point[..., None, :2] - c2  # (..., 1, 2)
    f = c2 - o_xy  # (..., J, 2)
    a = np.maximum(np.sum(d * d, axis=-1), 1e-12)
    b = 2.0 * np.sum(f * d, axis=-1)
    c = np.sum(f * f, axis=-1) - o_r * o_r
    disc = b * b - 4.0 * a * c
    hit = disc > 0.0
    root = np.sqrt(np.where(hit, disc, 0.0))
    t0 = np.clip((-b - root) / (2.0 * a), 0.0, 1.0)
    t1 = np.clip((-b + root) / (2.0 * a), 0.0, 1.0)
    hit &= t1 > t0
    zc = cam[..., None, 2]
    zp = point[..., None, 2]
    za = zc + t0 * (zp - zc)
    zb = zc + t1 * (zp - zc)
    hit &= (np.maximum(za, zb) >= z_lo) & (np.minimum(za, zb) <= z_hi)
    held = point if anchor is None else anchor
    contains = np.sum((held[..., None, :2] - o_xy) ** 2, axis=-1) <= o_r * o_r
    result: BoolArray = hit & ~contains
    return result


#: Sample points of a member's box, in half sizes from its centre: the centre, the top's
#: centre, the eight corners.
BOX_SAMPLES: Final = np.array(
    [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    + [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)


def camera_axes(yaw: FloatArray, pitch: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """World directions (K, 3) of the optical axis, image right and image down (OpenCV) of a
    camera at each yaw, tilted `pitch` down."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    forward = np.stack([cy * cp, sy * cp, np.full_like(yaw, -sp)], axis=1)
    right = np.stack([sy, -cy, np.zeros_like(yaw)], axis=1)
    down = np.cross(forward, right)
    return forward, right, down


def _camera_centres(xy: FloatArray, yaw: FloatArray, camera: CameraModel) -> FloatArray:
    """(K, 3) optical centres of the camera on bases at `xy` (K, 2) facing `yaw` (K,)."""
    heading = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    height = np.full((len(xy), 1), camera.height)
    centres: FloatArray = np.concatenate([xy + camera.forward * heading, height], axis=1)
    return centres


def _visibility(member_frac: FloatArray, all_visible: BoolArray) -> FloatArray:
    """The visibility score (K,): half the mean share seen, half whether all are seen."""
    score: FloatArray = 0.5 * member_frac.mean(axis=1) + 0.5 * all_visible
    return score


def _sight(
    cam: FloatArray,
    yaw: FloatArray,
    centre: FloatArray,
    arrival: FloatArray,
    scene: Scene,
    camera: CameraModel,
    params: ViewpointParams,
) -> tuple[FloatArray, BoolArray]:
    """How well cameras at `cam` (K, 3) facing `yaw` (K,) see each member, its centre at
    `centre` (K, M, 3), the robot moved on for `arrival` (K,) s: the share of each member
    seen (K, M) and whether every member counts as visible (K,).

    Sample points of each member's box (its size along the world axes): the centre, the
    top's centre and the eight corners. The judge (evaluation.py) wants hardly any of a
    member's outline on the image border and hardly any bordering a nearer body: here every
    point must project inside the image with the margin, and the sight lines to nearly all
    of them must pass clear of the other objects and the robot."""
    members = list(scene.members)
    k = len(cam)
    half = 0.5 * np.array([m.size for m in members], dtype=np.float64)  # (M, 3)
    points = centre[:, :, None, :] + BOX_SAMPLES[None, None] * half[None, :, None, :]
    axis_f, axis_r, axis_d = camera_axes(yaw, camera.pitch)  # (K, 3) each
    rel = points - cam[:, None, None, :]
    z_cam = np.einsum("kmsi,ki->kms", rel, axis_f)
    x_cam = np.einsum("kmsi,ki->kms", rel, axis_r)
    y_cam = np.einsum("kmsi,ki->kms", rel, axis_d)
    tan_h = math.tan(0.5 * camera.hfov) * (1.0 - params.fov_margin)
    tan_v = math.tan(0.5 * camera.vfov) * (1.0 - params.fov_margin)
    point_in_view = (
        (z_cam > 1e-3) & (np.abs(x_cam) <= tan_h * z_cam) & (np.abs(y_cam) <= tan_v * z_cam)
    )  # (K, M, S)
    in_view = point_in_view.all(axis=2)  # (K, M)
    lo, hi = camera.depth_range
    # Every point, not just the centre: the judge wants most of its pixels with a depth
    # return, and a far member's back half lies beyond the range when its centre is not.
    in_range = ((z_cam >= lo) & (z_cam <= hi)).all(axis=2)  # (K, M)

    o_xy, o_r, z_lo, z_hi, owner = _obstacles(scene, sight=True)
    # Members and the robot where they will be on arrival, per candidate: (K, 1, 1, J, 2).
    o_at = np.broadcast_to(o_xy, (k, len(o_xy), 2)).copy()
    o_at[:, : len(members)] = centre[:, :, :2]
    if scene.robot is not None:
        robot_v = np.asarray(scene.robot.velocity, dtype=np.float64)
        o_at[:, -1] = o_xy[-1] + arrival[:, None] * robot_v
    o_at = o_at[:, None, None]
    blocked = sight_blocked(
        np.broadcast_to(cam[:, None, None, :], points.shape),
        points,
        o_at,
        o_r,
        z_lo,
        z_hi,
        anchor=np.broadcast_to(centre[:, :, None, :], points.shape),
    )  # (K, M, S, J)
    member_index = np.arange(len(members))[None, :, None, None]
    blocked &= owner[None, None, None, :] != member_index  # a member does not hide itself
    clear_share = (~blocked.any(axis=3)).mean(axis=2)  # (K, M)
    member_frac = in_range * point_in_view.mean(axis=2) * clear_share  # (K, M)
    member_visible = in_view & in_range & (clear_share >= 1.0 - params.occlusion_tolerance)
    all_visible: BoolArray = member_visible.all(axis=1)
    return member_frac, all_visible


def score_poses(
    poses: FloatArray,
    scene: Scene,
    base_xy: Vec2,
    camera: CameraModel,
    params: ViewpointParams,
    safety: SafetyParams,
) -> Scores:
    """Composition scores of K base poses (K, 3) for the scene's ROI (DESIGN §7)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = len(poses)
    members = list(scene.members)
    if not members:
        raise ValueError("no ROI members to look at")
    travel_d = np.linalg.norm(poses[:, :2] - np.asarray(base_xy, dtype=np.float64), axis=1)
    # The scene as it will be when the base gets there (members and the robot move on at
    # their velocities, for at most predict_s): a view is worth what it shows on arrival.
    arrival = np.minimum(travel_d / params.cruise_speed, params.predict_s)  # (K,)
    now = np.array([m.position for m in members], dtype=np.float64)  # (M, 3)
    velocity = np.array([(*m.velocity, 0.0) for m in members], dtype=np.float64)
    centre = now[None] + arrival[:, None, None] * velocity[None]  # (K, M, 3)
    yaw = poses[:, 2].copy()
    if params.predict_s > 0.0:
        # The camera faces the ROI's centroid wherever the base is (motion.py): on arrival,
        # the centroid then.
        ahead = centre.mean(axis=1)[:, :2] - poses[:, :2]
        yaw = np.where(
            np.linalg.norm(ahead, axis=1) > 0.05, np.arctan2(ahead[:, 1], ahead[:, 0]), yaw
        )
    cam = _camera_centres(poses[:, :2], yaw, camera)
    half_w = np.array([0.5 * max(m.size[0], m.size[1]) for m in members])
    view = centre[..., :2] - cam[:, None, :2]  # (K, M, 2)
    dist = np.maximum(np.linalg.norm(view, axis=2), 1e-9)

    member_frac, all_visible = _sight(cam, yaw, centre, arrival, scene, camera, params)
    visibility = _visibility(member_frac, all_visible)
    if params.view_hold_s > 0.0:
        # The ROI is watched on the way too: a view is worth what the camera sees while the
        # base travels there (at points along the straight line, facing the centroid as the
        # motion does), for the travel time, and then from the view, for view_hold_s.
        n = params.transit_samples
        fractions = np.arange(1, n + 1, dtype=np.float64) / (n + 1)
        start = np.asarray(base_xy, dtype=np.float64)
        along = start[None, None] + fractions[:, None, None] * (poses[None, :, :2] - start)
        along = along.reshape(-1, 2)  # (n * K, 2)
        to_roi = now.mean(axis=0)[:2] - along
        along_yaw = np.arctan2(to_roi[:, 1], to_roi[:, 0])
        frac_on_way, all_on_way = _sight(
            _camera_centres(along, along_yaw, camera),
            along_yaw,
            np.broadcast_to(now, (len(along), *now.shape)),
            np.zeros(len(along)),
            scene,
            camera,
            params,
        )
        on_way = _visibility(frac_on_way, all_on_way).reshape(n, k).mean(axis=0)
        hold = params.view_hold_s
        transit = travel_d / params.cruise_speed
        visibility = (transit * on_way + hold * visibility) / (transit + hold)

    # Anticipation: how well the view also shows the objects that may join the ROI soon,
    # judged as members are (1 when there are none: no view is better for them).
    anticipation = np.ones(k)
    if scene.watch:
        watch_ids = {o.id for o in scene.watch}
        ahead_scene = Scene(
            members=scene.watch,
            others=[*members, *(o for o in scene.others if o.id not in watch_ids)],
            robot=scene.robot,
        )
        ahead = np.array([o.position for o in scene.watch], dtype=np.float64)
        frac_ahead, all_ahead = _sight(
            cam,
            yaw,
            np.broadcast_to(ahead, (k, *ahead.shape)),
            arrival,
            ahead_scene,
            camera,
            params,
        )
        anticipation = _visibility(frac_ahead, all_ahead)

    # Framing: the ROI's angular extent over the horizontal field of view.
    ang_half = np.arctan2(half_w[None, :], dist)
    centre_bearing = _wrap(np.arctan2(view[..., 1], view[..., 0]) - yaw[:, None])
    span = (centre_bearing + ang_half).max(axis=1) - (centre_bearing - ang_half).min(axis=1)
    share = span / camera.hfov
    ideal = params.framing_share
    framing = np.where(
        share <= ideal, share / ideal, np.clip(1.0 - (share - ideal) / (1.0 - ideal), 0.0, 1.0)
    )

    # Centring: where the centroid projects, as a fraction of the half image.
    roi_c = centre.mean(axis=1)  # (K, 3)
    rc = roi_c[:, :2] - cam[:, :2]
    rc_dist = np.maximum(np.linalg.norm(rc, axis=1), 1e-9)
    h_off = _wrap(np.arctan2(rc[:, 1], rc[:, 0]) - yaw) / (0.5 * camera.hfov)
    v_off = (np.arctan2(roi_c[:, 2] - camera.height, rc_dist) + camera.pitch) / (0.5 * camera.vfov)
    centring = np.clip(1.0 - np.maximum(np.abs(h_off), np.abs(v_off)), 0.0, 1.0)

    # Side view of the robot–target interaction.
    side = np.full(k, 0.5)
    if scene.robot is not None:
        roi_now = now.mean(axis=0)
        line = roi_now[:2] - np.asarray(scene.robot.position, dtype=np.float64)
        if np.linalg.norm(line) < 0.15:  # ROI on the robot (carried): its motion is the line
            line = np.asarray(scene.robot.velocity, dtype=np.float64)
        norm = float(np.linalg.norm(line))
        if norm > 1e-3:
            u = line / norm
            side = np.abs(u[0] * rc[:, 1] - u[1] * rc[:, 0]) / rc_dist
    travel = np.exp(-travel_d / params.travel_scale_m)

    # Safety and the site: the whole base footprint inside, clear of everything.
    clearance = clearance_of(poses[:, :2], scene, safety.footprint_radius_m)
    if scene.robot is not None and params.robot_lookahead_s > 0.0:
        # Where the working robot will be shortly counts too: a view it is driving into is
        # left by a planned move now, not by the safety filter's push when it gets there.
        robot = scene.robot
        ahead = (
            robot.position[0] + params.robot_lookahead_s * robot.velocity[0],
            robot.position[1] + params.robot_lookahead_s * robot.velocity[1],
        )
        gap = (
            np.linalg.norm(poses[:, :2] - np.asarray(ahead), axis=1)
            - robot.radius
            - safety.footprint_radius_m
        )
        clearance = np.minimum(clearance, gap)
    x0, y0, x1, y1 = params.site
    r = safety.footprint_radius_m
    inside = (
        (poses[:, 0] >= x0 + r)
        & (poses[:, 0] <= x1 - r)
        & (poses[:, 1] >= y0 + r)
        & (poses[:, 1] <= y1 - r)
    )
    valid = inside & (clearance >= safety.view_clearance_m)
    if scene.keep_clear:
        widths = np.array([strip.width for strip in scene.keep_clear], dtype=np.float64)
        off = distance_to_segments(poses[:, :2], scene.keep_clear) >= widths[None]
        valid &= off.all(axis=1)

    components = {
        "visibility": visibility,
        "framing": framing,
        "centring": centring,
        "side": side,
        "travel": travel,
        "anticipation": anticipation,
    }
    total = sum(params.weights[name] * components[name] for name in COMPONENTS)
    total = np.where(valid, total, -np.inf)
    return Scores(poses, total, components, all_visible, clearance, valid)


class SteadyMembers:
    """The ROI as the viewpoint sees it: members that flicker in and out do not move the base.

    A new member counts once it has been in the ROI for `join_s`; a member that left still
    counts for `leave_s` (at its last position), so an ROI that changes for a frame or two
    leaves the viewpoint where it is. When none is steady yet (at the start, or after a
    complete change) the ROI counts as it is. The published ROI is never filtered.
    """

    def __init__(self, join_s: float = 0.5, leave_s: float = 1.0) -> None:
        self.join_s = join_s
        self.leave_s = leave_s
        self._first: dict[int, float] = {}
        self._last: dict[int, tuple[float, SceneObject]] = {}

    def update(self, members: Sequence[SceneObject], stamp: float) -> list[SceneObject]:
        now_ids = {m.id for m in members}
        for m in members:
            self._first.setdefault(m.id, stamp)
            self._last[m.id] = (stamp, m)
        for key, (seen, _) in list(self._last.items()):
            joined = seen - self._first[key] >= self.join_s
            # Gone for good, or gone before it ever counted (its join clock starts afresh).
            if stamp - seen > self.leave_s or (key not in now_ids and not joined):
                del self._last[key]
                self._first.pop(key, None)
        for key in [k for k in self._first if k not in self._last]:
            del self._first[key]
        steady = [m for m in members if stamp - self._first[m.id] >= self.join_s]
        lingering = [
            obj for key, (seen, obj) in self._last.items() if key not in now_ids and seen < stamp
        ]
        steady += [
            obj for obj in lingering if stamp - self._first.get(obj.id, stamp) >= self.join_s
        ]
        return steady if steady else list(members)


@dataclass(frozen=True, slots=True)
class Selection:
    target: Pose2
    score: float
    breakdown: dict[str, float]
    candidates: list[ViewCandidate]  # the best few, best first
    key: tuple[int, int]  # (ring, bearing) of the target
    switched: bool  # the target moved to another candidate this time


#: Keys of the two candidates that are not on a ring: the spot where the base stands now,
#: and a spot fixed in the world, which is what HERE becomes once chosen.
HERE: Final = (-1, 0)
ANCHOR: Final = (-2, 0)


class ViewpointSelector:
    """The current viewpoint with hysteresis; `select` once per tick.

    Besides the rings there is one more candidate: staying where the base is (turned to face
    the ROI), which often sees the ROI well enough and costs no travel. Once chosen it is an
    anchor fixed in the world (the ROI may move away from it; the ring targets move with the
    ROI).
    """

    def __init__(self, params: ViewpointParams, camera: CameraModel, safety: SafetyParams) -> None:
        self.params = params
        self.camera = camera
        self.safety = safety
        self.current: tuple[int, int] | None = None
        self.anchor: tuple[float, float] | None = None
        self.switches = 0
        self.since = -math.inf  # when the current target was chosen
        self._members: frozenset[int] = frozenset()  # the ROI the current target was for
        self._target_xy: tuple[float, float] | None = None  # where the current target is

    def reset(self) -> None:
        self.current = None
        self.anchor = None
        self._members = frozenset()
        self._target_xy = None

    def select(self, scene: Scene, base_pose: Pose2, stamp: float = 0.0) -> Selection | None:
        """The target for this tick, or None when there is no ROI or no valid candidate.

        stamp: the time now (s, any clock that only moves forward) for the dwell time.
        """
        if not scene.members:
            return None
        p = self.params
        members = frozenset(m.id for m in scene.members)
        if members != self._members and self.current is not None and self._target_xy is not None:
            # A ring target is a place relative to the ROI's centroid, and a member that
            # joins or leaves moves the centroid: the same ring and bearing would be a jump
            # across the site. The target stays where it is instead (an anchor in the
            # world), and a new one must beat it by the margin like any other.
            self.current = ANCHOR
            self.anchor = self._target_xy
        self._members = members
        centroid = roi_centroid(scene.members)
        poses, keys = candidate_poses(centroid[:2], p)
        extra = [(HERE, (base_pose[0], base_pose[1]))]
        if self.current == ANCHOR and self.anchor is not None:
            extra.append((ANCHOR, self.anchor))
        rows = [poses]
        for key, (x, y) in extra:
            facing = math.atan2(centroid[1] - y, centroid[0] - x)
            rows.append(np.array([[x, y, facing]]))
            keys.append(key)
        poses = np.concatenate(rows)
        scores = score_poses(
            poses, scene, (base_pose[0], base_pose[1]), self.camera, p, self.safety
        )
        order = [int(i) for i in np.argsort(-scores.total, kind="stable") if scores.valid[i]]
        if not order:
            return None
        best = order[0]
        if keys[best] == HERE and self.current == ANCHOR and ANCHOR in keys:
            anchor = keys.index(ANCHOR)
            if np.linalg.norm(poses[best, :2] - poses[anchor, :2]) < 0.15:
                best = anchor  # standing on the anchor: the same place, not a new one
        chosen = best
        switched = False  # the first target is an acquisition, not a switch
        if self.current is not None:
            current = keys.index(self.current) if self.current in keys else None
            # A target that still sees every member is worth keeping: leaving it costs a
            # transit during which the view is worse, so it takes twice the margin.
            margin = p.hysteresis
            if current is not None and scores.all_visible[current]:
                margin *= 2.0
            # Within the dwell only a target turned unsafe is left: visibility flickers as the
            # robot moves (a member behind its arm for a moment), and leaving at once sent the
            # base back and forth between two far views in `team eval viewpoint`.
            dwelling = stamp - self.since < p.min_dwell_s
            if (
                current is None
                or not scores.valid[current]
                or (not dwelling and scores.total[best] > scores.total[current] + margin)
            ):
                switched = self.current != keys[best]
            else:
                chosen = current
        if switched or self.current is None:
            self.since = stamp
        if switched:
            self.switches += 1
        key = keys[chosen]
        if key == HERE:
            self.anchor = (float(poses[chosen, 0]), float(poses[chosen, 1]))
            key = ANCHOR
        self.current = key
        self._target_xy = (float(poses[chosen, 0]), float(poses[chosen, 1]))
        candidates = [
            ViewCandidate(_pose2(scores.poses[i]), float(scores.total[i]), scores.breakdown(i))
            for i in order[: p.top_k]
        ]
        return Selection(
            target=_pose2(scores.poses[chosen]),
            score=float(scores.total[chosen]),
            breakdown=scores.breakdown(chosen),
            candidates=candidates,
            key=key,
            switched=switched,
        )

    def follow(self, selection: Selection, scene: Scene) -> Selection:
        """The last choice brought up to date without scoring again (between choices): a
        target relative to the ROI moves with its centroid, a fixed one turns to face it."""
        if not scene.members:
            return selection
        centroid = roi_centroid(scene.members)
        if selection.key[0] >= 0:
            target = _pose2(pose_at(centroid[:2], selection.key, self.params))
        else:
            x, y, _ = selection.target
            target = (x, y, math.atan2(centroid[1] - y, centroid[0] - x))
        return replace(selection, target=target, switched=False)


def _pose2(row: FloatArray) -> Pose2:
    return (float(row[0]), float(row[1]), float(row[2]))


def _wrap(angle: FloatArray) -> FloatArray:
    wrapped: FloatArray = (angle + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped
