"""Every message the team exchanges, declared once (DESIGN §2).

Units: metres, radians, seconds; `stamp` is sim time (the camera's capture time
for frames), `sent_wall` the sender's wall clock (time.time()) for latency.
Poses are planar (x, y, yaw) unless a 4x4 matrix is named. Camera poses are
world_T_camera in the OpenCV optical convention (x right, y down, z forward).
A frame's depth is metres along the optical axis, 0 where the sensor has no
return (beyond range or too close).

Decoding (team.codec) rejects wrong types, missing fields, NaN where a number
must be finite, wrong shapes and unknown versions. Adding a field with a
default keeps the version; renaming, removing or changing a field's meaning
bumps it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Annotated, Literal

import numpy as np

from team.codec import ArraySpec, message

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Pose2 = tuple[float, float, float]  # x, y, yaw
Box2 = tuple[float, float, float, float]  # x0, y0, x1, y1 in pixels

Matrix3 = Annotated[np.ndarray, ArraySpec("float64", (3, 3))]
Matrix4 = Annotated[np.ndarray, ArraySpec("float64", (4, 4))]
RgbImage = Annotated[np.ndarray, ArraySpec("uint8", (None, None, 3), max_elements=4096 * 4096 * 3)]
# NaN is allowed in depth so a real driver's "no return" can pass; perception masks it.
DepthImage = Annotated[
    np.ndarray, ArraySpec("float32", (None, None), max_elements=4096 * 4096, allow_nonfinite=True)
]

MAX_IMAGE_SIDE = 4096


class Situation(StrEnum):
    TRANSPORTATION = "transportation"
    AVOIDANCE = "avoidance"
    COLLISION = "collision"


class TaskMode(StrEnum):
    """What the working robot is doing, as the wide view sees it (DESIGN §7, task mode)."""

    NAVIGATION = "navigation"  # driving, turning, or standing idle
    APPROACH = "approach"  # the last slow stretch to an object it will work on
    MANIPULATION = "manipulation"  # the base stands while the arm works at an object
    GRASP = "grasp"  # the gripper rests at an object it does not hold yet
    RELEASE = "release"  # the gripper rests where it sets down what it holds

    @property
    def manipulating(self) -> bool:
        """The modes in which the main monitor frames the end effector (the close view)."""
        return self in (TaskMode.MANIPULATION, TaskMode.GRASP, TaskMode.RELEASE)


class WarningLevel(StrEnum):
    GREEN = "green"
    YELLOW = "yellow"
    RED = "red"
    STALE = "stale"


# --- simulator ---------------------------------------------------------------


@message("sim_clock", 1)
@dataclass(frozen=True, slots=True)
class SimClock:
    stamp: float
    step: int
    real_time_factor: float
    scenario: str = ""
    episode: int = 0


@message("rgbd_frame", 1)
@dataclass(frozen=True, slots=True)
class RgbdFrame:
    camera: str
    stamp: float
    seq: int
    K: Matrix3
    world_T_camera: Matrix4
    rgb: RgbImage
    depth: DepthImage
    depth_range: Vec2 = (0.5, 3.5)
    sent_wall: float = 0.0

    def __post_init__(self) -> None:
        h, w = self.depth.shape
        if self.rgb.shape[:2] != (h, w):
            raise ValueError(f"rgb {self.rgb.shape[:2]} and depth {(h, w)} sizes differ")
        if not (0 < h <= MAX_IMAGE_SIDE and 0 < w <= MAX_IMAGE_SIDE):
            raise ValueError(f"image size {w}x{h} out of range")

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])


@dataclass(frozen=True, slots=True)
class TruthObject:
    id: int
    cls: str  # the object's class name; "robot" is never used here
    learned: bool  # False for shapes the classifier never saw
    position: Vec3
    yaw: float
    velocity: Vec3
    size: Vec3
    boxes: dict[str, Box2] = field(default_factory=dict)  # camera -> 2-D box, if in view
    mask_ids: dict[str, int] = field(default_factory=dict)  # camera -> segmentation value
    visible_px: dict[str, int] = field(default_factory=dict)  # camera -> visible pixels


@message("sim_truth", 1)
@dataclass(frozen=True, slots=True)
class SimTruth:
    """Ground truth for evaluation and the console only; monitors never read it."""

    stamp: float
    scenario: str
    episode: int
    situation: Situation
    objects: list[TruthObject]
    robot_pose: Pose2
    robot_velocity: Vec3  # vx, vy, wz in world
    robot_boxes: dict[str, Box2]
    robot_mask_ids: dict[str, int]
    contacts: list[int]  # object ids touching the working robot
    grasped: list[int]  # object ids attached to the gripper
    reference_roi: list[int]  # the panel's `task` annotator, the local view's reference
    target_ids: list[int] = field(default_factory=list)
    local_pose: Pose2 = (0.0, 0.0, 0.0)
    episode_done: bool = False
    episode_success: bool = False  # the scenario's end condition was met (not a time-out)
    local_boxes: dict[str, Box2] = field(default_factory=dict)  # camera -> the local robot's box
    local_mask_ids: dict[str, int] = field(default_factory=dict)  # camera -> its segmentation value
    # DESIGN §8's panel of reference annotators: name (near, task, plan) -> object ids.
    reference_panel: dict[str, list[int]] = field(default_factory=dict)
    # Every local monitor's base pose, by its name (DESIGN §2); `local_pose` is the first's.
    monitor_poses: dict[str, Pose2] = field(default_factory=dict)


# --- working robot -----------------------------------------------------------


@message("worker_cmd", 1)
@dataclass(frozen=True, slots=True)
class WorkerCommand:
    """Base twist (body frame), arm joint position targets, gripper closure."""

    seq: int
    sent_wall: float
    linear: float  # m/s forward
    angular: float  # rad/s about z
    arm: list[float]  # joint position targets, rad; empty keeps the arm where it is
    gripper: float  # 0 open .. 1 closed
    source: str = "operator"


@message("worker_state", 1)
@dataclass(frozen=True, slots=True)
class WorkerState:
    stamp: float
    pose: Pose2
    velocity: Vec3  # vx, vy, wz in world
    arm: list[float]
    gripper: float
    holding: bool
    deadman_stopped: bool
    rejected_commands: int = 0


# --- local robot -------------------------------------------------------------


@message("local_base_cmd", 1)
@dataclass(frozen=True, slots=True)
class LocalBaseCommand:
    """Either a body twist (vx, vy, wz) or the three wheel speeds (rad/s)."""

    seq: int
    sent_wall: float
    mode: Literal["twist", "wheels"]
    twist: Vec3 = (0.0, 0.0, 0.0)
    wheels: Vec3 = (0.0, 0.0, 0.0)
    source: str = "local_view"


@message("local_odom", 1)
@dataclass(frozen=True, slots=True)
class LocalOdometry:
    stamp: float
    pose: Pose2
    velocity: Vec3  # vx, vy, wz in world
    deadman_stopped: bool = False


@message("local_override", 1)
@dataclass(frozen=True, slots=True)
class LocalOverride:
    """The operator takes the local robot for `lease_s` seconds from `sent_wall`."""

    seq: int
    sent_wall: float
    lease_s: float
    twist: Vec3
    release: bool = False
    operator: str = "operator"


# --- wide view ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class NameProbability:
    name: str
    probability: float


@dataclass(frozen=True, slots=True)
class TrackedObject:
    id: int
    names: list[NameProbability]  # top-k, best first; "unknown" for open-set rejects
    position: Vec3
    velocity: Vec3
    size: Vec3
    box: Box2
    source: Literal["wide", "local", "both"] = "wide"

    @property
    def name(self) -> str:
        return self.names[0].name if self.names else "unknown"


@dataclass(frozen=True, slots=True)
class RobotTrack:
    position: Vec3
    velocity: Vec3
    box: Box2
    confidence: float


@message("wide_objects", 1)
@dataclass(frozen=True, slots=True)
class WideObjects:
    stamp: float
    frame_seq: int
    objects: list[TrackedObject]
    robot: RobotTrack | None
    frame_sent_wall: float = 0.0


@dataclass(frozen=True, slots=True)
class RelationEntry:
    id: int
    name: str
    common_fate: bool
    proximity: float  # D
    continuity: float  # Φ
    geometric: float  # E_g
    semantic: float  # E_s
    value: float  # E


@message("wide_relations", 1)
@dataclass(frozen=True, slots=True)
class Relations:
    stamp: float
    frame_seq: int
    threshold: float
    entries: list[RelationEntry]


@dataclass(frozen=True, slots=True)
class RoiMember:
    id: int
    name: str
    position: Vec3
    size: Vec3
    relation: RelationEntry


@dataclass(frozen=True, slots=True)
class RoiOther:
    id: int
    value: float


@message("roi_proposal", 1)
@dataclass(frozen=True, slots=True)
class RoiProposal:
    roi_seq: int
    stamp: float
    threshold: float
    members: list[RoiMember]
    others: list[RoiOther]
    robot: RobotTrack | None = None
    sent_wall: float = 0.0


@dataclass(frozen=True, slots=True)
class MergedMember:
    id: int  # wide-view id where the wide view has it; local ids are offset (see local_view)
    name: str
    position: Vec3
    size: Vec3
    value: float
    source: Literal["both", "wide", "local"]


@message("merged_roi", 1)
@dataclass(frozen=True, slots=True)
class MergedRoi:
    based_on: int  # the roi_seq merged; -1 when running on its own ROI
    stamp: float
    threshold: float
    members: list[MergedMember]
    mode: Literal["merged", "own_roi", "override"]
    sent_wall: float = 0.0


@dataclass(frozen=True, slots=True)
class TaskObject:
    """An object the working robot works on: what it holds, or what it works at."""

    id: int  # the wide view's track id (P/wide/objects)
    role: Literal["held", "target"]
    position: Vec3
    size: Vec3


@message("wide_task", 1)
@dataclass(frozen=True, slots=True)
class TaskEstimate:
    """The working robot's task mode from the wide view's own perception (P/wide/task)."""

    stamp: float
    frame_seq: int
    mode: TaskMode
    since: float  # sim time the mode began
    end_effector: Vec3 | None  # the gripper, world; None when the wide view cannot tell
    objects: list[TaskObject]
    robot: Vec3 | None = None  # the base's floor centre, world
    sent_wall: float = 0.0


# --- situation and warning -------------------------------------------------


@dataclass(frozen=True, slots=True)
class SituationEntry:
    id: int
    name: str
    sentence: str
    theta: dict[str, float]  # situation value -> probability


@message("wide_situation", 1)
@dataclass(frozen=True, slots=True)
class SituationReport:
    stamp: float
    frame_seq: int
    entries: list[SituationEntry]


@dataclass(frozen=True, slots=True)
class DangerousObject:
    id: int
    name: str
    theta_collision: float
    sentence: str
    # s until the robot reaches the object's face at the present closing speed, as the wide
    # view estimates it; None when the robot is not closing in on it
    time_to_contact: float | None = None


@message("warning", 1)
@dataclass(frozen=True, slots=True)
class DangerWarning:
    stamp: float
    level: WarningLevel
    theta_danger: float
    dangerous: list[DangerousObject]
    sentence: str
    expires_wall: float  # after this wall-clock time without a newer warning: stale
    frame_sent_wall: float = 0.0
    sent_wall: float = 0.0


# --- local view ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ViewCandidate:
    pose: Pose2
    score: float
    breakdown: dict[str, float]


@message("local_viewpoint", 1)
@dataclass(frozen=True, slots=True)
class Viewpoint:
    stamp: float
    mode: Literal["auto", "own_roi", "override", "idle"]
    target: Pose2
    score: float
    breakdown: dict[str, float]
    candidates: list[ViewCandidate]


@message("coverage", 1)
@dataclass(frozen=True, slots=True)
class Coverage:
    """What local monitor `monitor` undertakes to show (DESIGN §7, several local monitors):
    the ROI members (wide-view ids of proposal `based_on`) and the base pose it goes to, until
    `expires_wall`; its teammates re-cover what it showed once that passes unrenewed."""

    monitor: str
    stamp: float  # sim time of the odometry it was decided on
    based_on: int  # the roi_seq whose members it names; -1 when none
    members: list[int]
    target: Pose2  # where its base goes to show them
    pose: Pose2  # where its base stands now
    expires_wall: float  # wall clock; after it, what it undertook is nobody's
    main: bool = False  # the operator's main view
    sent_wall: float = 0.0


# --- presence --------------------------------------------------------------------


@message("agent_status", 1)
@dataclass(frozen=True, slots=True)
class AgentStatus:
    name: str
    kind: str
    host: str
    pid: int
    version: str
    state: str  # starting / running / stopping
    uptime_s: float
    rates_hz: dict[str, float]  # key -> messages per second, in and out
    counters: dict[str, int]  # received, published, dropped_<reason>, ...
    sections_ms: dict[str, float]  # loop section -> mean ms over the last second
    info: dict[str, str] = field(default_factory=dict)  # agent-specific: ROI, level, mode


# A probe message for bus benchmarks and the test team's small agents.
@message("probe", 1)
@dataclass(frozen=True, slots=True)
class Probe:
    seq: int
    sent_wall: float
    payload: bytes
    note: str = ""
