"""Settings of the wide-view monitor, read once at start (STYLE: configuration is typed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from team.config import TeamConfig


@dataclass(frozen=True, slots=True)
class WideViewConfig:
    # Where the classifier, the robot detector and the situation model live.
    model_dir: str = "models"
    # What the working robot's end effector handles (DESIGN §5, E_s); the best match counts.
    tool_names: tuple[str, ...] = ("pipe",)
    # A warning is valid this long (wall clock) after its frame; then receivers say stale.
    warning_valid_s: float = 0.5
    # Without a camera frame for this long (wall clock) the wide view publishes `stale`.
    frame_timeout_s: float = 0.5
    # Torch threads for the networks: one core per agent leaves the others to the team.
    torch_threads: int = 1
    # DESIGN §5 defaults, overridable for experiments.
    delta: float = 0.25
    v_min: float = 0.05
    eps_cf: float = 0.05
    d_max: float = 3.5
    lambda_g: float = 0.7
    lam: float = 0.75

    def __post_init__(self) -> None:
        if not self.tool_names:
            raise ValueError("tool_names must name at least one tool")
        for name in ("warning_valid_s", "frame_timeout_s", "d_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if not 1 <= self.torch_threads <= 64:
            raise ValueError("torch_threads must be within 1..64")
        for name in ("lambda_g", "lam"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be within [0, 1]")

    def check_start(self, team: TeamConfig) -> None:
        """Before anything starts: the networks and the situation model are there."""
        from agents.model_files import check_model_files

        check_model_files(self.model_dir, ("classifier", "detector"), situation=True)
