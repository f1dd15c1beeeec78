"""A resolved site layout: what the site builds, with every random choice made.

Scenarios (scenario.py) and the training data step (dataset.py) both produce a
`Layout`; the `Site` builds exactly what it says. A layout is a pure value, so
the scripted operator can compute the same one from the scenario and seed as
the simulator does (a person who knows the site).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from team.messages import Pose2, Situation

Rgb = tuple[float, float, float]

# The floor area every layout keeps to: what the wide-view camera sees whole at its
# mount (camera.py, WIDE_HEIGHT; see test_camera_geometry), half-extents in m.
SITE_HALF_X = 1.3
SITE_HALF_Y = 1.5
TaskKind = Literal["transport", "peg", "reach_goal", "collide", "none"]


@dataclass(frozen=True, slots=True)
class PlacedObject:
    name: str  # unique in the layout; the scenario's plan refers to objects by name
    cls: str  # catalog class (learned or unlearned)
    position: tuple[float, float]  # footprint centre on the floor
    yaw: float
    colour: Rgb
    scale: float = 1.0  # size factor on the class's own randomised size
    shape_seed: int = 0  # varies the shape within its class (lengths, pieces, mesh)
    upright: bool = False  # pencils: standing on end instead of lying


@dataclass(frozen=True, slots=True)
class Task:
    """What the episode is for, and how the simulator judges its end."""

    kind: TaskKind = "none"
    target: str = ""  # object the robot handles (transport, peg) or drives into (collide)
    destination: str = ""  # object it brings the target to
    goal: tuple[float, float] | None = None  # reach_goal: where the robot must arrive
    goal_radius: float = 0.6  # m: target within this of the destination, robot of the goal
    settle_s: float = 1.0  # s the end condition must hold (or run on after contact)
    time_limit_s: float = 90.0


@dataclass(frozen=True, slots=True)
class Layout:
    scenario: str
    situation: Situation
    seed: int
    objects: tuple[PlacedObject, ...]
    robot_start: Pose2
    local_start: Pose2
    task: Task = field(default_factory=Task)
    floor_seed: int = 0
    floor_rgb: tuple[int, int, int] = (150, 148, 142)
    local_robot: bool = True  # the dataset may leave the local robot out

    def object(self, name: str) -> PlacedObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"layout {self.scenario!r} has no object {name!r}")

    def object_id(self, name: str) -> int:
        """Ground-truth id of a named object (1-based layout order)."""
        for i, obj in enumerate(self.objects):
            if obj.name == name:
                return i + 1
        raise KeyError(f"layout {self.scenario!r} has no object {name!r}")
