"""The geometric gestalt factors of DESIGN §5 for one object, and how they combine into E.

Planar (x, y) positions in metres and velocities in m/s, in the world frame. Pure functions:
no state, no I/O. `agents.relations.table` holds the same equations for arrays of objects;
both must stay operation-for-operation alike so that they agree (tests check it).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from agents.relations.params import ALL_FACTORS, Factor, factor_weights

#: A planar vector: (x, y) as a tuple, a sequence or a length-2 array.
Vector2: TypeAlias = tuple[float, float] | Sequence[float] | npt.NDArray[np.floating[Any]]

#: Φ of an object behind the robot (φ = π): the weakest continuity.
PHI_BEHIND = 4.0


def as_xy(vector: Vector2, name: str = "vector") -> tuple[float, float]:
    """A finite planar vector as two floats; anything else is a caller's bug."""
    if len(vector) != 2:
        raise ValueError(f"{name} must have 2 components (x, y), got {len(vector)}")
    x, y = float(vector[0]), float(vector[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite, got ({x}, {y})")
    return x, y


def common_fate(
    v_robot: Vector2, v_object: Vector2, *, delta: float = 0.25, v_min: float = 0.05
) -> bool:
    """Instantaneous common fate: the robot moves and the object moves with it."""
    vrx, vry = as_xy(v_robot, "v_robot")
    vox, voy = as_xy(v_object, "v_object")
    speed = math.sqrt(vrx * vrx + vry * vry)
    if speed < v_min:
        return False
    dx, dy = vox - vrx, voy - vry
    # DESIGN §5, common fate: |v_ro| / |v_r| ≤ δ, multiplied out (speed ≥ v_min > 0).
    return math.sqrt(dx * dx + dy * dy) <= delta * speed


def proximity(distance: float, *, d_max: float = 3.5) -> float:
    """D = (d / R_d)², R_d = d_max / 2; 0 at the robot, 4 at the camera's range."""
    if not (math.isfinite(distance) and distance >= 0.0):
        raise ValueError(f"distance must be finite and >= 0, got {distance!r}")
    ratio = distance / (d_max / 2.0)  # DESIGN §5, proximity
    return ratio * ratio


def continuity(
    robot_xy: Vector2, robot_velocity: Vector2, object_xy: Vector2, *, v_min: float = 0.05
) -> float:
    """Φ = (φ / (π/2))² in [0, 4]: 0 on the robot's heading, 4 beside or behind it.

    φ is the central angle, from the robot to the object, of the circle tangent to the
    robot's heading at the robot that passes through the object (DESIGN §5, continuity).
    """
    wx, wy = as_xy(robot_xy, "robot_xy")
    vx, vy = as_xy(robot_velocity, "robot_velocity")
    ox, oy = as_xy(object_xy, "object_xy")
    speed = math.sqrt(vx * vx + vy * vy)
    if speed < v_min:
        return 0.0  # a standing robot has no path to lie on
    ux, uy = vx / speed, vy / speed
    rx, ry = ox - wx, oy - wy
    along = ux * rx + uy * ry  # u·r
    if along < 0.0:
        return PHI_BEHIND
    d = math.sqrt(rx * rx + ry * ry)
    if d == 0.0:
        return 0.0  # the object sits at the robot's reference point: on its path
    across = -uy * rx + ux * ry  # n·r
    phi = math.acos(_cos_central_angle(across / d))
    return (phi / (math.pi / 2.0)) ** 2


def _cos_central_angle(sin_bearing: float) -> float:
    """cos φ from t = n·r / d, the sine of the object's bearing off the heading.

    DESIGN §5 writes cos φ = (2s² − d²) / (2s²) with s = d² / (2 n·r). Substituting s gives
    1 − d² / (2s²) = 1 − 2 (n·r / d)², the same value without dividing by n·r: the straight-ahead
    case (n·r = 0, s = ∞) needs no branch, and s² cannot overflow for n·r ≈ 0. It equals
    cos 2θ for the bearing θ, so φ = 2θ: while u·r ≥ 0 (θ ≤ π/2) the arc from the robot to the
    object never passes the semicircle, and φ ∈ [0, π]; at θ = π/2 it meets the behind case.
    Rounding can push the value a hair outside [-1, 1], hence the clamp.
    """
    cos_phi = 1.0 - 2.0 * sin_bearing * sin_bearing
    return min(1.0, max(-1.0, cos_phi))


def geometric_relation(
    common_fate: bool, proximity: float, continuity: float, *, lambda_g: float = 0.7
) -> float:
    """E_g in (0, 1]: 1 for a carried object, else exp(−(λ_g D + (1 − λ_g) Φ))."""
    if common_fate:
        return 1.0
    # DESIGN §5, geometric relation (the paper's sign slip corrected).
    return math.exp(-(lambda_g * proximity + (1.0 - lambda_g) * continuity))


def relation_value(e_g: float, e_s: float, *, lam: float = 0.75) -> float:
    """E = λ E_g + (1 − λ) E_s (DESIGN §5, relation value)."""
    return lam * e_g + (1.0 - lam) * e_s


def relation_value_with_factors(
    common_fate: bool,
    proximity: float,
    continuity: float,
    e_s: float,
    *,
    kept: Iterable[Factor] = ALL_FACTORS,
    lambda_g: float = 0.7,
    lam: float = 0.75,
) -> tuple[float, float]:
    """(E_g, E) computed from the kept factors only; see `params.factor_weights`.

    With every factor kept this is `geometric_relation` then `relation_value`. E_g is 0 when no
    geometric factor is kept (it then has no weight in E).
    """
    weights = factor_weights(kept, lambda_g=lambda_g, lam=lam)
    if weights.use_common_fate and common_fate:
        e_g = 1.0
    elif weights.use_distance:
        e_g = math.exp(-(weights.w_proximity * proximity + weights.w_continuity * continuity))
    else:
        e_g = 0.0
    return e_g, weights.w_geometric * e_g + weights.w_semantic * e_s
