"""`team eval viewpoint`: the local view on fresh simulator episodes, against two baselines.

Each scenario episode runs in-process: the simulator (`agents.worker_sim.site.Site`) with its
scripted operator, the wide view's pipeline on the wide camera's frames, and the local view's
`LocalViewCore` — the very code the agents run — on the local camera's frames and odometry,
its commands driving the simulated base. At every local camera frame the ROI (the
simulator's reference ROI, DESIGN §8) is judged from the ground-truth masks
(`visibility.member_visible`) in the local camera and in two baselines rendered at the same
instant with the same camera: two fixed cameras at opposite corners of the site (the better
of the two each frame) and a camera 1.5 m behind the working robot, facing its way.

Prints one JSON object:
{"local": {"visible_all_frac", "centred_frac", "jerk_rms", "switches_per_min",
"min_clearance_m"}, "fixed_corners": {"visible_all_frac"}, "follow_behind":
{"visible_all_frac"}, "published_roi": {...}}; progress and the details go to stderr.
`published_roi` judges the same frames for the ROI the local view itself published (what
it was asked to show, whatever the wide view's ROI lacked against the reference), so the
viewpoint's own share can be told from the wide view's (issue #5's ceiling).

The wide view needs its trained models (classifier, detector, situation model). Without
them (`--quick` on a fresh checkout) the proposal comes from the simulator's reference ROI
instead, which measures the viewpoint alone and says so on stderr. Episode numbers start at
EVAL_FIRST_EPISODE, which training never uses.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from agents.local_view.config import LocalViewConfig
from agents.local_view.core import LocalViewCore
from agents.local_view.own_view import PerceptionStep
from agents.local_view.viewpoint import (
    Scene,
    SceneObject,
    WorkingRobot,
    candidate_poses,
    roi_centroid,
    score_poses,
)
from agents.local_view.visibility import (
    VisibilityParams,
    centred,
    jerk_rms,
    main_occluder,
    project,
    why_not_visible,
)
from team.messages import (
    NameProbability,
    RelationEntry,
    RobotTrack,
    RoiMember,
    RoiProposal,
    SimTruth,
    TrackedObject,
    WideObjects,
)

#: Episodes from here on are the evaluation's own; training draws from below it.
EVAL_FIRST_EPISODE = 900
#: The follow-behind baseline's distance behind the working robot (m).
FOLLOW_DISTANCE_M = 1.5
#: How far beyond the site's corners the fixed cameras stand (m): off the working floor.
CORNER_MARGIN_M = 0.3

RoiSource = Literal["wide", "reference"]


@dataclass(frozen=True, slots=True)
class EvalSettings:
    scenarios: tuple[str, ...]
    episodes: int = 2
    first_episode: int = EVAL_FIRST_EPISODE
    max_seconds: float | None = None  # None: the scenario's own time limit
    roi_source: RoiSource | None = None  # None: the wide view if its models load
    model_dir: Path | None = None
    measure_every: int = 1  # judge every n-th local camera frame
    # One JSON line per judged frame (time, base, target, what was missed and why, here and
    # at the target), for studying where the viewpoint loses frames; None writes nothing.
    trace: Path | None = None
    # The ceiling: per judged frame, render this many of the most promising poses of a dense
    # ring set (ranked on the true scene) and count the frame if any sees the whole ROI; an
    # estimate of the best any viewpoint could do with this camera (0: not measured).
    ceiling_poses: int = 0
    # Ticks at the simulator's control rate (30 Hz): one command per control step.
    config: LocalViewConfig = field(default_factory=lambda: LocalViewConfig(rate_hz=30.0))


@dataclass(slots=True)
class Breakdown:
    """Why the local view missed frames: stderr only, the JSON stays as the issue asks.

    `causes` counts, per cause, the missed frames in which some member was missed for it
    (a frame may count under several): outside_fov (its centre projects off the image),
    cut (by the image border), occluded_by_object / occluded_by_robot (its outline borders
    a nearer body), hidden_by_object / hidden_by_robot (too few pixels, and a nearer body
    covers where it should be), too_far / too_near (no depth return), too_small.
    """

    frames: int = 0
    missed: int = 0
    causes: collections.Counter[str] = field(default_factory=collections.Counter)
    # Members missed, per class and cause (one per member and frame).
    member_causes: collections.Counter[str] = field(default_factory=collections.Counter)
    travelling: int = 0  # frames with the base still on its way
    travelling_missed: int = 0
    # Frames whose reference ROI has a member the local view was not looking for (its ROI
    # had nothing within ASSOCIATION_M of it), and those of them it missed.
    untracked: int = 0
    untracked_missed: int = 0
    # The untracked members by class and where they were lost: not in the wide view's
    # proposal at all ("not_proposed"), or proposed but not yet steady for the viewpoint.
    untracked_by: collections.Counter[str] = field(default_factory=collections.Counter)
    # Members the local view looked for that the reference ROI does not have, per frame.
    extra_frames: int = 0
    # Missed frames whose chosen viewpoint, rendered with the base already there, would see
    # every member; and frames judged at the target at all.
    target_judged_missed: int = 0
    target_sees_missed: int = 0
    target_judged: int = 0
    target_sees: int = 0
    # At the chosen target: the viewpoint's own belief (all visible or not) against the
    # judge's verdict there, e.g. "model_yes/judge_no".
    model_vs_judge: collections.Counter[str] = field(default_factory=collections.Counter)
    # Missed frames the better corner camera saw.
    corner_saw_missed: int = 0

    def summary(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "missed": self.missed,
            "causes": dict(self.causes.most_common()),
            "member_causes": dict(self.member_causes.most_common()),
            "travelling": self.travelling,
            "travelling_missed": self.travelling_missed,
            "untracked": self.untracked,
            "untracked_missed": self.untracked_missed,
            "untracked_by": dict(self.untracked_by.most_common()),
            "extra_frames": self.extra_frames,
            "target_sees_all": f"{self.target_sees}/{self.target_judged}",
            "target_sees_all_when_missed": f"{self.target_sees_missed}/{self.target_judged_missed}",
            "model_vs_judge_at_target": dict(self.model_vs_judge),
            "corner_saw_missed": self.corner_saw_missed,
        }


@dataclass(slots=True)
class Tally:
    frames: int = 0
    local_visible: int = 0
    local_centred: int = 0
    corners_visible: int = 0
    follow_visible: int = 0
    # The same judgement for the ROI the local view itself published (its merged ROI, each
    # member taken as the true object within ASSOCIATION_M of it): what it was asked to show,
    # whatever the wide view's ROI lacked. Frames with such an ROI, and those seen.
    published_frames: int = 0
    published_visible: int = 0
    published_centred: int = 0
    # Its members the local camera missed, per class and reason.
    published_misses: collections.Counter[str] = field(default_factory=collections.Counter)
    published_corners_visible: int = 0
    published_follow_visible: int = 0
    # Frames in which some pose of the dense ring set saw the whole reference ROI, of those
    # judged for it (see EvalSettings.ceiling_poses).
    ceiling_frames: int = 0
    ceiling_visible: int = 0
    jerk_sq: float = 0.0
    jerk_n: int = 0
    switches: int = 0
    seconds: float = 0.0
    min_clearance: float = math.inf
    # Why the local camera missed a member, per reason (for the stderr summary).
    local_misses: collections.Counter[str] = field(default_factory=collections.Counter)
    # Episodes whose local robot starts overlapping an object (a scenario issue), and by how
    # much; their clearance counts from when the base is first clear.
    start_overlaps: list[str] = field(default_factory=list)
    closest: str = ""  # where min_clearance was measured
    # The breakdown of the frames the local camera missed (see `Breakdown`).
    breakdown: Breakdown = field(default_factory=Breakdown)

    def add_jerk(self, velocities: np.ndarray, dt: float) -> None:
        if len(velocities) >= 3:
            self.jerk_sq += jerk_rms(velocities, dt) ** 2 * (len(velocities) - 2)
            self.jerk_n += len(velocities) - 2

    def result(self) -> dict[str, Any]:
        n = max(self.frames, 1)
        m = max(self.published_frames, 1)
        minutes = max(self.seconds / 60.0, 1e-9)
        ceiling = (
            {
                "frames": self.ceiling_frames,
                "visible_all_frac": self.ceiling_visible / self.ceiling_frames,
            }
            if self.ceiling_frames
            else {}
        )
        return {
            **({"ceiling": ceiling} if ceiling else {}),
            "local": {
                "visible_all_frac": self.local_visible / n,
                "centred_frac": self.local_centred / n,
                "jerk_rms": math.sqrt(self.jerk_sq / self.jerk_n) if self.jerk_n else 0.0,
                "switches_per_min": self.switches / minutes,
                "min_clearance_m": self.min_clearance,
            },
            "fixed_corners": {"visible_all_frac": self.corners_visible / n},
            "follow_behind": {"visible_all_frac": self.follow_visible / n},
            "published_roi": {
                "frames": self.published_frames,
                "local_visible_all_frac": self.published_visible / m,
                "local_centred_frac": self.published_centred / m,
                "fixed_corners_visible_all_frac": self.published_corners_visible / m,
                "follow_behind_visible_all_frac": self.published_follow_visible / m,
            },
        }


#: A local ROI member within this of a reference member (on the floor) is looking for it.
ASSOCIATION_M = 0.3
#: The base counts as travelling above this speed (m/s) or this far from its target (m).
TRAVELLING_SPEED = 0.05
TRAVELLING_DISTANCE_M = 0.15


def miss_cause(
    seg: np.ndarray,
    depth: np.ndarray,
    body: int,
    centre_world: Sequence[float],
    K: np.ndarray,
    world_T_camera: np.ndarray,
    depth_range: tuple[float, float],
    robot_body: int,
    visibility: VisibilityParams,
    spare: Sequence[int] = (),
) -> str | None:
    """None when `body` is visible and unoccluded, else the cause (see `Breakdown`)."""
    why = why_not_visible(seg, depth, body, visibility, not_occluders=spare)
    if why is None:
        return None
    h, w = seg.shape
    u, v, z = project(np.asarray(centre_world, dtype=np.float64), K, world_T_camera)
    in_image = z > 0 and 0 <= u < w and 0 <= v < h
    if why == "cut":
        return "cut"
    if why == "occluded":
        who = main_occluder(seg, depth, body, visibility, not_occluders=spare)
        return "occluded_by_robot" if who == robot_body else "occluded_by_object"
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
        return "hidden_by_robot" if at == robot_body else "hidden_by_object"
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


# --- baselines -------------------------------------------------------------------------


def corner_poses(half_x: float, half_y: float) -> list[tuple[float, float, float]]:
    """Two base poses at opposite corners of the site, just outside, facing its centre."""
    poses = []
    for sx, sy in ((1.0, 1.0), (-1.0, -1.0)):
        x = sx * (half_x + CORNER_MARGIN_M)
        y = sy * (half_y + CORNER_MARGIN_M)
        poses.append((x, y, math.atan2(-y, -x)))
    return poses


def follow_pose(robot_pose: Sequence[float]) -> tuple[float, float, float]:
    """A base pose 1.5 m behind the working robot, facing the way it faces."""
    x, y, yaw = robot_pose
    return (
        x - FOLLOW_DISTANCE_M * math.cos(yaw),
        y - FOLLOW_DISTANCE_M * math.sin(yaw),
        yaw,
    )


# --- clearance ---------------------------------------------------------------------------


def point_polygon_distance(point: np.ndarray, polygon: np.ndarray) -> float:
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


def robot_polygon(pose: Sequence[float], grasp_point: Sequence[float]) -> np.ndarray:
    """The working robot's footprint: its cart, stretched to cover the gripper (5 cm round
    it), as the simulator's reference ROI draws it."""
    from agents.worker_sim import robots as rb
    from agents.worker_sim.geometry import footprint

    x, y, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = grasp_point[0] - x, grasp_point[1] - y
    gx, gy = c * dx + s * dy, -s * dx + c * dy  # the gripper in the cart frame
    x0, x1 = min(-rb.CART_LENGTH / 2, gx - 0.05), max(rb.CART_LENGTH / 2, gx + 0.05)
    y0, y1 = min(-rb.CART_WIDTH / 2, gy - 0.05), max(rb.CART_WIDTH / 2, gy + 0.05)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    centre = (x + c * cx - s * cy, y + s * cx + c * cy)
    polygon: np.ndarray = footprint(centre, yaw, x1 - x0, y1 - y0)
    return polygon


def local_clearance(site: Any, local_radius: float) -> float:
    """Free distance between the local robot's footprint and every object's and the working
    robot's footprints, from the simulator's state (ground truth)."""
    return nearest_obstacle(site, local_radius)[0]


def nearest_obstacle(site: Any, local_radius: float) -> tuple[float, str]:
    """`local_clearance` and what it is measured to ("robot" or the object's class)."""
    from agents.worker_sim.geometry import footprint

    centre = np.array([float(site.local.pose[0]), float(site.local.pose[1])])
    polygons = [("robot", robot_polygon(site.worker.pose, site.grasp_point()))]
    for obj in site.objects:
        T = site.object_pose(obj)
        yaw = math.atan2(T[1, 0], T[0, 0])
        polygons.append((obj.cls, footprint(T[:3, 3], yaw, obj.size[0], obj.size[1])))
    gap, name = min((point_polygon_distance(centre, poly), name) for name, poly in polygons)
    return gap - local_radius, name


def published_bodies(core: LocalViewCore, truth: SimTruth, uid_of: dict[int, int]) -> list[int]:
    """The bodies of the ROI the local view last published: each member as the true object
    nearest to it on the floor, within ASSOCIATION_M (a member with none there is something
    perception made up, which no mask can show)."""
    merge = core.last_merge
    if merge is None or not merge.members:
        return []
    objects = [o for o in truth.objects if o.id in uid_of]
    bodies: list[int] = []
    for member in merge.members:
        near = [(math.dist(o.position[:2], member.position[:2]), o.id) for o in objects]
        if near:
            gap, oid = min(near)
            if gap <= ASSOCIATION_M and uid_of[oid] not in bodies:
                bodies.append(uid_of[oid])
    return bodies


# --- the ceiling: the best any viewpoint could do ------------------------------------------

#: The dense ring set of the ceiling: radii (m) around the ROI centroid and bearings.
CEILING_RADII = (1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0, 3.25)
CEILING_BEARINGS = 36


def truth_scene(truth: SimTruth, config: LocalViewConfig) -> Scene | None:
    """The scene as a perfect local view would have it: the reference ROI, every other
    object and the working robot, all true; None without a reference ROI."""
    roi = set(truth.reference_roi)
    objects = [
        SceneObject(o.id, o.position, o.size, (o.velocity[0], o.velocity[1])) for o in truth.objects
    ]
    members = [o for o in objects if o.id in roi]
    if not members:
        return None
    robot = WorkingRobot(
        (truth.robot_pose[0], truth.robot_pose[1]),
        (truth.robot_velocity[0], truth.robot_velocity[1]),
        radius=config.robot_radius,
        height=config.robot_height,
        body_radius=config.robot_body_radius,
    )
    return Scene(members, [o for o in objects if o.id not in roi], robot)


def ceiling_poses(
    truth: SimTruth, config: LocalViewConfig, count: int
) -> list[tuple[float, float, float]]:
    """The `count` poses of the dense ring set that the viewpoint's visibility model, given
    the true scene and no margins, finds most promising (valid ones only)."""
    scene = truth_scene(truth, config)
    if scene is None:
        return []
    params = dataclasses.replace(
        config.viewpoint_params(),
        radii=CEILING_RADII,
        bearings=CEILING_BEARINGS,
        fov_margin=0.0,
        occlusion_tolerance=0.3,
        robot_lookahead_s=0.0,
        view_hold_s=0.0,
    )
    centroid = roi_centroid(scene.members)
    poses, _ = candidate_poses(centroid[:2], params)
    scores = score_poses(
        poses, scene, (float(centroid[0]), float(centroid[1])), config.camera(), params
    )
    promise = np.where(scores.valid, scores.components["visibility"], -np.inf)
    best = [int(i) for i in np.argsort(-promise, kind="stable")[:count] if scores.valid[i]]
    return [(float(poses[i, 0]), float(poses[i, 1]), float(poses[i, 2])) for i in best]


# --- the reference ROI as a stand-in proposal ----------------------------------------------


def reference_proposal(truth: SimTruth, seq: int) -> tuple[RoiProposal, WideObjects]:
    """What a perfect wide view would publish: the reference ROI and every object."""
    x, y, _ = truth.robot_pose
    vx, vy, _ = truth.robot_velocity
    robot = RobotTrack((x, y, 0.0), (vx, vy, 0.0), (0.0, 0.0, 0.0, 0.0), 1.0)
    members = []
    tracked = []
    roi = set(truth.reference_roi)
    for o in truth.objects:
        tracked.append(
            TrackedObject(
                o.id,
                [NameProbability(o.cls, 1.0)],
                o.position,
                o.velocity,
                o.size,
                (0.0, 0.0, 0.0, 0.0),
            )
        )
        if o.id in roi:
            carried = o.id in truth.grasped  # common fate, as a perfect wide view has it
            entry = RelationEntry(o.id, o.cls, carried, 0.0, 0.0, 1.0, 1.0, 1.0)
            members.append(RoiMember(o.id, o.cls, o.position, o.size, entry))
    proposal = RoiProposal(seq, truth.stamp, 0.5, members, [], robot)
    return proposal, WideObjects(truth.stamp, seq, tracked, robot)


# --- one episode -------------------------------------------------------------------------


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class _Models:
    """The networks (both views' perception) and the wide view's situation model, loaded once.

    Either may be missing: without the networks the local view runs without its own
    perception; without the situation model (or the networks) the wide view cannot run, and
    the proposal comes from the reference ROI.
    """

    def __init__(self, model_dir: Path) -> None:
        from agents.relations import load_wordnet
        from agents.wide_view.config import WideViewConfig

        self.model_dir = model_dir
        self.relation_params = WideViewConfig().relations
        self.perception_error = ""
        self.wide_error = ""
        self.situation: Any = None
        try:
            from agents.perception.pipeline import WidePerception

            WidePerception.from_model_dir(model_dir)  # fail here, not in the first episode
            self.perception = True
        except Exception as exc:
            self.perception = False
            self.perception_error = f"{type(exc).__name__}: {exc}"
        try:
            from agents.situation import SituationModel

            self.situation = SituationModel.load(model_dir / "situation")
        except Exception as exc:
            self.wide_error = f"{type(exc).__name__}: {exc}"
        if not self.perception:
            self.wide_error = self.wide_error or self.perception_error
        if self.perception:
            load_wordnet()

    @property
    def wide_available(self) -> bool:
        return self.perception and self.situation is not None

    def local_perception(self) -> PerceptionStep | None:
        from agents.local_view.own_view import local_perception

        return local_perception(self.model_dir) if self.perception else None

    def wide_pipeline(self) -> Any:
        from agents.perception.pipeline import WidePerception
        from agents.wide_view.pipeline import WideViewPipeline

        return WideViewPipeline(
            WidePerception.from_model_dir(self.model_dir),
            self.situation,
            params=self.relation_params,
        )


def run_episode(
    scenario: str,
    episode: int,
    settings: EvalSettings,
    roi_source: RoiSource,
    models: _Models | None,
    tally: Tally,
) -> None:
    import pybullet as p

    from agents.perception.pipeline import FrameRejected
    from agents.worker_sim import robots as rb
    from agents.worker_sim.camera import SITE_HALF_X, SITE_HALF_Y, Renderer, rgbd_frame
    from agents.worker_sim.geometry import quat_from_yaw
    from agents.worker_sim.operator import ScriptedOperator
    from agents.worker_sim.scenario import load_scenario, resolve
    from agents.worker_sim.site import LOCAL, WIDE, Site

    spec = load_scenario(scenario)
    layout = resolve(spec, episode)
    config = settings.config
    perception: PerceptionStep | None = None
    if models is not None and config.own_perception:
        perception = models.local_perception()
    pipeline = models.wide_pipeline() if roi_source == "wide" and models is not None else None
    core = LocalViewCore(config, perception)
    visibility = VisibilityParams()
    with Site(layout, episode=episode) as site, contextlib.ExitStack() as closing:
        operator = ScriptedOperator(spec, layout, site.config.control_hz)
        control_dt = 1.0 / site.config.control_hz
        limit = spec.task.time_limit_s
        if settings.max_seconds is not None:
            limit = min(limit, settings.max_seconds)
        local_renderer = site.renderers[LOCAL]
        baseline = Renderer(site.client, local_renderer.model, local_renderer.floor)
        corner = [
            Renderer(site.client, local_renderer.model, local_renderer.floor) for _ in range(2)
        ]
        corners = corner_poses(SITE_HALF_X, SITE_HALF_Y)
        depth_range = (local_renderer.model.min_range, local_renderer.model.max_range)
        uid_of = {o.id: o.uid for o in site.objects}
        tick_every = max(1, round(site.config.control_hz / config.rate_hz))
        velocities: list[tuple[float, float, float]] = []
        seq = 0
        local_frames = 0
        start_switches = core.selector.switches
        clearance_meter = ClearanceMeter(config.safety_distance_m)
        closest = ""
        trace = closing.enter_context(settings.trace.open("a")) if settings.trace else None
        while not site.judge.done and site.time < limit:
            site.apply_worker_command(operator.command(site.worker_state()))
            site.step()
            now = site.time
            local_image = None
            images = {cam: site.render(cam) for cam in site.due_cameras()}
            # Ground truth once per step with frames (it is costly): after the renders, so
            # its masks are this step's.
            truth = site.truth() if images else None
            for cam, image in images.items():
                seq += 1
                if cam == WIDE:
                    if pipeline is not None:
                        try:
                            frame = rgbd_frame(image, seq, site.renderers[cam].model)
                            out = pipeline.process(frame, now)
                        except FrameRejected:
                            continue
                        core.on_wide_objects(out.objects, now)
                        if out.roi is not None:
                            core.on_proposal(out.roi, now)
                    else:
                        assert truth is not None
                        proposal, objects = reference_proposal(truth, seq)
                        core.on_wide_objects(objects, now)
                        core.on_proposal(proposal, now)
                elif cam == LOCAL:
                    local_image = image
                    with contextlib.suppress(FrameRejected):
                        core.on_frame(rgbd_frame(image, seq, local_renderer.model), now)
            odom = site.local_odometry()
            core.on_odometry(odom)
            if pipeline is not None:
                pipeline.on_teammate(odom)  # as the wide view agent hears it
            velocities.append(odom.velocity)
            if site.step_count % tick_every == 0:
                out_tick = core.tick(now)
                if out_tick.command is not None:
                    site.apply_local_command(out_tick.command)
            clearance, nearest = nearest_obstacle(site, rb.LOCAL_RADIUS)
            clearance_meter.add(clearance)
            if clearance_meter.cleared and clearance <= clearance_meter.since_clear:
                closest = f"{scenario}/{episode} at {now:.1f} s, {clearance:.3f} m to {nearest}"
            if local_image is None or truth is None:
                continue
            local_frames += 1
            roi = [uid_of[i] for i in truth.reference_roi if i in uid_of]
            if not roi or local_frames % settings.measure_every:
                continue
            tally.frames += 1
            # The gripper's fingers across a carried object are how it is held, not
            # something in the way.
            held = {uid_of[i] for i in truth.grasped if i in uid_of}

            def misses_in(
                seg: np.ndarray, depth: np.ndarray, roi: list[int] = roi, held: set[int] = held
            ) -> list[str]:
                reasons = []
                for body in roi:
                    spare = (site.robot_uid,) if body in held else ()
                    why = why_not_visible(seg, depth, body, visibility, not_occluders=spare)
                    if why is not None:
                        reasons.append(why)
                return reasons

            misses = misses_in(local_image.seg, local_image.depth)
            tally.local_visible += int(not misses)
            body_of = {uid_of[o.id]: o for o in truth.objects if o.id in uid_of}
            published = published_bodies(core, truth, uid_of)
            own_misses = {
                body: misses_in(local_image.seg, local_image.depth, [body]) for body in published
            }
            if published:
                tally.published_frames += 1
                tally.published_visible += int(not any(own_misses.values()))
                tally.published_misses.update(
                    f"{body_of[body].cls}:{why[0]}" for body, why in own_misses.items() if why
                )
                tally.published_centred += int(
                    centred(
                        np.mean([body_of[b].position for b in published], axis=0),
                        local_image.K,
                        local_image.world_T_camera,
                        local_image.rgb.shape[1],
                        local_image.rgb.shape[0],
                    )
                )
            tally.local_misses.update(misses)
            positions = np.array([o.position for o in truth.objects if o.id in truth.reference_roi])
            bd = tally.breakdown
            bd.frames += 1
            bd.missed += int(bool(misses))
            if misses:
                causes = set()
                for body in roi:
                    cause = miss_cause(
                        local_image.seg,
                        local_image.depth,
                        body,
                        body_of[body].position,
                        local_image.K,
                        local_image.world_T_camera,
                        depth_range,
                        site.robot_uid,
                        visibility,
                        spare=(site.robot_uid,) if body in held else (),
                    )
                    if cause is not None:
                        causes.add(cause)
                        bd.member_causes[f"{body_of[body].cls}:{cause}"] += 1
                bd.causes.update(causes)
            selection = core.last_selection
            speed = math.hypot(*site.local_odometry().velocity[:2])
            travelling = speed > TRAVELLING_SPEED or (
                selection is not None
                and math.dist(selection.target[:2], site.local.pose[:2]) > TRAVELLING_DISTANCE_M
            )
            bd.travelling += int(travelling)
            bd.travelling_missed += int(travelling and bool(misses))
            looked_for = [m.position[:2] for m in core.last_members]
            proposed = [m.position[:2] for m in core.proposal.members] if core.proposal else []
            untracked = False
            for o in truth.objects:
                if o.id not in truth.reference_roi:
                    continue
                if all(math.dist(o.position[:2], q) > ASSOCIATION_M for q in looked_for):
                    untracked = True
                    lost = (
                        "not_proposed"
                        if all(math.dist(o.position[:2], q) > ASSOCIATION_M for q in proposed)
                        else "not_steady"
                    )
                    bd.untracked_by[f"{o.cls}:{lost}"] += 1
            bd.extra_frames += int(
                any(
                    all(math.dist(q, pos[:2]) > ASSOCIATION_M for pos in positions)
                    for q in looked_for
                )
            )
            bd.untracked += int(untracked)
            bd.untracked_missed += int(untracked and bool(misses))
            if centred(
                positions.mean(axis=0),
                local_image.K,
                local_image.world_T_camera,
                local_image.rgb.shape[1],
                local_image.rgb.shape[0],
            ):
                tally.local_centred += 1
            # The baselines, at the same instant, with the local robot out of their way.
            lx, ly, lyaw = site.local.pose
            p.resetBasePositionAndOrientation(
                site.local_uid, [100.0, 100.0, 0.0], [0, 0, 0, 1], physicsClientId=site.client
            )
            seen_corner = False
            published_corner = False
            for renderer, pose in zip(corner, corners, strict=True):
                img = renderer.render(
                    "corner", now, rb.local_camera_pose(pose), site.config.lighting, None
                )
                seen_corner = seen_corner or not misses_in(img.seg, img.depth)
                published_corner = published_corner or bool(
                    published and not misses_in(img.seg, img.depth, published)
                )
            img = baseline.render(
                "follow",
                now,
                rb.local_camera_pose(follow_pose(truth.robot_pose)),
                site.config.lighting,
                None,
            )
            tally.follow_visible += int(not misses_in(img.seg, img.depth))
            tally.corners_visible += int(seen_corner)
            tally.published_corners_visible += int(published_corner)
            tally.published_follow_visible += int(
                bool(published) and not misses_in(img.seg, img.depth, published)
            )
            bd.corner_saw_missed += int(seen_corner and bool(misses))
            if settings.ceiling_poses > 0:
                tally.ceiling_frames += 1
                tally.ceiling_visible += int(
                    any(
                        not misses_in(img.seg, img.depth)
                        for img in (
                            baseline.render(
                                "ceiling",
                                now,
                                rb.local_camera_pose(pose),
                                site.config.lighting,
                                None,
                            )
                            for pose in ceiling_poses(truth, config, settings.ceiling_poses)
                        )
                    )
                )
            published_sees: bool | None = None
            target_misses: dict[int, list[str]] = {}
            if selection is not None:
                # The chosen viewpoint as if the base already stood there.
                at_target = baseline.render(
                    "target",
                    now,
                    rb.local_camera_pose(selection.target),
                    site.config.lighting,
                    None,
                )
                sees = not misses_in(at_target.seg, at_target.depth)
                target_misses = {
                    body: misses_in(at_target.seg, at_target.depth, [body]) for body in published
                }
                published_sees = not any(target_misses.values()) if published else None
                bd.target_judged += 1
                bd.target_sees += int(sees)
                believed = "yes" if selection.breakdown.get("all_visible") else "no"
                bd.model_vs_judge[f"model_{believed}/judge_{'yes' if sees else 'no'}"] += 1
                if misses:
                    bd.target_judged_missed += 1
                    bd.target_sees_missed += int(sees)
            if trace is not None:
                record = {
                    "scenario": scenario,
                    "episode": episode,
                    "t": round(now, 3),
                    "base": [round(float(v), 3) for v in (lx, ly, lyaw)],
                    "target": (
                        [round(float(v), 3) for v in selection.target]
                        if selection is not None
                        else None
                    ),
                    "travelling": travelling,
                    "reference_missed": sorted(misses),
                    "published": [body_of[b].cls for b in published],
                    "published_missed": sorted(
                        f"{body_of[b].cls}:{why[0]}" for b, why in own_misses.items() if why
                    ),
                    "target_sees_published": published_sees,
                    "target_missed": sorted(
                        f"{body_of[b].cls}:{why[0]}" for b, why in target_misses.items() if why
                    ),
                    "model_all_visible": (
                        bool(selection.breakdown.get("all_visible"))
                        if selection is not None
                        else None
                    ),
                }
                trace.write(json.dumps(record) + "\n")
            p.resetBasePositionAndOrientation(
                site.local_uid,
                [float(lx), float(ly), 0.0],
                list(quat_from_yaw(float(lyaw))),
                physicsClientId=site.client,
            )
        tally.seconds += site.time
        if clearance_meter.minimum < tally.min_clearance:
            tally.min_clearance = clearance_meter.minimum
            tally.closest = closest
        if clearance_meter.start is not None and clearance_meter.start_inside:
            tally.start_overlaps.append(f"{scenario}/{episode}: {clearance_meter.start:.3f} m")
        tally.switches += core.selector.switches - start_switches
        tally.add_jerk(np.array(velocities), control_dt)


# --- the entry point ---------------------------------------------------------------------


def settings_from_args(args: argparse.Namespace) -> EvalSettings:
    from agents.worker_sim.scenario import SCENARIOS

    scenario = getattr(args, "scenario", None)
    quick = bool(getattr(args, "quick", False))
    seed = getattr(args, "seed", None)
    out = getattr(args, "out", None)
    return EvalSettings(
        scenarios=(scenario,) if scenario else tuple(SCENARIOS),
        episodes=1 if quick else 2,
        first_episode=EVAL_FIRST_EPISODE + (int(seed) if seed is not None else 0),
        max_seconds=20.0 if quick else None,
        model_dir=Path(out) if out else None,
        measure_every=2 if quick else 1,
    )


def eval_viewpoint(args: argparse.Namespace) -> dict[str, Any]:
    """`team eval viewpoint [--scenario NAME] [--seed N] [--quick] [--out MODEL_DIR]`."""
    return evaluate(settings_from_args(args))


def evaluate(settings: EvalSettings) -> dict[str, Any]:
    import torch

    from team.config import REPO_ROOT

    # As the agents run: one core for the networks (more threads only contend here).
    torch.set_num_threads(settings.config.torch_threads)
    model_dir = settings.model_dir or REPO_ROOT / "models"
    models = _Models(model_dir)
    source = settings.roi_source
    if source == "wide" and not models.wide_available:
        raise RuntimeError(f"eval viewpoint: the wide view cannot run: {models.wide_error}")
    if source is None:
        source = "wide" if models.wide_available else "reference"
        if source == "reference":
            _log(
                f"eval viewpoint: the wide view cannot run ({models.wide_error}); the proposal "
                "comes from the simulator's reference ROI, so this measures the viewpoint alone"
            )
    if not models.perception:
        _log(f"eval viewpoint: no local perception ({models.perception_error})")
    tally = Tally()
    started = time.monotonic()
    for scenario in settings.scenarios:
        for k in range(settings.episodes):
            episode = settings.first_episode + k
            t0 = time.monotonic()
            frames, visible = tally.frames, tally.local_visible
            corners, follow = tally.corners_visible, tally.follow_visible
            pub_frames, pub_seen = tally.published_frames, tally.published_visible
            ceil_frames, ceil_seen = tally.ceiling_frames, tally.ceiling_visible
            run_episode(scenario, episode, settings, source, models, tally)
            n = max(tally.frames - frames, 1)
            own_n = max(tally.published_frames - pub_frames, 1)
            own = (tally.published_visible - pub_seen) / own_n
            ceil_n = tally.ceiling_frames - ceil_frames
            ceiling = (
                f"; ceiling {(tally.ceiling_visible - ceil_seen) / ceil_n:.2f}" if ceil_n else ""
            )
            _log(
                f"eval viewpoint: {scenario} episode {episode} ({source} ROI): "
                f"{tally.frames} frames so far, {time.monotonic() - t0:.1f} s; this episode "
                f"visible_all local {(tally.local_visible - visible) / n:.2f}, corners "
                f"{(tally.corners_visible - corners) / n:.2f}, follow "
                f"{(tally.follow_visible - follow) / n:.2f}; its own published ROI "
                f"{own:.2f}{ceiling}"
            )
    result = tally.result()
    _log(
        f"eval viewpoint: {tally.frames} judged frames, {tally.seconds:.0f} s simulated, "
        f"roi_source={source}, {time.monotonic() - started:.0f} s wall; local camera misses "
        f"by reason: {dict(tally.local_misses)}; of its own published ROI: "
        f"{dict(tally.published_misses.most_common())}"
    )
    if tally.start_overlaps:
        _log(
            "eval viewpoint: the local robot starts within the safety distance of an object "
            f"in {', '.join(tally.start_overlaps)} (the scenario's start pose); "
            "min_clearance_m counts those episodes from when the base first stands clear"
        )
    _log(f"eval viewpoint: least clearance: {tally.closest or 'none'}")
    _log(f"eval viewpoint: breakdown of the local view's frames: {tally.breakdown.summary()}")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m agents.local_view.evaluation`: the same evaluation with the knobs exposed,
    for studying the viewpoint (the ROI's source, episodes, length, judging rate)."""

    from agents.worker_sim.scenario import SCENARIOS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--scenario", action="append", choices=sorted(SCENARIOS))
    parser.add_argument("--roi", choices=("wide", "reference"))
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, help="cut each episode at this sim time")
    parser.add_argument("--every", type=int, default=2, help="judge every n-th local frame")
    parser.add_argument("--trace", type=Path, help="append one JSON line per judged frame")
    parser.add_argument(
        "--ceiling",
        type=int,
        default=0,
        metavar="N",
        help="also render the N most promising poses of a dense ring set per judged frame",
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a local view setting"
    )
    args = parser.parse_args(argv)
    import ast

    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = ast.literal_eval(value)
    config = dataclasses.replace(EvalSettings(scenarios=()).config, **overrides)
    settings = EvalSettings(
        scenarios=tuple(args.scenario or SCENARIOS),
        episodes=args.episodes,
        first_episode=EVAL_FIRST_EPISODE + args.seed,
        max_seconds=args.seconds,
        roi_source=args.roi,
        measure_every=args.every,
        trace=args.trace,
        ceiling_poses=args.ceiling,
        config=config,
    )
    print(json.dumps(evaluate(settings)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
