"""Common fate held over time (DESIGN §5): a carried object stays carried when the robot stops.

The latch remembers, per object, the object's offset from the robot when common fate was last
seen in the velocities. It never reads clocks or the bus; the caller feeds it each frame.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Sequence
from typing import Generic, TypeAlias, TypeVar

import numpy as np
import numpy.typing as npt

from agents.relations.factors import Vector2, as_xy, common_fate
from agents.relations.params import RelationParams
from agents.relations.table import common_fate_array, planar_points

K = TypeVar("K", bound=Hashable)

#: Object position minus robot position (m), planar.
Offset: TypeAlias = tuple[float, float]


def common_fate_step(
    latched_offset: Offset | None,
    robot_xy: Vector2,
    v_robot: Vector2,
    object_xy: Vector2,
    v_object: Vector2,
    *,
    delta: float = 0.25,
    v_min: float = 0.05,
    eps_cf: float = 0.05,
) -> tuple[bool, Offset | None]:
    """One frame of latched common fate for one object: (CF, the offset to keep for next time).

    - The velocities show common fate → CF, and the reference offset becomes today's offset.
      Refreshing it while the velocities agree lets a carried object shift in the gripper (or
      the tracker drift) without losing CF once the robot stops.
    - Otherwise, with a reference: CF holds while the offset stays within ε_cf of the
      reference. The reference is not moved then, so an object left behind slowly (less than
      ε_cf per frame) still clears once it has fallen ε_cf behind in total.
    - Otherwise no CF, and nothing to keep.
    """
    wx, wy = as_xy(robot_xy, "robot_xy")
    ox, oy = as_xy(object_xy, "object_xy")
    offset = (ox - wx, oy - wy)
    if common_fate(v_robot, v_object, delta=delta, v_min=v_min):
        return True, offset
    if latched_offset is not None:
        dx, dy = offset[0] - latched_offset[0], offset[1] - latched_offset[1]
        if math.sqrt(dx * dx + dy * dy) < eps_cf:  # DESIGN §5: "changes by less than ε_cf"
            return True, latched_offset
    return False, None


class CommonFateLatch(Generic[K]):
    """Latched common fate for the tracked objects, keyed by track id; see `common_fate_step`.

    Objects missing from a frame keep their state (a carried object may be occluded for a
    moment); call `retain` with the live track ids so that dropped tracks are forgotten and a
    reused id does not inherit an old latch.
    """

    def __init__(self, delta: float = 0.25, v_min: float = 0.05, eps_cf: float = 0.05) -> None:
        RelationParams(delta=delta, v_min=v_min, eps_cf=eps_cf)  # validates the values
        self.delta = delta
        self.v_min = v_min
        self.eps_cf = eps_cf
        self._offsets: dict[K, Offset] = {}

    @classmethod
    def from_params(cls, params: RelationParams) -> CommonFateLatch[K]:
        return cls(delta=params.delta, v_min=params.v_min, eps_cf=params.eps_cf)

    def update(
        self, key: K, robot_xy: Vector2, v_robot: Vector2, object_xy: Vector2, v_object: Vector2
    ) -> bool:
        """This frame's common fate of the object `key`; see `common_fate_step`."""
        cf, offset = common_fate_step(
            self._offsets.get(key),
            robot_xy,
            v_robot,
            object_xy,
            v_object,
            delta=self.delta,
            v_min=self.v_min,
            eps_cf=self.eps_cf,
        )
        self._store(key, offset)
        return cf

    def update_many(
        self,
        keys: Sequence[K],
        robot_xy: Vector2,
        v_robot: Vector2,
        object_xy: npt.ArrayLike,
        object_v: npt.ArrayLike,
    ) -> npt.NDArray[np.bool_]:
        """`update` for N objects at once: object_xy and object_v are (N, 2), keys distinct."""
        if len(set(keys)) != len(keys):
            raise ValueError("update_many needs distinct keys")
        positions = planar_points(object_xy, "object_xy")
        velocities = planar_points(object_v, "object_v")
        if positions.shape[0] != len(keys) or velocities.shape[0] != len(keys):
            raise ValueError(
                f"{len(keys)} keys but object_xy {positions.shape} and object_v {velocities.shape}"
            )
        wx, wy = as_xy(robot_xy, "robot_xy")
        offsets = positions - np.array([wx, wy])
        reference = np.array(
            [self._offsets.get(key, (math.nan, math.nan)) for key in keys], dtype=np.float64
        ).reshape(len(keys), 2)
        moving_together = common_fate_array(v_robot, velocities, delta=self.delta, v_min=self.v_min)
        dx = offsets[:, 0] - reference[:, 0]
        dy = offsets[:, 1] - reference[:, 1]
        # NaN (no reference) compares False, so unlatched objects cannot hold.
        with np.errstate(invalid="ignore"):
            holds = np.sqrt(dx * dx + dy * dy) < self.eps_cf
        cf = moving_together | holds
        for i, key in enumerate(keys):
            if moving_together[i]:
                self._store(key, (float(offsets[i, 0]), float(offsets[i, 1])))
            elif not holds[i]:
                self._store(key, None)
        return cf

    def latched_offset(self, key: K) -> Offset | None:
        """The reference offset of a latched object, None when it has no common fate."""
        return self._offsets.get(key)

    def retain(self, keys: Iterable[K]) -> None:
        """Forget every object whose key is not in keys."""
        live = set(keys)
        for key in [key for key in self._offsets if key not in live]:
            del self._offsets[key]

    def __len__(self) -> int:
        return len(self._offsets)

    def _store(self, key: K, offset: Offset | None) -> None:
        if offset is None:
            self._offsets.pop(key, None)
        else:
            self._offsets[key] = offset
