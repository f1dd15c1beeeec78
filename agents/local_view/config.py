"""Settings of the local-view monitor, read once at start (STYLE: configuration is typed).

Each part's settings nest as the code does, each field with its one default in the class
that uses it: `[agents.local_view.settings.relations]`, `.merge`, `.viewpoint`, `.safety`,
`.robot`, `.motion`, `.base`, `.camera`, `.override`, `.coverage`. The safety section is
handed to both the viewpoint and the motion, so a view is chosen only where the base may
go. The robot's geometry defaults are the simulated local robot's; a real one sets its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from agents.local_view.close_view import CloseViewParams
from agents.local_view.coverage import CoverageParams
from agents.local_view.kinematics import OmniGeometry
from agents.local_view.merge import MergeParams
from agents.local_view.motion import MotionParams
from agents.local_view.override import OverrideParams
from agents.local_view.safety import SafetyParams, WorkingRobotParams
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
    # While the camera stands, its own perception runs at most this often and only on
    # frames that changed, and at least every own_perception_refresh_s (s); moving, on every
    # frame. The networks are most of the local view's CPU.
    own_perception_standing_hz: float = 5.0
    own_perception_refresh_s: float = 1.0
    # Where the classifier and the robot detector live (relative to the repository).
    model_dir: str = "models"
    # Torch threads for the networks: one core per agent leaves the others to the team.
    torch_threads: int = 1
    # What P/local/base/cmd carries: the three wheel speeds, or the body twist.
    command_mode: Literal["wheels", "twist"] = "wheels"

    # DESIGN §5, the same defaults as the wide view's, so both judge alike.
    relations: RelationParams = field(default_factory=RelationParams)
    # DESIGN §7: the ROI protocol and the merge.
    merge: MergeParams = field(default_factory=MergeParams)
    # DESIGN §7: candidates, their score and the choice among them.
    viewpoint: ViewpointParams = field(default_factory=ViewpointParams)
    # What the base keeps clear of (the viewpoint's and the motion's), and the working robot
    # as far as the local view must keep clear of it.
    safety: SafetyParams = field(default_factory=SafetyParams)
    robot: WorkingRobotParams = field(default_factory=WorkingRobotParams)
    # Jerk-limited motion and the omni base it drives.
    motion: MotionParams = field(default_factory=MotionParams)
    base: OmniGeometry = field(default_factory=OmniGeometry)
    # The camera until the first frame's K and pose refresh it.
    camera: CameraModel = field(default_factory=CameraModel)
    # The operator's override lease.
    override: OverrideParams = field(default_factory=OverrideParams)
    # DESIGN §7, several local monitors: how they share the ROI out (coverage.py).
    coverage: CoverageParams = field(default_factory=CoverageParams)
    # DESIGN §7, task mode: the main monitor's close view while the robot works.
    close_view: CloseViewParams = field(default_factory=CloseViewParams)

    # --- how the viewpoint follows the ROI ----------------------------------------------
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

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 200:
            raise ValueError("rate_hz must be within (0, 200]")
        for name in ("own_perception_standing_hz", "own_perception_refresh_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not 1 <= self.torch_threads <= 64:
            raise ValueError("torch_threads must be within 1..64")
        if not (math.isfinite(self.viewpoint_period_s) and self.viewpoint_period_s >= 0):
            raise ValueError(f"viewpoint_period_s must be >= 0, got {self.viewpoint_period_s!r}")
        if not (math.isfinite(self.watch_horizon_s) and 0 <= self.watch_horizon_s <= 10.0):
            raise ValueError(
                f"watch_horizon_s must be within [0, 10] s, got {self.watch_horizon_s!r}"
            )
        if not (math.isfinite(self.watch_gap_m) and 0 <= self.watch_gap_m <= 2.0):
            raise ValueError(f"watch_gap_m must be within [0, 2] m, got {self.watch_gap_m!r}")
        for name in ("member_join_s", "member_leave_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        if set(self.viewpoint.weights) != set(COMPONENTS):
            raise ValueError(f"viewpoint.weights must name exactly {', '.join(COMPONENTS)}")
        # The motion's gains hold only at this control rate: fail here, at start-up.
        self.motion.check_rate(self.dt)

    @property
    def dt(self) -> float:
        """One control tick (s)."""
        return 1.0 / self.rate_hz

    def check_start(self, team: TeamConfig) -> None:
        """Before anything starts: the networks its own perception loads are there."""
        if self.own_perception:
            from agents.model_files import check_model_files

            check_model_files(self.model_dir, ("classifier", "detector"))
