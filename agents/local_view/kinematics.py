"""Kinematics of the local robot's omni-wheel base: three wheels, body twist ↔ wheel speeds.

Wheel i sits at `base_radius` from the base centre, at angle θ_i from the body's x axis, and
rolls tangentially (its driving direction is θ_i + 90°); its rollers let it slide freely along
the radius. With ω_i the wheel's spin (rad/s, positive when the wheel pushes the base
counter-clockwise about z) and r the wheel radius, the rim speed is

    r ω_i = −sin θ_i · v_x + cos θ_i · v_y + L · ω_z

for a body twist (v_x, v_y, ω_z) (DESIGN §7: "converts body velocity to the three wheel speeds
of an omni base (wheels 120° apart)"). The 3×3 map is invertible whenever the wheels are not
all parallel, which 120° spacing guarantees. Pure numpy; nothing here touches the bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Twist = tuple[float, float, float]  # vx, vy, wz
WheelSpeeds = tuple[float, float, float]  # rad/s, wheel 0, 1, 2


@dataclass(frozen=True)
class OmniGeometry:
    """Geometry of a three-wheel omni base.

    The defaults are the simulated local robot's (agents/worker_sim/robots.py: LOCAL_WHEEL_*),
    restated here because a monitor must not depend on the simulator; a test checks that the
    two agree.
    """

    wheel_radius: float = 0.05  # m
    base_radius: float = 0.16  # m, centre to wheel contact
    # rad from body x, 120° apart; the camera looks between the first and the last.
    wheel_angles: tuple[float, float, float] = (math.pi / 3, math.pi, -math.pi / 3)
    max_wheel_speed: float = 25.0  # rad/s, the simulated base's drivers

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wheel_radius) and self.wheel_radius > 0):
            raise ValueError(f"wheel_radius must be > 0, got {self.wheel_radius!r}")
        if not (math.isfinite(self.base_radius) and self.base_radius > 0):
            raise ValueError(f"base_radius must be > 0, got {self.base_radius!r}")
        if not (math.isfinite(self.max_wheel_speed) and self.max_wheel_speed > 0):
            raise ValueError(f"max_wheel_speed must be > 0, got {self.max_wheel_speed!r}")
        if len(self.wheel_angles) != 3 or not all(math.isfinite(a) for a in self.wheel_angles):
            raise ValueError(f"wheel_angles must be three finite angles, got {self.wheel_angles!r}")
        if abs(np.linalg.det(self.jacobian)) < 1e-9:
            raise ValueError(f"wheel_angles {self.wheel_angles!r} leave the base uncontrollable")

    @cached_property
    def jacobian(self) -> FloatArray:
        """J with wheel speeds ω = J · (v_x, v_y, ω_z)."""
        theta = np.asarray(self.wheel_angles, dtype=np.float64)
        rows = np.stack([-np.sin(theta), np.cos(theta), np.full(3, self.base_radius)], axis=1)
        jac: FloatArray = np.asarray(rows / self.wheel_radius, dtype=np.float64)
        return jac

    @cached_property
    def jacobian_inverse(self) -> FloatArray:
        inv: FloatArray = np.asarray(np.linalg.inv(self.jacobian), dtype=np.float64)
        return inv


def wheel_speeds(twist: Twist, geometry: OmniGeometry) -> WheelSpeeds:
    """The three wheel speeds (rad/s) that drive the body twist (v_x, v_y, ω_z)."""
    w = geometry.jacobian @ np.asarray(twist, dtype=np.float64)
    return (float(w[0]), float(w[1]), float(w[2]))


def body_twist(wheels: WheelSpeeds, geometry: OmniGeometry) -> Twist:
    """The body twist (v_x, v_y, ω_z) that three wheel speeds (rad/s) produce."""
    t = geometry.jacobian_inverse @ np.asarray(wheels, dtype=np.float64)
    return (float(t[0]), float(t[1]), float(t[2]))


def limit_wheel_speeds(wheels: WheelSpeeds, max_speed: float) -> WheelSpeeds:
    """Scale all three wheels by one factor so none exceeds `max_speed`: the twist keeps its
    direction (a per-wheel clip would bend the path)."""
    peak = max(abs(w) for w in wheels)
    if peak <= max_speed or peak == 0.0:
        return wheels
    k = max_speed / peak
    return (wheels[0] * k, wheels[1] * k, wheels[2] * k)


def world_to_body(velocity_world: Twist, yaw: float) -> Twist:
    """A world-frame velocity (ẋ, ẏ, ω) as a body twist of a base heading `yaw`."""
    vx, vy, wz = velocity_world
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * vx + s * vy, -s * vx + c * vy, wz)


def body_to_world(twist: Twist, yaw: float) -> Twist:
    """A body twist of a base heading `yaw` as a world-frame velocity (ẋ, ẏ, ω)."""
    vx, vy, wz = twist
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * vx - s * vy, s * vx + c * vy, wz)


def wrap_angle(angle: float) -> float:
    """The angle in [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
