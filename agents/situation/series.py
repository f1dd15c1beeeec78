"""An object's gestalt time series: one sample per frame, about 1 s kept (DESIGN §6).

Time is the frame's `stamp` (sim time, the camera's capture time), never the wall clock: a
slow wide view must see the same trends as a fast one. Frames may arrive late, twice, or from
a restarted simulator whose clock starts again at zero; the window stays sorted and bounded
through all of it.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

#: DESIGN §5: the continuity factor lies in [0, 4] (φ in [0, π], Φ = (φ / (π/2))²).
PHI_MAX = 4.0
_TOLERANCE = 1e-9


@dataclass(frozen=True, slots=True)
class GestaltSample:
    """What the relations (DESIGN §5) say about one object, relative to the working robot, in
    one frame. Built by the wide view from its tracks and `agents.relations`; validated here
    because the sentence words are thresholds on these numbers.
    """

    stamp: float  # sim time of the frame (s)
    robot_speed: float  # |v_r| of the working robot (m/s)
    distance: float  # d_i, planar centre distance robot → object (m); see distance_from_proximity
    common_fate: bool  # CF_i: the robot carries this object
    continuity: float  # Φ_i in [0, 4]; 0 straight ahead (and whenever the robot stands)
    relation_value: float = 0.0  # E_i in [0, 1]; weighs the object in a frame's θ, not a word
    # Frame context: the robot carries some object in this frame (any CF). The tracker sets it;
    # it tells a loaded robot heading for its destination from one heading for an obstacle.
    robot_carrying: bool = False
    # Half the object's planar extent (m), from its perceived size: the time to contact counts
    # from the object's face, not its centre. 0 when unknown.
    object_radius: float = 0.0
    # -d distance / dt now (m/s), from the tracked velocities of robot and object projected on
    # the line between them; None: the sentence takes the slope of the distances instead.
    closing_speed: float | None = None
    # Height of the object's centre above the floor (m), from its track; None: unknown (a
    # common-fate object is then taken to be carried, see SituationConfig.carried_min_height_m).
    object_height: float | None = None

    def carried(self, min_height_m: float) -> bool:
        """Common fate in the gripper; common fate below `min_height_m` is a push instead."""
        return self.common_fate and (
            self.object_height is None or self.object_height >= min_height_m
        )

    def pushed(self, min_height_m: float) -> bool:
        """Moving with the robot on the floor, ahead of its body: pushed along."""
        return self.common_fate and not self.carried(min_height_m)

    def __post_init__(self) -> None:
        for name in (
            "stamp",
            "robot_speed",
            "distance",
            "continuity",
            "relation_value",
            "object_radius",
        ):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"GestaltSample.{name} must be a finite number, got {value!r}")
        if self.robot_speed < 0 or self.distance < 0 or self.object_radius < 0:
            raise ValueError(
                f"GestaltSample speed, distance and radius must be >= 0, got robot_speed="
                f"{self.robot_speed!r}, distance={self.distance!r}, "
                f"object_radius={self.object_radius!r}"
            )
        if self.object_height is not None and not (
            isinstance(self.object_height, int | float) and math.isfinite(self.object_height)
        ):
            raise ValueError(
                f"GestaltSample.object_height must be a finite number or None, "
                f"got {self.object_height!r}"
            )
        if self.closing_speed is not None and not (
            isinstance(self.closing_speed, int | float) and math.isfinite(self.closing_speed)
        ):
            raise ValueError(
                f"GestaltSample.closing_speed must be a finite number or None, "
                f"got {self.closing_speed!r}"
            )
        if not -_TOLERANCE <= self.continuity <= PHI_MAX + _TOLERANCE:
            raise ValueError(
                f"GestaltSample.continuity must lie in [0, 4], got {self.continuity!r}"
            )
        if not -_TOLERANCE <= self.relation_value <= 1 + _TOLERANCE:
            raise ValueError(
                f"GestaltSample.relation_value must lie in [0, 1], got {self.relation_value!r}"
            )


def distance_from_proximity(proximity: float, d_max: float = 3.5) -> float:
    """d_i from the proximity factor D_i = (d_i / R_d)², R_d = d_max / 2 (DESIGN §5)."""
    if not (math.isfinite(proximity) and proximity >= 0 and math.isfinite(d_max) and d_max > 0):
        raise ValueError(f"need finite proximity >= 0 and d_max > 0, got {proximity!r}, {d_max!r}")
    return d_max / 2.0 * math.sqrt(proximity)


class Stamped(Protocol):
    @property
    def stamp(self) -> float: ...


StampedT = TypeVar("StampedT", bound=Stamped)


class StampWindow(Generic[StampedT]):
    """Items sorted by stamp, covering at most `window_s` behind the newest one.

    - Out of order: an item older than the newest but inside the window is inserted in place.
    - Duplicate stamp: the later arrival replaces the earlier one (a re-sent frame).
    - Too old: an item more than `window_s` behind the newest is dropped (add returns False).
    - Clock reset: an item more than `clock_reset_s` behind the newest means the simulator
      restarted its clock; the window empties and starts again from that item. Without this a
      restart would freeze the window until sim time caught up with the old clock.
    """

    def __init__(self, window_s: float, *, clock_reset_s: float = 5.0, max_items: int = 512):
        if not (math.isfinite(window_s) and window_s > 0):
            raise ValueError(f"window_s must be finite and > 0, got {window_s!r}")
        if not (math.isfinite(clock_reset_s) and clock_reset_s > window_s):
            raise ValueError(f"clock_reset_s must exceed window_s, got {clock_reset_s!r}")
        if max_items < 1:
            raise ValueError(f"max_items must be >= 1, got {max_items!r}")
        self.window_s = window_s
        self.clock_reset_s = clock_reset_s
        # A hard cap, so a burst of frames with near-equal stamps cannot grow the window
        # without bound; the oldest go first.
        self.max_items = max_items
        self._stamps: list[float] = []
        self._items: list[StampedT] = []

    def add(self, item: StampedT) -> bool:
        """Insert `item`; False when it was dropped as older than the window."""
        stamp = float(item.stamp)
        if not math.isfinite(stamp):
            raise ValueError(f"stamp must be finite, got {stamp!r}")
        if self._stamps:
            newest = self._stamps[-1]
            if stamp < newest - self.clock_reset_s:
                self.clear()
            elif stamp < newest - self.window_s:
                return False
        index = bisect.bisect_left(self._stamps, stamp)
        if index < len(self._stamps) and self._stamps[index] == stamp:
            self._items[index] = item
            return True
        self._stamps.insert(index, stamp)
        self._items.insert(index, item)
        self._evict()
        return True

    def _evict(self) -> None:
        horizon = self._stamps[-1] - self.window_s
        drop = bisect.bisect_left(self._stamps, horizon)
        drop = max(drop, len(self._stamps) - self.max_items)
        if drop > 0:
            del self._stamps[:drop]
            del self._items[:drop]

    def clear(self) -> None:
        self._stamps.clear()
        self._items.clear()

    @property
    def newest_stamp(self) -> float | None:
        return self._stamps[-1] if self._stamps else None

    def items(self) -> Sequence[StampedT]:
        """The kept items, oldest first (a copy)."""
        return tuple(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[StampedT]:
        return iter(tuple(self._items))


class SeriesWindow(StampWindow[GestaltSample]):
    """One object's recent gestalt samples (DESIGN §6: a window of about 1 s)."""

    def __init__(self, window_s: float = 1.0, *, clock_reset_s: float = 5.0, max_items: int = 512):
        super().__init__(window_s, clock_reset_s=clock_reset_s, max_items=max_items)
