"""The two simulated robots: the working robot (cart, 5-joint arm, two-finger
gripper) and the local monitoring robot (three-wheel omni base with an RGB-D
camera on a mast). Geometry, limits, URDF, arm kinematics and omni kinematics
live here so that the site, the scripted operator and the tests share one truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.worker_sim.urdf import Box, Cylinder, Joint, Link, Part, robot_urdf

# --- working robot -------------------------------------------------------------

CART_LENGTH = 0.60
CART_WIDTH = 0.40
CART_TOP = 0.25  # height of the deck
CART_BOTTOM = 0.07
TURRET_X = 0.15  # turret axis, ahead of the cart centre
TURRET_HEIGHT = 0.10
SHOULDER_HEIGHT = CART_TOP + TURRET_HEIGHT
UPPER_ARM = 0.35
FOREARM = 0.30
WRIST_TO_ROLL = 0.04
ROLL_TO_GRASP = 0.11  # roll joint to the point between the fingertips
WRIST_TO_GRASP = WRIST_TO_ROLL + ROLL_TO_GRASP
FINGER_MIN = 0.0075  # finger position when the fingers touch (half its thickness)
FINGER_MAX = 0.08  # fully open: 14.5 cm between the fingers

ARM_JOINTS = ("turret", "shoulder", "elbow", "wrist_pitch", "wrist_roll")
ARM_LOWER = (-math.pi, -0.6, -2.8, -2.6, -math.pi)
ARM_UPPER = (math.pi, 1.9, 0.2, 2.6, math.pi)
N_ARM = len(ARM_JOINTS)

ROBOT_BODY_RGB = (0.96, 0.72, 0.08)  # safety yellow
ARM_RGB = (0.82, 0.83, 0.86)
DARK_RGB = (0.12, 0.12, 0.13)


@dataclass(frozen=True, slots=True)
class WorkerLimits:
    """What the working robot's drivers allow; commands beyond 10x are absurd."""

    max_linear: float = 0.5  # m/s
    max_angular: float = 1.2  # rad/s
    max_linear_accel: float = 1.0  # m/s^2
    max_angular_accel: float = 3.0  # rad/s^2
    max_joint_speed: float = 1.5  # rad/s
    gripper_speed: float = 2.0  # closure units per second (0 open .. 1 closed)
    absurd_factor: float = 10.0


def worker_urdf(body_rgb: tuple[float, float, float] = ROBOT_BODY_RGB) -> str:
    body = (*body_rgb, 1.0)
    arm = (*ARM_RGB, 1.0)
    dark = (*DARK_RGB, 1.0)
    base_parts = [
        Part(
            Box((CART_LENGTH, CART_WIDTH, CART_TOP - CART_BOTTOM - 0.02)),
            xyz=(0, 0, (CART_TOP + CART_BOTTOM) / 2 - 0.01),
            rgba=body,
        ),
        Part(
            Box((CART_LENGTH - 0.04, CART_WIDTH - 0.04, 0.02)),
            xyz=(0, 0, CART_TOP - 0.01),
            rgba=dark,
        ),
        Part(
            Box((0.04, CART_WIDTH + 0.02, 0.06)), xyz=(CART_LENGTH / 2 + 0.01, 0, 0.13), rgba=dark
        ),
        Part(Box((0.16, 0.24, 0.12)), xyz=(-0.19, 0, CART_TOP + 0.06), rgba=(0.3, 0.3, 0.32, 1.0)),
        Part(Cylinder(0.025, 0.02), xyz=(-0.19, 0.08, CART_TOP + 0.13), rgba=(0.9, 0.1, 0.1, 1.0)),
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            base_parts.append(
                Part(
                    Cylinder(0.07, 0.05),
                    xyz=(sx * 0.2, sy * (CART_WIDTH / 2 + 0.025), 0.07),
                    rpy=(math.pi / 2, 0, 0),
                    rgba=dark,
                    collide=False,
                )
            )
    links = [
        Link("cart", base_parts, mass=0.0),
        Link(
            "turret",
            [Part(Cylinder(0.07, TURRET_HEIGHT), xyz=(0, 0, TURRET_HEIGHT / 2), rgba=dark)],
            mass=1.0,
        ),
        Link(
            "upper_arm",
            [
                Part(Box((UPPER_ARM, 0.06, 0.06)), xyz=(UPPER_ARM / 2, 0, 0), rgba=arm),
                Part(Cylinder(0.045, 0.08), rpy=(math.pi / 2, 0, 0), rgba=dark, collide=False),
            ],
            mass=1.0,
        ),
        Link(
            "forearm",
            [
                Part(Box((FOREARM, 0.05, 0.05)), xyz=(FOREARM / 2, 0, 0), rgba=arm),
                Part(Cylinder(0.04, 0.07), rpy=(math.pi / 2, 0, 0), rgba=dark, collide=False),
            ],
            mass=1.0,
        ),
        Link(
            "wrist",
            [
                Part(
                    Cylinder(0.03, WRIST_TO_ROLL),
                    xyz=(WRIST_TO_ROLL / 2, 0, 0),
                    rpy=(0, math.pi / 2, 0),
                    rgba=dark,
                )
            ],
            mass=0.5,
        ),
        Link("palm", [Part(Box((0.04, 0.06, 0.19)), xyz=(0.02, 0, 0), rgba=dark)], mass=0.5),
        Link(
            "finger_a",
            [Part(Box((0.09, 0.035, 0.015)), xyz=(0.085, 0, 0), rgba=(0.55, 0.55, 0.58, 1.0))],
            mass=0.1,
        ),
        Link(
            "finger_b",
            [Part(Box((0.09, 0.035, 0.015)), xyz=(0.085, 0, 0), rgba=(0.55, 0.55, 0.58, 1.0))],
            mass=0.1,
        ),
    ]
    # Arm pitch joints turn about -y so that a positive angle raises the arm.
    joints = [
        Joint(
            "turret",
            "revolute",
            "cart",
            "turret",
            xyz=(TURRET_X, 0, CART_TOP),
            axis=(0, 0, 1),
            lower=ARM_LOWER[0],
            upper=ARM_UPPER[0],
        ),
        Joint(
            "shoulder",
            "revolute",
            "turret",
            "upper_arm",
            xyz=(0, 0, TURRET_HEIGHT),
            axis=(0, -1, 0),
            lower=ARM_LOWER[1],
            upper=ARM_UPPER[1],
        ),
        Joint(
            "elbow",
            "revolute",
            "upper_arm",
            "forearm",
            xyz=(UPPER_ARM, 0, 0),
            axis=(0, -1, 0),
            lower=ARM_LOWER[2],
            upper=ARM_UPPER[2],
        ),
        Joint(
            "wrist_pitch",
            "revolute",
            "forearm",
            "wrist",
            xyz=(FOREARM, 0, 0),
            axis=(0, -1, 0),
            lower=ARM_LOWER[3],
            upper=ARM_UPPER[3],
        ),
        Joint(
            "wrist_roll",
            "revolute",
            "wrist",
            "palm",
            xyz=(WRIST_TO_ROLL, 0, 0),
            axis=(1, 0, 0),
            lower=ARM_LOWER[4],
            upper=ARM_UPPER[4],
        ),
        # With the gripper pointing down, the palm's z axis is the cart's forward
        # axis: the fingers close fore and aft, across a pipe lying sideways.
        Joint(
            "finger_a", "prismatic", "palm", "finger_a", axis=(0, 0, 1), lower=0.0, upper=FINGER_MAX
        ),
        Joint(
            "finger_b",
            "prismatic",
            "palm",
            "finger_b",
            axis=(0, 0, -1),
            lower=0.0,
            upper=FINGER_MAX,
        ),
    ]
    return robot_urdf("working_robot", links, joints)


def finger_position(gripper: float) -> float:
    """Finger joint position for a gripper closure in [0, 1]."""
    g = min(max(gripper, 0.0), 1.0)
    return FINGER_MIN + (FINGER_MAX - FINGER_MIN) * (1.0 - g)


def arm_forward(q: tuple[float, ...] | list[float]) -> tuple[float, float, float]:
    """Grasp point in the cart frame (x forward, y left, z up from the floor)."""
    q1, q2, q3, q4 = q[0], q[1], q[2], q[3]
    a2, a3, a4 = q2, q2 + q3, q2 + q3 + q4
    r = UPPER_ARM * math.cos(a2) + FOREARM * math.cos(a3) + WRIST_TO_GRASP * math.cos(a4)
    z = (
        SHOULDER_HEIGHT
        + UPPER_ARM * math.sin(a2)
        + FOREARM * math.sin(a3)
        + WRIST_TO_GRASP * math.sin(a4)
    )
    return (TURRET_X + r * math.cos(q1), r * math.sin(q1), z)


def arm_inverse(
    target: tuple[float, float, float], roll: float = 0.0
) -> tuple[float, float, float, float, float] | None:
    """Joint angles that put the grasp point at `target` (cart frame) with the
    gripper pointing straight down, elbow up; None when out of reach."""
    x, y, z = target
    dx, dy = x - TURRET_X, y
    q1 = math.atan2(dy, dx)
    r = math.hypot(dx, dy)
    # the wrist sits WRIST_TO_GRASP above the grasp point when the gripper points down
    wr, wz = r, z + WRIST_TO_GRASP - SHOULDER_HEIGHT
    d2 = wr * wr + wz * wz
    c3 = (d2 - UPPER_ARM**2 - FOREARM**2) / (2 * UPPER_ARM * FOREARM)
    if not -1.0 <= c3 <= 1.0:
        return None
    q3 = -math.acos(c3)  # elbow up: the forearm bends down from the raised upper arm
    q2 = math.atan2(wz, wr) - math.atan2(FOREARM * math.sin(q3), UPPER_ARM + FOREARM * math.cos(q3))
    q4 = -math.pi / 2 - q2 - q3
    q = (q1, q2, q3, q4, roll)
    if any(
        not lo - 1e-9 <= v <= hi + 1e-9 for v, lo, hi in zip(q, ARM_LOWER, ARM_UPPER, strict=True)
    ):
        return None
    return q


# Poses an operator keeps on buttons: stowed (grasp point high over the front), carrying.
STOW_POINT = (0.45, 0.0, 0.55)
CARRY_POINT = (0.58, 0.0, 0.48)


def stow_pose() -> tuple[float, ...]:
    q = arm_inverse(STOW_POINT)
    assert q is not None
    return q


# --- local monitoring robot ---------------------------------------------------

LOCAL_RADIUS = 0.18
LOCAL_WHEEL_RADIUS = 0.05
LOCAL_WHEEL_BASE = 0.16  # wheel centre to body centre
# Wheels 120 degrees apart; the camera looks between the first and the last.
LOCAL_WHEEL_ANGLES = (math.pi / 3, math.pi, -math.pi / 3)
LOCAL_CAMERA_XYZ = (0.05, 0.0, 0.88)  # optical centre in the body frame
LOCAL_CAMERA_TILT = math.radians(20.0)  # down from horizontal


@dataclass(frozen=True, slots=True)
class LocalLimits:
    max_linear: float = 0.6  # m/s, each of vx, vy
    max_angular: float = 1.5  # rad/s
    max_linear_accel: float = 1.0
    max_angular_accel: float = 3.0
    max_wheel_speed: float = 25.0  # rad/s
    absurd_factor: float = 10.0


def omni_jacobian() -> np.ndarray:
    """Wheel speeds (rad/s) = J @ body twist (vx, vy, wz); each wheel drives tangentially."""
    rows = [
        [
            -math.sin(a) / LOCAL_WHEEL_RADIUS,
            math.cos(a) / LOCAL_WHEEL_RADIUS,
            LOCAL_WHEEL_BASE / LOCAL_WHEEL_RADIUS,
        ]
        for a in LOCAL_WHEEL_ANGLES
    ]
    return np.array(rows)


def wheels_to_twist(wheels: tuple[float, float, float]) -> tuple[float, float, float]:
    vx, vy, wz = np.linalg.solve(omni_jacobian(), np.asarray(wheels, dtype=float))
    return (float(vx), float(vy), float(wz))


def twist_to_wheels(twist: tuple[float, float, float]) -> tuple[float, float, float]:
    w = omni_jacobian() @ np.asarray(twist, dtype=float)
    return (float(w[0]), float(w[1]), float(w[2]))


def local_urdf() -> str:
    body = (0.15, 0.42, 0.62, 1.0)
    dark = (*DARK_RGB, 1.0)
    parts = [
        Part(Cylinder(LOCAL_RADIUS, 0.14), xyz=(0, 0, 0.12), rgba=body),
        Part(Box((0.04, 0.04, 0.66)), xyz=(-0.02, 0, 0.52), rgba=(0.6, 0.6, 0.62, 1.0)),
        Part(
            Box((0.06, 0.18, 0.05)),
            xyz=(LOCAL_CAMERA_XYZ[0] - 0.03, 0, LOCAL_CAMERA_XYZ[2]),
            rgba=dark,
        ),
    ]
    for a in LOCAL_WHEEL_ANGLES:
        parts.append(
            Part(
                Cylinder(LOCAL_WHEEL_RADIUS, 0.03),
                xyz=(
                    LOCAL_WHEEL_BASE * math.cos(a),
                    LOCAL_WHEEL_BASE * math.sin(a),
                    LOCAL_WHEEL_RADIUS,
                ),
                rpy=(math.pi / 2, 0, a + math.pi / 2),
                rgba=dark,
                collide=False,
            )
        )
    return robot_urdf("local_robot", [Link("base", parts, mass=0.0)])


def local_camera_pose(pose: tuple[float, float, float]) -> np.ndarray:
    """world_T_camera (OpenCV optical) of the local robot's camera at base pose (x, y, yaw)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy, cz = LOCAL_CAMERA_XYZ
    t = np.array([x + c * cx - s * cy, y + s * cx + c * cy, cz])
    ct, st = math.cos(LOCAL_CAMERA_TILT), math.sin(LOCAL_CAMERA_TILT)
    forward = np.array([c * ct, s * ct, -st])
    right = np.array([s, -c, 0.0])
    down = np.cross(forward, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, forward, t
    return T
