"""Omni base kinematics: twist ↔ wheel speeds round trip, frame changes, hand-checked cases."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.local_view.kinematics import (
    OmniGeometry,
    body_to_world,
    body_twist,
    limit_wheel_speeds,
    wheel_speeds,
    world_to_body,
    wrap_angle,
)

speed = st.floats(-2.0, 2.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)
geometries = st.builds(
    OmniGeometry,
    wheel_radius=st.floats(0.02, 0.2),
    base_radius=st.floats(0.05, 0.5),
    wheel_angles=st.floats(-math.pi, math.pi).map(
        lambda a: (a, a + 2 * math.pi / 3, a + 4 * math.pi / 3)
    ),
)


@given(geometries, speed, speed, speed)
def test_twist_wheels_round_trip(geometry: OmniGeometry, vx: float, vy: float, wz: float) -> None:
    back = body_twist(wheel_speeds((vx, vy, wz), geometry), geometry)
    assert back == pytest.approx((vx, vy, wz), abs=1e-9)


@given(geometries, speed, speed, speed)
def test_wheels_twist_round_trip(geometry: OmniGeometry, w0: float, w1: float, w2: float) -> None:
    back = wheel_speeds(body_twist((w0, w1, w2), geometry), geometry)
    assert back == pytest.approx((w0, w1, w2), abs=1e-9)


@given(speed, speed, speed, angle)
def test_world_body_round_trip(vx: float, vy: float, wz: float, yaw: float) -> None:
    assert body_to_world(world_to_body((vx, vy, wz), yaw), yaw) == pytest.approx(
        (vx, vy, wz), abs=1e-12
    )


def test_pure_rotation_spins_every_wheel_alike() -> None:
    # ω_z = 1 rad/s, L = 0.2 m, r = 0.05 m: every rim moves at L ω_z = 0.2 m/s → 4 rad/s.
    g = OmniGeometry(wheel_radius=0.05, base_radius=0.2)
    assert wheel_speeds((0.0, 0.0, 1.0), g) == pytest.approx((4.0, 4.0, 4.0))


def test_forward_drive_hand_checked() -> None:
    # Wheels at 90°, 210°, 330°; v_x = 0.1 m/s: rim speeds −sin θ_i v_x = −0.1, 0.05, 0.05 m/s,
    # over r = 0.05 m: −2, 1, 1 rad/s. The wheel at 90° (on the body's y axis) rolls backwards.
    g = OmniGeometry(wheel_angles=(math.pi / 2, 7 * math.pi / 6, 11 * math.pi / 6))
    assert wheel_speeds((0.1, 0.0, 0.0), g) == pytest.approx((-2.0, 1.0, 1.0))
    # The default base (wheels at 60°, 180°, −60°): the wheel at 180° does not turn.
    w = wheel_speeds((0.1, 0.0, 0.0), OmniGeometry())
    assert w[1] == pytest.approx(0.0, abs=1e-12)
    assert w[0] == pytest.approx(-0.1 * math.sin(math.pi / 3) / 0.05)


def test_same_geometry_as_the_simulated_base() -> None:
    # The monitor restates the base's geometry (it must not import the simulator); the two
    # must agree wheel for wheel.
    robots = pytest.importorskip("agents.worker_sim.robots")
    g = OmniGeometry()
    assert g.wheel_radius == robots.LOCAL_WHEEL_RADIUS
    assert g.base_radius == robots.LOCAL_WHEEL_BASE
    assert g.wheel_angles == pytest.approx(robots.LOCAL_WHEEL_ANGLES)
    for twist in [(0.3, 0.0, 0.0), (0.0, -0.2, 0.0), (0.1, 0.2, 0.7)]:
        assert wheel_speeds(twist, g) == pytest.approx(robots.twist_to_wheels(twist))


def test_body_frame_of_a_base_facing_left() -> None:
    # Heading +90°: moving along world +x is moving to the body's right (−y).
    assert world_to_body((1.0, 0.0, 0.3), math.pi / 2) == pytest.approx((0.0, -1.0, 0.3))


def test_limit_keeps_direction() -> None:
    assert limit_wheel_speeds((10.0, -5.0, 2.0), 5.0) == pytest.approx((5.0, -2.5, 1.0))
    assert limit_wheel_speeds((1.0, -1.0, 0.0), 5.0) == (1.0, -1.0, 0.0)


def test_parallel_wheels_are_refused() -> None:
    with pytest.raises(ValueError, match="uncontrollable"):
        OmniGeometry(wheel_angles=(0.0, 0.0, math.pi))


@given(angle)
def test_wrap_angle_range(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
