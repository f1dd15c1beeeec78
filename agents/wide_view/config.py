"""Settings of the wide-view monitor, read once at start (STYLE: configuration is typed)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from agents.relations.params import RelationParams
from agents.wide_view.task_mode import TaskModeParams

if TYPE_CHECKING:
    from team.config import TeamConfig


@dataclass(frozen=True, slots=True)
class WideViewConfig:
    # Where the classifier, the robot detector and the situation model live.
    model_dir: str = "models"
    # A warning is valid this long (wall clock) after its frame; then receivers say stale.
    warning_valid_s: float = 0.5
    # Without a camera frame for this long (wall clock) the wide view publishes `stale`.
    frame_timeout_s: float = 0.5
    # Torch threads for the networks: one core per agent leaves the others to the team.
    torch_threads: int = 1
    # The gestalt relations, DESIGN §5 ([agents.wide_view.settings.relations]): the tool
    # names and the constants; the local view judges with the same ones.
    relations: RelationParams = field(default_factory=RelationParams)
    # The task mode, DESIGN §7 ([agents.wide_view.settings.task]): when the robot drives,
    # approaches, manipulates, grasps, releases, from the wide view's own perception.
    task: TaskModeParams = field(default_factory=TaskModeParams)

    def __post_init__(self) -> None:
        for name in ("warning_valid_s", "frame_timeout_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if not 1 <= self.torch_threads <= 64:
            raise ValueError("torch_threads must be within 1..64")

    def check_start(self, team: TeamConfig) -> None:
        """Before anything starts: the networks and the situation model are there."""
        from agents.model_files import check_model_files

        check_model_files(self.model_dir, ("classifier", "detector"), situation=True)
