"""What the local robot keeps clear of (DESIGN §7), one section for the viewpoint and the motion.

The viewpoint picks only poses the motion may reach, so both read the same footprint and
distance from here: `[agents.local_view.settings.safety]` and `[...robot]`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def _check_positive(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class SafetyParams:
    # Free distance kept between the local robot's footprint and any object's or the robot's.
    distance_m: float = 0.3
    # Grown onto every object's circle for the safety distance (m): what perception may miss
    # of an object, a thin end cut away or a piece not tracked (a wrench split in three
    # brought the base to 0.275 m of its true outline in `team eval viewpoint`).
    obstacle_margin_m: float = 0.05
    # The local robot's footprint circle (m), the simulated base's.
    footprint_radius_m: float = 0.18

    def __post_init__(self) -> None:
        _check_positive(self, "distance_m", "footprint_radius_m")
        if not (math.isfinite(self.obstacle_margin_m) and 0 <= self.obstacle_margin_m <= 0.5):
            raise ValueError(
                f"obstacle_margin_m must be within [0, 0.5], got {self.obstacle_margin_m!r}"
            )

    @property
    def view_clearance_m(self) -> float:
        """The clearance a chosen view needs to objects' perceived outlines: a view the
        motion's margin forbids would be chosen and never reached."""
        return self.distance_m + self.obstacle_margin_m


@dataclass(frozen=True, slots=True)
class WorkingRobotParams:
    """The working robot as far as the local view must keep clear of it and see past it."""

    # Circle kept clear of (m): the 0.6 m x 0.4 m cart and its arm's reach (the gripper
    # carries up to 0.63 m ahead of the cart's centre), whatever the robot's heading; the
    # detector gives a position, not a heading.
    radius_m: float = 0.65
    # Circle that hides what lies behind it (m): the cart's half diagonal.
    body_radius_m: float = 0.36
    # Height (m) below which the robot hides what lies behind it: the arm reaches ~0.9 m.
    height_m: float = 0.9

    def __post_init__(self) -> None:
        _check_positive(self, "radius_m", "body_radius_m", "height_m")
