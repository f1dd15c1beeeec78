"""The geometric factors of DESIGN §5 on hand-worked cases, and their properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.relations import (
    common_fate,
    continuity,
    geometric_relation,
    proximity,
    relation_value,
)

coordinate = st.floats(-10.0, 10.0, allow_nan=False)
velocity = st.floats(-2.0, 2.0, allow_nan=False)
xy = st.tuples(coordinate, coordinate)
vxy = st.tuples(velocity, velocity)


# --- common fate ------------------------------------------------------------------------------


def test_common_fate_object_moving_with_the_robot() -> None:
    # v_ro = (0.45, 0.05) − (0.4, 0) = (0.05, 0.05), |v_ro| = 0.0707; / |v_r| 0.4 = 0.177 ≤ 0.25
    assert common_fate((0.4, 0.0), (0.45, 0.05))


def test_common_fate_object_slipping_away() -> None:
    # v_ro = (0, 0.12), 0.12 / 0.4 = 0.3 > 0.25
    assert not common_fate((0.4, 0.0), (0.4, 0.12))


def test_common_fate_ratio_exactly_delta_counts() -> None:
    # Binary-exact: |v_ro| = 0.625 − 0.5 = 0.125 = 0.25 · 0.5; DESIGN's "≤ δ" includes it.
    assert common_fate((0.5, 0.0), (0.625, 0.0))
    assert not common_fate((0.5, 0.0), (0.625, 0.0), delta=0.2)


def test_common_fate_needs_a_moving_robot() -> None:
    # |v_r| = 0.04 < v_min = 0.05: equal velocities are no evidence of carrying.
    assert not common_fate((0.04, 0.0), (0.04, 0.0))
    assert not common_fate((0.0, 0.0), (0.0, 0.0))
    # |v_r| = 0.05 exactly is moving (≥ v_min), with v_ro = 0.
    assert common_fate((0.0, 0.05), (0.0, 0.05))


def test_common_fate_rejects_bad_vectors() -> None:
    with pytest.raises(ValueError, match="v_robot"):
        common_fate((0.1, 0.2, 0.3), (0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        common_fate((math.nan, 0.0), (0.0, 0.0))


# --- proximity --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("distance", "expected"),
    [
        (0.0, 0.0),  # at the robot
        (0.875, 0.25),  # R_d = 3.5 / 2 = 1.75; (0.875 / 1.75)² = 0.5² = 0.25
        (1.75, 1.0),  # d = R_d
        (3.5, 4.0),  # the camera's range: (3.5 / 1.75)² = 4
    ],
)
def test_proximity_hand_values(distance: float, expected: float) -> None:
    assert proximity(distance) == pytest.approx(expected, abs=1e-12)


def test_proximity_scales_with_d_max() -> None:
    # d_max = 2 → R_d = 1; (3 / 1)² = 9
    assert proximity(3.0, d_max=2.0) == pytest.approx(9.0)


def test_proximity_rejects_negative_distance() -> None:
    with pytest.raises(ValueError):
        proximity(-0.1)


@given(st.floats(0.0, 50.0), st.floats(0.0, 50.0))
def test_proximity_grows_with_distance(a: float, b: float) -> None:
    near, far = sorted((a, b))
    assert 0.0 <= proximity(near) <= proximity(far)


# --- continuity -------------------------------------------------------------------------------

ROBOT = (0.0, 0.0)
FORWARD = (1.0, 0.0)


def test_continuity_straight_ahead_is_zero() -> None:
    # n·r = 0, u·r = 2 > 0: on the heading, φ = 0.
    assert continuity(ROBOT, FORWARD, (2.0, 0.0)) == 0.0


def test_continuity_behind_is_four() -> None:
    # u·r = −1 < 0: φ = π, Φ = (π / (π/2))² = 4.
    assert continuity(ROBOT, FORWARD, (-1.0, 0.0)) == 4.0
    assert continuity(ROBOT, FORWARD, (-3.0, 2.5)) == 4.0


def test_continuity_to_the_side_is_four() -> None:
    # u·r = 0, n = (0, 1), n·r = d = 1: s = 1/2, cos φ = (2·¼ − 1)/(2·¼) = −1, φ = π, Φ = 4.
    assert continuity(ROBOT, FORWARD, (0.0, 1.0)) == pytest.approx(4.0, abs=1e-12)
    assert continuity(ROBOT, FORWARD, (0.0, -1.0)) == pytest.approx(4.0, abs=1e-12)


def test_continuity_at_45_degrees_is_one() -> None:
    # r = (1, 1): d² = 2, n·r = 1, s = 2/2 = 1, cos φ = (2 − 2)/2 = 0, φ = π/2, Φ = 1.
    assert continuity(ROBOT, FORWARD, (1.0, 1.0)) == pytest.approx(1.0, abs=1e-12)
    # Mirror image to the right: n·r = −1, s = −1, radius 1, the same angle.
    assert continuity(ROBOT, FORWARD, (1.0, -1.0)) == pytest.approx(1.0, abs=1e-12)


def test_continuity_at_30_degrees() -> None:
    # r = (√3, 1): d = 2, n·r = 1, s = 4/2 = 2, cos φ = (8 − 4)/8 = ½, φ = π/3,
    # Φ = ((π/3)/(π/2))² = (2/3)² = 4/9.
    assert continuity(ROBOT, FORWARD, (math.sqrt(3.0), 1.0)) == pytest.approx(4.0 / 9.0)


def test_continuity_uses_the_robot_pose_and_heading() -> None:
    # Robot at (1, 2) heading −y at 0.5 m/s: (1, 0) is straight ahead, (1, 3) behind, and
    # (2, 1) at 45° to its left (u = (0, −1), n = (1, 0), r = (1, −1)) gives Φ = 1.
    robot, heading = (1.0, 2.0), (0.0, -0.5)
    assert continuity(robot, heading, (1.0, 0.0)) == 0.0
    assert continuity(robot, heading, (1.0, 3.0)) == 4.0
    assert continuity(robot, heading, (2.0, 1.0)) == pytest.approx(1.0, abs=1e-12)


def test_continuity_of_a_standing_robot_is_zero() -> None:
    # |v_r| = 0.04 < v_min: Φ = 0 even for an object behind.
    assert continuity(ROBOT, (0.04, 0.0), (-1.0, 0.0)) == 0.0
    assert continuity(ROBOT, (0.0, 0.0), (0.0, 1.0)) == 0.0


def test_continuity_object_at_the_robot_is_on_its_path() -> None:
    # d = 0: no circle to draw; the object is where the robot is, so φ = 0.
    assert continuity((0.5, 0.5), FORWARD, (0.5, 0.5)) == 0.0


def test_continuity_barely_ahead_or_behind_of_the_side_meet_at_four() -> None:
    # A hair in front of the side (u·r = 1e-9 ≥ 0): φ = 2θ with θ → π/2, so Φ → 4 from below,
    # continuous with the behind case; never a jump back towards 0 past the semicircle.
    ahead = continuity(ROBOT, FORWARD, (1e-9, 1.0))
    behind = continuity(ROBOT, FORWARD, (-1e-9, 1.0))
    assert ahead == pytest.approx(4.0, abs=1e-6)
    assert ahead <= 4.0
    assert behind == 4.0


def test_continuity_nearly_straight_ahead_is_nearly_zero() -> None:
    # n·r = 1e-12: s = d²/(2 n·r) = 5e11 and s² would be 2.5e23; the reduced form gives
    # φ ≈ 2e-12, Φ ≈ 1.6e-24, no overflow, no NaN.
    assert continuity(ROBOT, FORWARD, (1.0, 1e-12)) == pytest.approx(0.0, abs=1e-20)


@given(xy, vxy, xy)
def test_continuity_in_range(
    robot: tuple[float, float], v: tuple[float, float], obj: tuple[float, float]
) -> None:
    assert 0.0 <= continuity(robot, v, obj) <= 4.0


@given(xy, vxy, xy)
def test_continuity_is_twice_the_bearing(
    robot: tuple[float, float], v: tuple[float, float], obj: tuple[float, float]
) -> None:
    # Independent oracle: the tangent circle's central angle is twice the bearing θ of the
    # object off the heading, so Φ = (2θ / (π/2))² in front, 4 behind, 0 when standing.
    speed = math.hypot(*v)
    rx, ry = obj[0] - robot[0], obj[1] - robot[1]
    # an offset whose square rounds to 0 (1e-283 m) is the robot's own point: on its path
    if speed < 0.05 or rx * rx + ry * ry == 0.0:
        expected = 0.0
    elif v[0] * rx + v[1] * ry < 0.0:
        expected = 4.0
    else:
        bearing = abs(math.atan2(v[0] * ry - v[1] * rx, v[0] * rx + v[1] * ry))
        expected = (2.0 * bearing / (math.pi / 2.0)) ** 2
    assert continuity(robot, v, obj) == pytest.approx(expected, abs=1e-6)


@given(xy, vxy, xy)
def test_continuity_matches_the_tangent_circle_formula(
    robot: tuple[float, float], v: tuple[float, float], obj: tuple[float, float]
) -> None:
    # DESIGN's own form, where it is well conditioned (n·r not ≈ 0, object in front, φ not
    # near 0 or π).
    speed = math.hypot(*v)
    if speed < 0.05:
        return
    ux, uy = v[0] / speed, v[1] / speed
    rx, ry = obj[0] - robot[0], obj[1] - robot[1]
    d2 = rx * rx + ry * ry
    across = -uy * rx + ux * ry
    if ux * rx + uy * ry < 0.0 or abs(across) < 1e-3 * math.sqrt(d2) or d2 < 1e-6:
        return
    s = d2 / (2.0 * across)
    cos_phi = (2.0 * s * s - d2) / (2.0 * s * s)
    if abs(cos_phi) > 0.999:
        return  # arccos magnifies rounding near ±1; the bearing oracle covers those ends
    phi = math.acos(cos_phi)
    assert continuity(robot, v, obj) == pytest.approx((phi / (math.pi / 2.0)) ** 2, abs=1e-9)


# --- geometric relation and relation value ----------------------------------------------------


def test_geometric_relation_of_a_carried_object_is_one() -> None:
    # CF overrides distance and path: far and behind still E_g = 1.
    assert geometric_relation(True, 4.0, 4.0) == 1.0


@pytest.mark.parametrize(
    ("D", "Phi", "expected"),
    [
        (0.0, 0.0, 1.0),  # at the robot, on its path: exp(0)
        (1.0, 1.0, math.exp(-1.0)),  # 0.7·1 + 0.3·1 = 1 → 0.3679
        (1.0, 0.0, math.exp(-0.7)),  # 0.4966
        (0.0, 4.0, math.exp(-1.2)),  # 0.3·4 = 1.2 → 0.3012
        (4.0, 4.0, math.exp(-4.0)),  # 2.8 + 1.2 = 4 → 0.0183
    ],
)
def test_geometric_relation_hand_values(D: float, Phi: float, expected: float) -> None:
    assert geometric_relation(False, D, Phi) == pytest.approx(expected, rel=1e-12)


def test_geometric_relation_weights_proximity_by_lambda_g() -> None:
    # λ_g = 1: continuity ignored, exp(−2); λ_g = 0: proximity ignored, exp(−3).
    assert geometric_relation(False, 2.0, 3.0, lambda_g=1.0) == pytest.approx(math.exp(-2.0))
    assert geometric_relation(False, 2.0, 3.0, lambda_g=0.0) == pytest.approx(math.exp(-3.0))


def test_relation_value_hand_values() -> None:
    # 0.75·1 + 0.25·0 = 0.75; 0.75·0.4 + 0.25·0.8 = 0.3 + 0.2 = 0.5
    assert relation_value(1.0, 0.0) == pytest.approx(0.75)
    assert relation_value(0.4, 0.8) == pytest.approx(0.5)
    assert relation_value(0.4, 0.8, lam=0.5) == pytest.approx(0.6)


@given(st.booleans(), st.floats(0.0, 100.0), st.floats(0.0, 4.0), st.floats(0.0, 1.0))
def test_relations_in_range(cf: bool, D: float, Phi: float, e_s: float) -> None:
    e_g = geometric_relation(cf, D, Phi)
    assert 0.0 <= e_g <= 1.0
    assert 0.0 <= relation_value(e_g, e_s) <= 1.0
