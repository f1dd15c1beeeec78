"""The simulated site (DESIGN §8): floor, working robot, local robot, objects, cameras.

A pure library: no Zenoh here, so evaluation and training can run it in-process
and fast. Each `Site` owns its own pybullet DIRECT client and passes its id to
every call, so several sites can live in one process.

Both robots are driven kinematically: their drivers' commands (a twist with
speed and acceleration limits, arm joint targets with a joint speed limit) are
integrated exactly and the bodies are placed where the integration says. That
keeps the robots deterministic and stable; the objects are dynamic and get
pushed by them. A grasp pins the object to the gripper while the fingers hold
it; releasing lets physics have it again.

What the monitors may receive leaves through `render` (colour, depth, K, pose)
and the robots' own driver state. Everything else — segmentation, ids,
classes, contacts — is ground truth and leaves only through `truth()`.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
import pybullet_data

from agents.worker_sim import robots as rb
from agents.worker_sim.camera import (
    CameraImage,
    CameraModel,
    FloorTexture,
    Lighting,
    Renderer,
    link_segment,
    segment_body,
    wide_camera_pose,
)
from agents.worker_sim.catalog import build_learned, is_learned, unlearned_source
from agents.worker_sim.episode import EpisodeJudge, JudgeInput
from agents.worker_sim.geometry import (
    pose_matrix,
    quat_from_rotation,
    quat_from_yaw,
    rotation_from_quat,
    wrap_angle,
    yaw_from_quat,
)
from agents.worker_sim.layout import Layout, PlacedObject
from agents.worker_sim.reference_roi import RoiGeometry, reference_panel
from team.messages import (
    Box2,
    LocalBaseCommand,
    LocalOdometry,
    Pose2,
    SimTruth,
    TruthObject,
    WorkerCommand,
    WorkerState,
)

WIDE = "wide"
LOCAL = "local"

#: Where the second, third, ... local monitor start (x, y, yaw): corners beyond the working
#: floor (2.6 m x 3.0 m), facing its centre, so no layout's object stands there. The first
#: starts where the scenario says.
EXTRA_MONITOR_STARTS: tuple[tuple[float, float, float], ...] = (
    (-1.9, -1.95, math.atan2(1.95, 1.9)),
    (1.9, 1.95, math.atan2(-1.95, -1.9)),
    (-1.9, 1.95, math.atan2(-1.95, 1.9)),
    (1.9, -1.95, math.atan2(1.95, -1.9)),
)


def monitor_starts(first: Sequence[float], count: int) -> list[tuple[float, float, float]]:
    """Start poses of `count` local monitors: the scenario's for the first, then the
    corners farthest from those already taken (deterministic: ties go to the list's order)."""
    starts = [(float(first[0]), float(first[1]), float(first[2]))]
    free = list(EXTRA_MONITOR_STARTS)
    while len(starts) < count:
        if not free:
            raise ValueError(f"at most {1 + len(EXTRA_MONITOR_STARTS)} local monitors fit the site")
        best = max(free, key=lambda c: min(math.dist(c[:2], s[:2]) for s in starts))
        free.remove(best)
        starts.append(best)
    return starts


@dataclass(frozen=True, slots=True)
class CameraConfig:
    model: CameraModel = field(default_factory=CameraModel)
    rate_hz: float = 15.0


@dataclass(frozen=True, slots=True)
class SiteConfig:
    physics_hz: int = 240  # fixed physics step
    control_hz: int = 30  # drivers, grasping and the deadman run at this rate
    deadman_s: float = 0.4  # sim time after the last valid command before a base stops
    worker: rb.WorkerLimits = field(default_factory=rb.WorkerLimits)
    local: rb.LocalLimits = field(default_factory=rb.LocalLimits)
    cameras: dict[str, CameraConfig] = field(
        default_factory=lambda: {WIDE: CameraConfig(), LOCAL: CameraConfig()}
    )
    # The local monitors, each an omni base with its own camera (named like the monitor,
    # DESIGN §2); the first is the one a scenario places.
    monitors: tuple[str, ...] = (LOCAL,)
    grasp_distance: float = 0.025  # object surface within this of the grasp point
    lighting: Lighting = field(default_factory=Lighting)

    @property
    def substeps(self) -> int:
        return max(1, round(self.physics_hz / self.control_hz))


@dataclass(slots=True)
class SimObject:
    """One object of the site and what the simulator knows about it."""

    id: int
    placed: PlacedObject
    uid: int
    size: tuple[float, float, float]
    centre_offset: np.ndarray  # box centre in the body frame
    fixed: bool
    grip_width: float
    grip_height: float

    @property
    def cls(self) -> str:
        return self.placed.cls


@dataclass(slots=True)
class _Base:
    """Kinematic planar base: pose, body velocity, targets, deadman bookkeeping."""

    pose: np.ndarray  # x, y, yaw
    velocity: np.ndarray  # body vx, vy, wz
    target: np.ndarray  # body vx, vy, wz
    last_command: float = -math.inf
    stopped: bool = True


@dataclass(slots=True)
class _Grasp:
    object_id: int
    palm_T_object: np.ndarray


def _limit(value: float, target: float, step: float) -> float:
    return value + min(max(target - value, -step), step)


class Site:
    def __init__(
        self,
        layout: Layout,
        config: SiteConfig | None = None,
        *,
        episode: int = 0,
        noise_seed: int | None = None,
    ) -> None:
        self.layout = layout
        self.config = config or SiteConfig()
        self.episode = episode
        self.client = p.connect(p.DIRECT)
        self._closed = False
        self._tmp = tempfile.TemporaryDirectory(prefix="worker_sim_")
        self.time = 0.0
        self.step_count = 0
        self.rejected_commands = 0
        self.last_rejection = ""
        cfg = self.config
        self._dt = 1.0 / cfg.physics_hz
        self._rng = np.random.default_rng(layout.seed if noise_seed is None else noise_seed)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self._dt,
            numSolverIterations=50,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        self._build_floor()
        self.robot_uid = self._load_urdf_text("worker.urdf", rb.worker_urdf(), fixed=True)
        self._joint = {
            p.getJointInfo(self.robot_uid, j, physicsClientId=c)[1].decode(): j
            for j in range(p.getNumJoints(self.robot_uid, physicsClientId=c))
        }
        self._palm = self._joint["wrist_roll"]  # link index of the palm = its joint's index
        self.monitors = cfg.monitors
        self.local_uids: dict[str, int] = {}
        if layout.local_robot:
            for name in self.monitors:
                self.local_uids[name] = self._load_urdf_text(
                    f"{name}.urdf", rb.local_urdf(), fixed=True
                )
        self.local_uid = self.local_uids.get(self.monitors[0], -1)
        self.objects: list[SimObject] = []
        for i, placed in enumerate(layout.objects):
            self.objects.append(self._spawn(i + 1, placed))
        self._by_uid = {o.uid: o for o in self.objects}

        self.worker = _Base(np.array(layout.robot_start, float), np.zeros(3), np.zeros(3))
        self.bases = {
            name: _Base(np.array(start, float), np.zeros(3), np.zeros(3))
            for name, start in zip(
                self.monitors, monitor_starts(layout.local_start, len(self.monitors)), strict=True
            )
        }
        self.local = self.bases[self.monitors[0]]  # the first monitor's base
        self.arm = np.array(rb.stow_pose(), dtype=float)
        self.arm_target = self.arm.copy()
        self.gripper = 0.0
        self.gripper_target = 0.0
        self.grasp: _Grasp | None = None
        self._held_velocity = np.zeros(3)
        self._released: set[int] = set()  # collisions with the robot still off after a release
        self._contacts: set[int] = set()
        self._place_robots()

        floor = FloorTexture(layout.floor_seed, layout.floor_rgb)
        self.renderers = {
            name: Renderer(c, cam.model, floor) for name, cam in self.config.cameras.items()
        }
        # The judges' camera (`render_from`): the local camera's model, wherever it is asked.
        judge_model = self.config.cameras.get(self.monitors[0]) or next(
            iter(self.config.cameras.values()), CameraConfig()
        )
        self._judge_renderer = Renderer(c, judge_model.model, floor)
        self._last_seg: dict[str, np.ndarray] = {}
        # cameras out of phase by a fraction of a period: their renders fall on different ticks
        self._next_frame = {
            name: i / (len(self.config.cameras) * cam.rate_hz)
            for i, (name, cam) in enumerate(self.config.cameras.items())
        }
        self.judge = EpisodeJudge(layout)
        self.roi_geometry = RoiGeometry()

    # --- construction -------------------------------------------------------

    def _build_floor(self) -> None:
        c = self.client
        col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        # A body without a visual shape would be drawn from its collision shape;
        # a speck far below the floor keeps the renderer from rasterising the plane.
        vis = p.createVisualShape(
            p.GEOM_SPHERE,
            radius=0.001,
            visualFramePosition=[0, 0, -50],
            rgbaColor=[0, 0, 0, 0],
            physicsClientId=c,
        )
        self.floor_uid = p.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=c)
        p.changeDynamics(self.floor_uid, -1, lateralFriction=0.8, physicsClientId=c)

    def _load_urdf_text(
        self,
        name: str,
        text: str,
        *,
        fixed: bool,
        position: Sequence[float] = (0, 0, 0),
        orientation: Sequence[float] = (0, 0, 0, 1),
    ) -> int:
        path = os.path.join(self._tmp.name, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
        return int(
            p.loadURDF(
                path,
                list(position),
                list(orientation),
                useFixedBase=fixed,
                physicsClientId=self.client,
            )
        )

    def _spawn(self, object_id: int, placed: PlacedObject) -> SimObject:
        c = self.client
        x, y = placed.position
        q = quat_from_yaw(placed.yaw)
        if is_learned(placed.cls):
            shape = build_learned(
                placed.cls, placed.shape_seed, placed.scale, placed.colour, placed.upright
            )
            fixed = shape.mass == 0.0
            uid = self._load_urdf_text(
                f"obj{object_id}.urdf",
                shape.urdf,
                fixed=fixed,
                position=(x, y, shape.size[2] / 2 + 0.001),
                orientation=q,
            )
            size = shape.size
            offset = np.zeros(3)
            grip_w, grip_h = shape.grip_width, shape.grip_height
        else:
            filename, scaling = unlearned_source(placed.cls, placed.shape_seed)
            uid = int(
                p.loadURDF(
                    filename,
                    [0, 0, 0],
                    [0, 0, 0, 1],
                    globalScaling=scaling * placed.scale,
                    physicsClientId=c,
                )
            )
            lo, hi = (np.asarray(v) for v in p.getAABB(uid, physicsClientId=c))
            base = np.asarray(p.getBasePositionAndOrientation(uid, physicsClientId=c)[0])
            offset = (lo + hi) / 2 - base
            size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(hi[2] - lo[2]))
            R = rotation_from_quat(q)
            pos = np.array([x, y, size[2] / 2 + 0.001]) - R @ offset
            p.resetBasePositionAndOrientation(uid, pos.tolist(), list(q), physicsClientId=c)
            rgba = [*placed.colour, 1.0]
            for link in range(-1, p.getNumJoints(uid, physicsClientId=c)):
                p.changeVisualShape(uid, link, rgbaColor=rgba, physicsClientId=c)
            fixed = False
            grip_w, grip_h = min(size[0], size[1]), size[2] / 2
        p.changeDynamics(
            uid,
            -1,
            lateralFriction=0.7,
            spinningFriction=0.01,
            rollingFriction=0.002,
            physicsClientId=c,
        )
        return SimObject(object_id, placed, uid, size, offset, fixed, grip_w, grip_h)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if p.isConnected(self.client):
            p.disconnect(self.client)
        self._tmp.cleanup()

    def __enter__(self) -> Site:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- commands -----------------------------------------------------------

    def _reject(self, reason: str) -> bool:
        self.rejected_commands += 1
        self.last_rejection = reason
        return False

    def reject_input(self, reason: str) -> None:
        """A command that failed to decode (wrong schema, NaN): count it and stop both bases."""
        self._reject(reason)
        self._stop_worker()
        for name in self.bases:
            self._stop_local(name)

    def _stop_worker(self) -> None:
        self.worker.target[:] = 0.0
        self.worker.last_command = -math.inf
        self.arm_target = self.arm.copy()
        self.gripper_target = self.gripper

    def _stop_local(self, monitor: str | None = None) -> None:
        base = self.bases[monitor or self.monitors[0]]
        base.target[:] = 0.0
        base.last_command = -math.inf

    def apply_worker_command(self, cmd: WorkerCommand) -> bool:
        """Take a driver command; an invalid one is rejected, counted, and stops the robot."""
        lim = self.config.worker
        values = [cmd.linear, cmd.angular, cmd.gripper, *cmd.arm]
        reason = ""
        if not all(math.isfinite(v) for v in values):
            reason = "non-finite value"
        elif abs(cmd.linear) > lim.absurd_factor * lim.max_linear:
            reason = f"linear {cmd.linear:.3g} m/s is absurd"
        elif abs(cmd.angular) > lim.absurd_factor * lim.max_angular:
            reason = f"angular {cmd.angular:.3g} rad/s is absurd"
        elif len(cmd.arm) not in (0, rb.N_ARM):
            reason = f"arm has {len(cmd.arm)} targets, expected 0 or {rb.N_ARM}"
        elif any(abs(v) > lim.absurd_factor * math.pi for v in cmd.arm):
            reason = "arm target is absurd"
        elif not -lim.absurd_factor <= cmd.gripper <= lim.absurd_factor:
            reason = f"gripper {cmd.gripper:.3g} is absurd"
        if reason:
            self._stop_worker()
            return self._reject(f"worker: {reason}")
        w = self.worker
        w.target[0] = min(max(cmd.linear, -lim.max_linear), lim.max_linear)
        w.target[1] = 0.0  # a cart does not move sideways
        w.target[2] = min(max(cmd.angular, -lim.max_angular), lim.max_angular)
        if cmd.arm:
            self.arm_target = np.clip(np.asarray(cmd.arm, float), rb.ARM_LOWER, rb.ARM_UPPER)
        self.gripper_target = min(max(cmd.gripper, 0.0), 1.0)
        w.last_command = self.time
        return True

    def apply_local_command(self, cmd: LocalBaseCommand, monitor: str | None = None) -> bool:
        """Take local monitor `monitor`'s base command (default: the first's)."""
        monitor = monitor or self.monitors[0]
        lim = self.config.local
        values = [*cmd.twist, *cmd.wheels]
        reason = ""
        if not all(math.isfinite(v) for v in values):
            reason = "non-finite value"
        elif cmd.mode == "twist":
            if max(abs(cmd.twist[0]), abs(cmd.twist[1])) > lim.absurd_factor * lim.max_linear:
                reason = "linear speed is absurd"
            elif abs(cmd.twist[2]) > lim.absurd_factor * lim.max_angular:
                reason = "angular speed is absurd"
        elif cmd.mode == "wheels":
            if max(abs(v) for v in cmd.wheels) > lim.absurd_factor * lim.max_wheel_speed:
                reason = "wheel speed is absurd"
        else:
            reason = f"unknown mode {cmd.mode!r}"
        if reason:
            self._stop_local(monitor)
            return self._reject(f"{monitor}: {reason}")
        if cmd.mode == "wheels":
            wheels = np.clip(cmd.wheels, -lim.max_wheel_speed, lim.max_wheel_speed)
            twist = rb.wheels_to_twist((float(wheels[0]), float(wheels[1]), float(wheels[2])))
        else:
            twist = cmd.twist
        base = self.bases[monitor]
        t = base.target
        t[0] = min(max(twist[0], -lim.max_linear), lim.max_linear)
        t[1] = min(max(twist[1], -lim.max_linear), lim.max_linear)
        t[2] = min(max(twist[2], -lim.max_angular), lim.max_angular)
        base.last_command = self.time
        return True

    # --- stepping -----------------------------------------------------------

    def step(self) -> None:
        """Advance one control tick (several fixed physics steps)."""
        cfg = self.config
        for base in (self.worker, *self.bases.values()):
            base.stopped = self.time - base.last_command > cfg.deadman_s
            if base.stopped:
                base.target[:] = 0.0
        if self.worker.stopped:
            self.arm_target = self.arm.copy()
            self.gripper_target = self.gripper
        self._contacts.clear()
        for _ in range(cfg.substeps):
            self._integrate(self._dt)
            self._place_robots()
            p.stepSimulation(physicsClientId=self.client)
            self._pin_held(set_velocity=False)
            self._collect_contacts()
        self.time = round(self.time + cfg.substeps * self._dt, 9)
        self.step_count += 1
        self._update_grasp()
        self.judge.update(self.time, self._judge_view())

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds * self.config.control_hz))):
            self.step()

    def _integrate(self, dt: float) -> None:
        wl, ll = self.config.worker, self.config.local
        for base, lin_a, ang_a in (
            (self.worker, wl.max_linear_accel, wl.max_angular_accel),
            *((b, ll.max_linear_accel, ll.max_angular_accel) for b in self.bases.values()),
        ):
            v = base.velocity
            v[0] = _limit(v[0], base.target[0], lin_a * dt)
            v[1] = _limit(v[1], base.target[1], lin_a * dt)
            v[2] = _limit(v[2], base.target[2], ang_a * dt)
            x, y, yaw = base.pose
            mid = yaw + 0.5 * v[2] * dt  # midpoint rule: exact enough at 240 Hz
            c, s = math.cos(mid), math.sin(mid)
            base.pose[0] = x + (c * v[0] - s * v[1]) * dt
            base.pose[1] = y + (s * v[0] + c * v[1]) * dt
            base.pose[2] = wrap_angle(yaw + v[2] * dt)
        step = wl.max_joint_speed * dt
        self.arm = self.arm + np.clip(self.arm_target - self.arm, -step, step)
        self.gripper = _limit(self.gripper, self.gripper_target, wl.gripper_speed * dt)

    def _finger(self) -> float:
        pos = rb.finger_position(self.gripper)
        if self.grasp is not None:
            held = self.objects[self.grasp.object_id - 1]
            pos = max(pos, rb.FINGER_MIN + held.grip_width / 2)
        return pos

    def _place_robots(self) -> None:
        c = self.client
        x, y, yaw = self.worker.pose
        p.resetBasePositionAndOrientation(
            self.robot_uid, [x, y, 0.0], list(quat_from_yaw(yaw)), physicsClientId=c
        )
        for name, q in zip(rb.ARM_JOINTS, self.arm, strict=True):
            p.resetJointState(self.robot_uid, self._joint[name], float(q), physicsClientId=c)
        finger = self._finger()
        p.resetJointState(self.robot_uid, self._joint["finger_a"], finger, physicsClientId=c)
        p.resetJointState(self.robot_uid, self._joint["finger_b"], finger, physicsClientId=c)
        for name, uid in self.local_uids.items():
            lx, ly, lyaw = self.bases[name].pose
            p.resetBasePositionAndOrientation(
                uid, [lx, ly, 0.0], list(quat_from_yaw(lyaw)), physicsClientId=c
            )
        self._pin_held(set_velocity=True)

    def _pin_held(self, *, set_velocity: bool) -> None:
        """Put the held object where the gripper holds it, before and after each physics
        step, so that neither gravity nor the solver moves it within the fingers."""
        if self.grasp is None:
            return
        c = self.client
        held = self.objects[self.grasp.object_id - 1]
        T = self.palm_pose() @ self.grasp.palm_T_object
        prev, _ = p.getBasePositionAndOrientation(held.uid, physicsClientId=c)
        p.resetBasePositionAndOrientation(
            held.uid, T[:3, 3].tolist(), list(quat_from_rotation(T[:3, :3])), physicsClientId=c
        )
        if set_velocity:
            self._held_velocity = (T[:3, 3] - np.asarray(prev)) / self._dt
        p.resetBaseVelocity(
            held.uid,
            self._held_velocity.tolist(),
            [0.0, 0.0, float(self.worker.velocity[2])],
            physicsClientId=c,
        )

    def _collect_contacts(self) -> None:
        held = self.grasp.object_id if self.grasp is not None else -1
        for cp in p.getContactPoints(bodyA=self.robot_uid, physicsClientId=self.client):
            obj = self._by_uid.get(cp[2])
            if obj is not None and obj.id != held:
                self._contacts.add(obj.id)

    # --- grasping -------------------------------------------------------------

    def palm_pose(self) -> np.ndarray:
        state = p.getLinkState(
            self.robot_uid, self._palm, computeForwardKinematics=True, physicsClientId=self.client
        )
        return pose_matrix(state[4], state[5])

    def grasp_point(self) -> np.ndarray:
        return (self.palm_pose() @ np.array([rb.ROLL_TO_GRASP, 0.0, 0.0, 1.0]))[:3]

    def object_pose(self, obj: SimObject) -> np.ndarray:
        pos, q = p.getBasePositionAndOrientation(obj.uid, physicsClientId=self.client)
        T = pose_matrix(pos, q)
        T[:3, 3] = T[:3, :3] @ obj.centre_offset + T[:3, 3]
        return T

    def _distance_to_box(self, obj: SimObject, point: np.ndarray) -> float:
        T = self.object_pose(obj)
        local = T[:3, :3].T @ (point - T[:3, 3])
        half = np.asarray(obj.size) / 2
        return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)))

    def _set_robot_collision(self, obj: SimObject, enable: bool) -> None:
        for link in range(-1, p.getNumJoints(self.robot_uid, physicsClientId=self.client)):
            p.setCollisionFilterPair(
                self.robot_uid, obj.uid, link, -1, int(enable), physicsClientId=self.client
            )

    def _update_grasp(self) -> None:
        gap = 2 * (rb.finger_position(self.gripper) - rb.FINGER_MIN)
        if self.grasp is None and self.gripper_target >= 0.5:
            point = self.grasp_point()
            best: tuple[float, SimObject] | None = None
            for obj in self.objects:
                if obj.fixed or gap > obj.grip_width + 0.012:
                    continue
                d = self._distance_to_box(obj, point)
                if d <= self.config.grasp_distance and (best is None or d < best[0]):
                    best = (d, obj)
            if best is not None:
                self.attach(best[1].id)
        elif self.grasp is not None and self.gripper_target < 0.5:
            held = self.objects[self.grasp.object_id - 1]
            if gap > held.grip_width + 0.01:
                self.detach()
        for oid in list(self._released):
            obj = self.objects[oid - 1]
            if not p.getClosestPoints(self.robot_uid, obj.uid, 0.01, physicsClientId=self.client):
                self._set_robot_collision(obj, True)
                self._released.discard(oid)

    def attach(self, object_id: int) -> None:
        """Pin an object to the gripper where it is now (the fingers closed on it)."""
        obj = self.objects[object_id - 1]
        pos, q = p.getBasePositionAndOrientation(obj.uid, physicsClientId=self.client)
        palm = self.palm_pose()
        R = palm[:3, :3]
        inv = np.eye(4)
        inv[:3, :3] = R.T
        inv[:3, 3] = -R.T @ palm[:3, 3]
        self.grasp = _Grasp(object_id, inv @ pose_matrix(pos, q))
        self._set_robot_collision(obj, False)
        self._released.discard(object_id)

    def detach(self) -> None:
        if self.grasp is None:
            return
        obj = self.objects[self.grasp.object_id - 1]
        self.grasp = None
        p.resetBaseVelocity(obj.uid, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self._released.add(obj.id)

    # --- direct placement (dataset scenes, tests) ----------------------------

    def set_worker(
        self,
        pose: Sequence[float],
        arm: Sequence[float] | None = None,
        gripper: float | None = None,
    ) -> None:
        self.worker.pose[:] = pose
        self.worker.velocity[:] = 0.0
        if arm is not None:
            self.arm = np.asarray(arm, float).copy()
            self.arm_target = self.arm.copy()
        if gripper is not None:
            self.gripper = self.gripper_target = float(gripper)
        self._place_robots()

    def set_local(self, pose: Sequence[float], monitor: str | None = None) -> None:
        base = self.bases[monitor or self.monitors[0]]
        base.pose[:] = pose
        base.velocity[:] = 0.0
        self._place_robots()

    def place_in_gripper(self, object_id: int) -> None:
        """Teleport an object between the fingers and attach it (dataset scenes)."""
        obj = self.objects[object_id - 1]
        palm = self.palm_pose()
        # Lying objects put their length (x) across the fingers' closing axis (palm z),
        # upright ones their length (z) along the gripper; both give the same frame.
        R = np.column_stack([palm[:3, 1], -palm[:3, 2], -palm[:3, 0]])
        # the grasp point sits grip_height above the object's resting base
        centre = self.grasp_point() + R[:, 2] * (obj.size[2] / 2 - obj.grip_height)
        pos = centre - R @ obj.centre_offset
        p.resetBasePositionAndOrientation(
            obj.uid, pos.tolist(), list(quat_from_rotation(R)), physicsClientId=self.client
        )
        self.gripper = self.gripper_target = 1.0
        self.attach(object_id)
        self._place_robots()

    # --- observation ----------------------------------------------------------

    def due_cameras(self) -> list[str]:
        """Cameras whose next frame is due at the current sim time (their configured rates)."""
        due = []
        for name, cam in self.config.cameras.items():
            if name in self.bases and name not in self.local_uids:
                continue
            if self.time + 1e-9 >= self._next_frame[name]:
                due.append(name)
                period = 1.0 / cam.rate_hz
                self._next_frame[name] = max(
                    self._next_frame[name] + period, self.time + 0.5 * period
                )
        return due

    def camera_pose(self, name: str) -> np.ndarray:
        if name == WIDE:
            return wide_camera_pose()
        if name in self.bases:
            x, y, yaw = self.bases[name].pose
            return rb.local_camera_pose((float(x), float(y), float(yaw)))
        raise KeyError(f"no camera {name!r}")

    def render(
        self, name: str, lighting: Lighting | None = None, *, links: bool = False
    ) -> CameraImage:
        """Camera `name`'s frame now (with its depth noise); `links`: a link-level
        segmentation for judges (the ground truth keeps the body-level one)."""
        image = self.renderers[name].render(
            name,
            self.time,
            self.camera_pose(name),
            lighting or self.config.lighting,
            self._rng,
            links=links,
        )
        self._last_seg[name] = segment_body(image.seg) if links else image.seg
        return image

    def render_from(self, base_pose: Pose2, name: str = "judge") -> CameraImage:
        """What the local robot's camera would see with its base at `base_pose` now: a judge's
        view (no depth noise, link-level segmentation), with the local robot itself out of
        the way. The site is left as it was; the ground truth's masks are not touched."""
        with self._local_robot_aside():
            return self._judge_renderer.render(
                name,
                self.time,
                rb.local_camera_pose(base_pose),
                self.config.lighting,
                None,
                links=True,
            )

    @contextlib.contextmanager
    def _local_robot_aside(self) -> Iterator[None]:
        """The local robot moved far off the site for a judge's look, and back after it."""
        hidden = self.local_uid >= 0
        if hidden:
            p.resetBasePositionAndOrientation(
                self.local_uid, [100.0, 100.0, 0.0], [0, 0, 0, 1], physicsClientId=self.client
            )
        try:
            yield
        finally:
            if hidden:
                x, y, yaw = self.local.pose
                p.resetBasePositionAndOrientation(
                    self.local_uid,
                    [x, y, 0.0],
                    list(quat_from_yaw(yaw)),
                    physicsClientId=self.client,
                )

    def first_hits(
        self, starts: Sequence[Sequence[float]], ends: Sequence[Sequence[float]]
    ) -> list[int]:
        """For judges: the link-level segmentation value (`link_segment`) of what each ray
        from `starts[i]` to `ends[i]` hits first now (collision shapes), -1 for nothing; the
        local robot is out of the way, as in `render_from`."""
        if not starts:
            return []
        hits: list[int] = []
        size = p.MAX_RAY_INTERSECTION_BATCH_SIZE - 1
        with self._local_robot_aside():
            for i in range(0, len(starts), size):
                batch = p.rayTestBatch(
                    [[float(v) for v in a] for a in starts[i : i + size]],
                    [[float(v) for v in b] for b in ends[i : i + size]],
                    physicsClientId=self.client,
                )
                hits += [-1 if uid < 0 else link_segment(uid, link) for uid, link, *_ in batch]
        return hits

    def save_state(self) -> int:
        """A snapshot of every body's pose now, for a judge to render this instant again
        later (`restore_state`); the Python-side state (time, drivers) is not in it."""
        state: int = p.saveState(physicsClientId=self.client)
        return state

    def restore_state(self, state: int) -> None:
        """Put every body back where `save_state` found it (for renders after the fact:
        the episode does not go on from here)."""
        p.restoreState(stateId=state, physicsClientId=self.client)

    def finger_segments(self) -> tuple[int, ...]:
        """The link-level segmentation values of the gripper's fingers (`render(links=True)`):
        the only parts of the robot that may cross what it holds without hiding it."""
        return tuple(
            link_segment(self.robot_uid, self._joint[name]) for name in ("finger_a", "finger_b")
        )

    def gripper_segments(self) -> tuple[int, ...]:
        """The link-level segmentation values of the end effector: the palm and the fingers
        (`render(links=True)`), for judges of the task mode's close view."""
        return (link_segment(self.robot_uid, self._palm), *self.finger_segments())

    def worker_state(self) -> WorkerState:
        w = self.worker
        return WorkerState(
            stamp=self.time,
            pose=(float(w.pose[0]), float(w.pose[1]), float(w.pose[2])),
            velocity=self._world_velocity(w),
            arm=[float(q) for q in self.arm],
            gripper=float(self.gripper),
            holding=self.grasp is not None,
            deadman_stopped=w.stopped,
            rejected_commands=self.rejected_commands,
        )

    def local_odometry(self, monitor: str | None = None) -> LocalOdometry:
        """Local monitor `monitor`'s odometry (default: the first's)."""
        b = self.bases[monitor or self.monitors[0]]
        return LocalOdometry(
            stamp=self.time,
            pose=(float(b.pose[0]), float(b.pose[1]), float(b.pose[2])),
            velocity=self._world_velocity(b),
            deadman_stopped=b.stopped,
        )

    @staticmethod
    def _world_velocity(b: _Base) -> tuple[float, float, float]:
        c, s = math.cos(b.pose[2]), math.sin(b.pose[2])
        vx, vy, wz = b.velocity
        return (float(c * vx - s * vy), float(s * vx + c * vy), float(wz))

    def contacts(self) -> list[int]:
        return sorted(self._contacts)

    def grasped(self) -> list[int]:
        return [] if self.grasp is None else [self.grasp.object_id]

    def _judge_view(self) -> JudgeInput:
        return JudgeInput(
            positions={o.id: self.object_pose(o)[:3, 3] for o in self.objects},
            robot_xy=(float(self.worker.pose[0]), float(self.worker.pose[1])),
            contacts=self.contacts(),
            grasped=self.grasped(),
        )

    def truth_objects(self) -> list[TruthObject]:
        out = []
        segs = self._last_seg
        stats = {name: _mask_stats(seg) for name, seg in segs.items()}
        for obj in self.objects:
            T = self.object_pose(obj)
            lin, _ = p.getBaseVelocity(obj.uid, physicsClientId=self.client)
            boxes: dict[str, Box2] = {}
            visible: dict[str, int] = {}
            for name, st in stats.items():
                if obj.uid in st:
                    box, count = st[obj.uid]
                    boxes[name] = box
                    visible[name] = count
            out.append(
                TruthObject(
                    id=obj.id,
                    cls=obj.cls,
                    learned=is_learned(obj.cls),
                    position=(float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                    yaw=float(yaw_from_quat(quat_from_rotation(T[:3, :3]))),
                    velocity=(float(lin[0]), float(lin[1]), float(lin[2])),
                    size=obj.size,
                    boxes=boxes,
                    mask_ids=dict.fromkeys(segs, obj.uid),
                    visible_px=visible,
                )
            )
        return out

    def truth(self) -> SimTruth:
        objects = self.truth_objects()
        stats = {name: _mask_stats(seg) for name, seg in self._last_seg.items()}
        robot_boxes = {n: st[self.robot_uid][0] for n, st in stats.items() if self.robot_uid in st}
        local_boxes = {n: st[self.local_uid][0] for n, st in stats.items() if self.local_uid in st}
        w = self.worker
        pose = (float(w.pose[0]), float(w.pose[1]), float(w.pose[2]))
        targets = self.target_ids()
        grasped = self.grasped()
        task = self.layout.task
        panel = reference_panel(
            objects,
            pose,
            (float(w.velocity[0]), float(w.velocity[2])),
            arm_point=tuple(float(v) for v in self.grasp_point()),
            target_id=self.layout.object_id(task.target) if task.target else None,
            destination_id=self.layout.object_id(task.destination) if task.destination else None,
            grasped_ids=grasped,
            geometry=self.roi_geometry,
        )
        lp = self.local.pose
        return SimTruth(
            stamp=self.time,
            scenario=self.layout.scenario,
            episode=self.episode,
            situation=self.layout.situation,
            objects=objects,
            robot_pose=pose,
            robot_velocity=self._world_velocity(w),
            robot_boxes=robot_boxes,
            robot_mask_ids=dict.fromkeys(self._last_seg, self.robot_uid),
            contacts=self.contacts(),
            grasped=grasped,
            reference_roi=panel["task"],  # what the local view is judged on (DESIGN §8)
            target_ids=targets,
            reference_panel=panel,
            local_pose=(float(lp[0]), float(lp[1]), float(lp[2])),
            episode_done=self.judge.done,
            episode_success=self.judge.success,
            local_boxes=local_boxes,
            local_mask_ids=dict.fromkeys(self._last_seg, self.local_uid)
            if self.local_uid >= 0
            else {},
            monitor_poses={
                name: (float(b.pose[0]), float(b.pose[1]), float(b.pose[2]))
                for name, b in self.bases.items()
            },
        )

    def target_ids(self) -> list[int]:
        task = self.layout.task
        ids = []
        for name in (task.target, task.destination):
            if name:
                ids.append(self.layout.object_id(name))
        return ids


def _mask_stats(seg: np.ndarray) -> dict[int, tuple[Box2, int]]:
    """Per segmentation value: 2-D box (x0, y0, x1, y1; x1, y1 exclusive) and pixel count."""
    out: dict[int, tuple[Box2, int]] = {}
    flat = seg.reshape(-1)
    valid = flat >= 0
    if not valid.any():
        return out
    ids, counts = np.unique(flat[valid], return_counts=True)
    w = seg.shape[1]
    for uid, count in zip(ids.tolist(), counts.tolist(), strict=True):
        idx = np.flatnonzero(flat == uid)
        rows, cols = idx // w, idx % w
        box = (float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1))
        out[int(uid)] = (box, int(count))
    return out
