"""Settings of the local-view monitor, read once at start (STYLE: configuration is typed).

The viewpoint's and the relations' settings nest as the code does
([agents.local_view.settings.viewpoint], [...relations]), each with its one default in
its own class. The robot's geometry defaults are the simulated local robot's; a real one
sets its own.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from agents.local_view.kinematics import OmniGeometry
from agents.local_view.merge import MergeParams
from agents.local_view.motion import MotionParams
from agents.local_view.viewpoint import COMPONENTS, CameraModel, ViewpointParams
from agents.relations.params import RelationParams

if TYPE_CHECKING:
    from team.config import TeamConfig


@dataclass(frozen=True, slots=True)
class LocalViewConfig:
    # Control ticks per second: viewpoint, motion and commands run at this rate.
    rate_hz: float = 20.0
    # Run the shared perception on the local camera (needs the trained models); off, the
    # local view works from the wide view's proposal alone and cannot add hidden objects.
    own_perception: bool = True
    # Where the classifier and the robot detector live (relative to the repository).
    model_dir: str = "models"
    # Torch threads for the networks: one core per agent leaves the others to the team.
    torch_threads: int = 1

    # --- relations, DESIGN §5 ([agents.local_view.settings.relations]) -----------------
    # The same defaults as the wide view's, so both judge alike.
    relations: RelationParams = field(default_factory=RelationParams)

    # --- ROI protocol, DESIGN §7 ------------------------------------------------------
    # Without a proposal for this long (s, wall clock) the local view runs on its own ROI.
    proposal_timeout_s: float = 1.0
    # A wide and a local object farther apart than this (m, on the floor) are two objects.
    association_gate_m: float = 0.3
    # Own objects older than this (s, wall clock; the camera stopped) are forgotten.
    local_objects_timeout_s: float = 1.0
    # Wide-view objects and the robot track older than this (s, wall clock) are forgotten.
    wide_objects_timeout_s: float = 1.0
    # Late joiner: how long to wait for the wide view's answer to "the latest proposal?",
    # and how often to ask again while no proposal is fresh.
    query_timeout_s: float = 1.0
    query_retry_s: float = 2.0

    # --- the working robot, as far as the local view must keep clear of it --------------
    # Circle kept clear of (m): the 0.6 m x 0.4 m cart and its arm's reach (the gripper
    # carries up to 0.63 m ahead of the cart's centre), whatever the robot's heading; the
    # detector gives a position, not a heading.
    robot_radius: float = 0.65
    # Circle that hides what lies behind it (m): the cart's half diagonal.
    robot_body_radius: float = 0.36
    # Height (m) below which the robot hides what lies behind it: the arm reaches ~0.9 m.
    robot_height: float = 0.9

    # --- viewpoint, DESIGN §7 ([agents.local_view.settings.viewpoint]) -----------------
    # Candidates, their score and the choice among them. Its safety_distance_m and
    # base_radius are not set here: they come from the safety settings below.
    viewpoint: ViewpointParams = field(default_factory=ViewpointParams)
    # Objects within watch_gap_m of the robot's way over the next watch_horizon_s (at its
    # velocity) may join the ROI soon (the reference ROI looks 2 s ahead); views that frame
    # them too score `anticipation`. 0 s: none watched.
    watch_horizon_s: float = 4.0
    watch_gap_m: float = 0.3
    # The viewpoint follows an ROI member only once it has been one this long (s), and keeps
    # following one that left for member_leave_s: an ROI that flickers moves nothing.
    member_join_s: float = 0.3
    member_leave_s: float = 0.5
    # The viewpoint is chosen again this often (s; 0: every tick) and whenever the ROI's
    # members change; in between the last choice follows the ROI. 0: a choice costs a few
    # ms, and choosing less often saw less (docs/tuning.md).
    viewpoint_period_s: float = 0.0

    # --- safety and motion ------------------------------------------------------------
    # On its way to a target the base goes round the ROI's centroid at this distance (m):
    # nearer, the ROI does not fit the image (the candidate rings start at 1.5 m). 0: off.
    roi_keep_away_m: float = 1.3
    # Free distance kept between the local robot's footprint and any object's or the robot's.
    safety_distance_m: float = 0.3
    # Grown onto every object's circle for the safety distance (m): what perception may miss
    # of an object, a thin end cut away or a piece not tracked (a wrench split in three
    # brought the base to 0.275 m of its true outline in `team eval viewpoint`).
    obstacle_margin_m: float = 0.05
    # The local robot's footprint circle (m).
    footprint_radius: float = 0.18
    # Planar speed, acceleration, jerk limits (m/s, m/s², m/s³) and the yaw's (rad/s...).
    max_speed: float = 0.5
    max_acceleration: float = 0.8
    max_jerk: float = 3.0
    max_yaw_rate: float = 1.5
    max_yaw_acceleration: float = 3.0
    max_yaw_jerk: float = 12.0
    max_wheel_speed: float = 25.0  # rad/s
    # What P/local/base/cmd carries: the three wheel speeds, or the body twist.
    command_mode: Literal["wheels", "twist"] = "wheels"
    # The safety filter also clamps the operator's commands during an override.
    override_keeps_safety: bool = True
    # The longest lease an operator gets, whatever it asks for (s).
    max_lease_s: float = 5.0

    # --- omni base: three wheels 120° apart ------------------------------------------
    wheel_radius: float = 0.05
    wheel_base: float = 0.16  # centre to wheel, m
    wheel_angles_deg: tuple[float, float, float] = (60.0, 180.0, -60.0)

    # --- camera (refreshed from each frame's K and pose) -----------------------------
    camera_hfov_deg: float = 58.0
    camera_vfov_deg: float = 45.14
    camera_height_m: float = 0.88
    camera_pitch_deg: float = 20.0
    camera_forward_m: float = 0.05
    depth_range: tuple[float, float] = (0.5, 3.5)

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 200:
            raise ValueError("rate_hz must be within (0, 200]")
        if not 1 <= self.torch_threads <= 64:
            raise ValueError("torch_threads must be within 1..64")
        positive = (
            "proposal_timeout_s",
            "association_gate_m",
            "local_objects_timeout_s",
            "wide_objects_timeout_s",
            "query_timeout_s",
            "query_retry_s",
            "robot_radius",
            "robot_body_radius",
            "robot_height",
            "safety_distance_m",
            "footprint_radius",
            "max_lease_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not (math.isfinite(self.obstacle_margin_m) and 0 <= self.obstacle_margin_m <= 0.5):
            raise ValueError(
                f"obstacle_margin_m must be within [0, 0.5], got {self.obstacle_margin_m!r}"
            )
        if not (math.isfinite(self.roi_keep_away_m) and 0 <= self.roi_keep_away_m <= 5.0):
            raise ValueError(
                f"roi_keep_away_m must be within [0, 5] m, got {self.roi_keep_away_m!r}"
            )
        if not (math.isfinite(self.viewpoint_period_s) and self.viewpoint_period_s >= 0):
            raise ValueError(f"viewpoint_period_s must be >= 0, got {self.viewpoint_period_s!r}")
        if not (math.isfinite(self.watch_horizon_s) and 0 <= self.watch_horizon_s <= 10.0):
            raise ValueError(
                f"watch_horizon_s must be within [0, 10] s, got {self.watch_horizon_s!r}"
            )
        if not (math.isfinite(self.watch_gap_m) and 0 <= self.watch_gap_m <= 2.0):
            raise ValueError(f"watch_gap_m must be within [0, 2] m, got {self.watch_gap_m!r}")
        if set(self.viewpoint.weights) != set(COMPONENTS):
            raise ValueError(f"viewpoint.weights must name exactly {', '.join(COMPONENTS)}")
        defaults = ViewpointParams()
        for shared in ("safety_distance_m", "base_radius"):
            if getattr(self.viewpoint, shared) != getattr(defaults, shared):
                raise ValueError(
                    f"viewpoint.{shared} follows the safety settings: set safety_distance_m, "
                    "obstacle_margin_m and footprint_radius instead"
                )
        # Build every part once so that a bad value fails here, at start-up, with its reason.
        self.merge_params()
        self.viewpoint_params()
        self.motion_params()
        self.geometry()
        self.camera()

    def check_start(self, team: TeamConfig) -> None:
        """Before anything starts: the networks its own perception loads are there."""
        if self.own_perception:
            from agents.model_files import check_model_files

            check_model_files(self.model_dir, ("classifier", "detector"))

    def merge_params(self) -> MergeParams:
        return MergeParams(
            gate_m=self.association_gate_m, proposal_timeout_s=self.proposal_timeout_s
        )

    def viewpoint_params(self) -> ViewpointParams:
        """The viewpoint's settings with the local robot's footprint and safety distance."""
        return dataclasses.replace(
            self.viewpoint,
            # a viewpoint the motion's margin forbids would be chosen and never reached
            safety_distance_m=self.safety_distance_m + self.obstacle_margin_m,
            base_radius=self.footprint_radius,
        )

    def motion_params(self) -> MotionParams:
        return MotionParams(
            dt=1.0 / self.rate_hz,
            max_velocity=(self.max_speed, self.max_speed, self.max_yaw_rate),
            max_acceleration=(
                self.max_acceleration,
                self.max_acceleration,
                self.max_yaw_acceleration,
            ),
            max_jerk=(self.max_jerk, self.max_jerk, self.max_yaw_jerk),
            safety_distance_m=self.safety_distance_m,
            base_radius=self.footprint_radius,
            max_wheel_speed=self.max_wheel_speed,
        )

    def geometry(self) -> OmniGeometry:
        a, b, c = (math.radians(v) for v in self.wheel_angles_deg)
        return OmniGeometry(
            wheel_radius=self.wheel_radius, base_radius=self.wheel_base, wheel_angles=(a, b, c)
        )

    def camera(self) -> CameraModel:
        return CameraModel(
            hfov=math.radians(self.camera_hfov_deg),
            vfov=math.radians(self.camera_vfov_deg),
            height=self.camera_height_m,
            pitch=math.radians(self.camera_pitch_deg),
            forward=self.camera_forward_m,
            depth_range=self.depth_range,
        )
