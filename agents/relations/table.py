"""DESIGN §5's relations for all N objects of a frame at once, numpy-vectorised.

The wide view runs this every frame on 20–50 objects inside a 33 ms budget, so no Python loop
over objects here. Each array function repeats its scalar twin in `agents.relations.factors`
operation for operation (sqrt of sums of products, not hypot), so both agree to the last bit
wherever the math library's exp/arccos do.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from agents.relations.factors import PHI_BEHIND, Vector2, as_xy
from agents.relations.params import ALL_FACTORS, Factor, RelationParams, factor_weights

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def planar_points(points: npt.ArrayLike, name: str = "points") -> FloatArray:
    """(N, 2) finite float64 array; N = 0 is allowed."""
    array = np.asarray(points, dtype=np.float64)
    if array.size == 0:
        return array.reshape(0, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def _vector(values: npt.ArrayLike, n: int, name: str, dtype: type = np.float64) -> npt.NDArray[Any]:
    array: npt.NDArray[Any] = np.asarray(values, dtype=dtype)
    if array.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {array.shape}")
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def common_fate_array(
    v_robot: Vector2, object_v: npt.ArrayLike, *, delta: float = 0.25, v_min: float = 0.05
) -> BoolArray:
    """Instantaneous common fate of N objects (see `factors.common_fate`)."""
    vrx, vry = as_xy(v_robot, "v_robot")
    velocities = planar_points(object_v, "object_v")
    speed = math.sqrt(vrx * vrx + vry * vry)
    if speed < v_min:
        return np.zeros(velocities.shape[0], dtype=np.bool_)
    dx = velocities[:, 0] - vrx
    dy = velocities[:, 1] - vry
    # DESIGN §5, common fate: |v_ro| / |v_r| ≤ δ, multiplied out.
    moving_together: BoolArray = np.sqrt(dx * dx + dy * dy) <= delta * speed
    return moving_together


def distances_array(robot_xy: Vector2, object_xy: npt.ArrayLike) -> FloatArray:
    wx, wy = as_xy(robot_xy, "robot_xy")
    positions = planar_points(object_xy, "object_xy")
    rx = positions[:, 0] - wx
    ry = positions[:, 1] - wy
    distances: FloatArray = np.sqrt(rx * rx + ry * ry)
    return distances


def proximity_array(distances: npt.ArrayLike, *, d_max: float = 3.5) -> FloatArray:
    """D = (d / R_d)² for N distances (DESIGN §5, proximity)."""
    d = np.asarray(distances, dtype=np.float64)
    if not (np.isfinite(d).all() and (d >= 0.0).all()):
        raise ValueError("distances must be finite and >= 0")
    ratio = d / (d_max / 2.0)
    proximities: FloatArray = ratio * ratio
    return proximities


def continuity_array(
    robot_xy: Vector2, robot_velocity: Vector2, object_xy: npt.ArrayLike, *, v_min: float = 0.05
) -> FloatArray:
    """Φ for N objects (DESIGN §5, continuity); see `factors.continuity` for the derivation."""
    wx, wy = as_xy(robot_xy, "robot_xy")
    vx, vy = as_xy(robot_velocity, "robot_velocity")
    positions = planar_points(object_xy, "object_xy")
    n = positions.shape[0]
    speed = math.sqrt(vx * vx + vy * vy)
    if speed < v_min:
        return np.zeros(n, dtype=np.float64)
    ux, uy = vx / speed, vy / speed
    rx = positions[:, 0] - wx
    ry = positions[:, 1] - wy
    along = ux * rx + uy * ry
    d = np.sqrt(rx * rx + ry * ry)
    across = -uy * rx + ux * ry
    # An object at the robot (d = 0) gets bearing 0, hence φ = 0, as in the scalar form.
    sin_bearing = np.divide(across, d, out=np.zeros(n), where=d > 0.0)
    # cos φ = 1 − 2 (n·r / d)², DESIGN's (2s² − d²)/(2s²) with s substituted.
    cos_phi = np.clip(1.0 - 2.0 * sin_bearing * sin_bearing, -1.0, 1.0)
    phi = np.arccos(cos_phi)
    ratio = phi / (math.pi / 2.0)
    continuities: FloatArray = np.where(along < 0.0, PHI_BEHIND, ratio * ratio)
    return continuities


def geometric_relation_array(
    common_fate: npt.ArrayLike,
    proximity: npt.ArrayLike,
    continuity: npt.ArrayLike,
    *,
    lambda_g: float = 0.7,
) -> FloatArray:
    """E_g for N objects (DESIGN §5, geometric relation)."""
    cf = np.asarray(common_fate, dtype=np.bool_)
    exponent = lambda_g * np.asarray(proximity, np.float64) + (1.0 - lambda_g) * np.asarray(
        continuity, np.float64
    )
    e_g: FloatArray = np.where(cf, 1.0, np.exp(-exponent))
    return e_g


def relation_value_array(
    e_g: npt.ArrayLike, e_s: npt.ArrayLike, *, lam: float = 0.75
) -> FloatArray:
    """E = λ E_g + (1 − λ) E_s for N objects (DESIGN §5, relation value)."""
    e: FloatArray = lam * np.asarray(e_g, np.float64) + (1.0 - lam) * np.asarray(e_s, np.float64)
    return e


@dataclass(frozen=True)
class RelationTable:
    """Per-object factor values of one frame; row i is object i of the inputs.

    cf: latched (or instantaneous) common fate. D: proximity. phi: Φ = (φ / (π/2))², the
    continuity term in [0, 4], not the angle φ. e_g, e_s, e: the relation values of DESIGN §5
    (under ablation, from the kept factors only; e_g is 0 when no geometric factor is kept).
    """

    cf: BoolArray
    D: FloatArray
    phi: FloatArray
    e_g: FloatArray
    e_s: FloatArray
    e: FloatArray

    def __len__(self) -> int:
        return int(self.e.shape[0])


def relations_for_objects(
    robot_xy: Vector2,
    robot_v: Vector2,
    object_xy: npt.ArrayLike,
    object_v: npt.ArrayLike,
    common_fate: npt.ArrayLike | None,
    e_s: npt.ArrayLike,
    params: RelationParams | None = None,
    *,
    kept: Iterable[Factor] = ALL_FACTORS,
) -> RelationTable:
    """All relations of N objects: object_xy and object_v are (N, 2), e_s is (N,).

    common_fate is the latched flag of each object (`CommonFateLatch.update_many`); None takes
    the instantaneous common fate from the velocities instead. kept selects the factors that
    count (ablation, `params.factor_weights`); by default all four, which is DESIGN §5 exactly.
    """
    params = params if params is not None else RelationParams()
    weights = factor_weights(kept, lambda_g=params.lambda_g, lam=params.lam)
    positions = planar_points(object_xy, "object_xy")
    n = positions.shape[0]
    velocities = planar_points(object_v, "object_v")
    if velocities.shape[0] != n:
        raise ValueError(f"object_v has {velocities.shape[0]} rows for {n} objects")
    if common_fate is None:
        cf = common_fate_array(robot_v, velocities, delta=params.delta, v_min=params.v_min)
    else:
        cf = _vector(common_fate, n, "common_fate", dtype=np.bool_)
    semantic = _vector(e_s, n, "e_s")
    D = proximity_array(distances_array(robot_xy, positions), d_max=params.d_max)
    phi = continuity_array(robot_xy, robot_v, positions, v_min=params.v_min)
    if weights.use_distance:
        exponent = weights.w_proximity * D + weights.w_continuity * phi
        distance_term = np.exp(-exponent)
    else:
        distance_term = np.zeros(n)
    override = cf if weights.use_common_fate else np.zeros(n, dtype=np.bool_)
    e_g = np.where(override, 1.0, distance_term)
    e = weights.w_geometric * e_g + weights.w_semantic * semantic
    return RelationTable(cf=cf, D=D, phi=phi, e_g=e_g, e_s=semantic, e=e)
