"""Teleop settings: typed, with defaults; `team teleop` flags override a few."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TeleopConfig:
    # Commands per second; well above 1 / the worker's deadman timeout (0.4 s).
    rate_hz: float = 20.0
    # A motion key counts as held this long after its last press: a terminal repeats a held
    # key only after ~0.5 s, so a shorter hold would stutter on the first press.
    hold_s: float = 0.55
    # Base speeds while w/s and a/d are held.
    linear_speed: float = 0.3  # m/s
    angular_speed: float = 0.8  # rad/s
    # One +/- press moves the selected arm joint's target by this much.
    arm_step: float = 0.05  # rad
    # Arm targets stay within ±this (the simulator clamps to the real joint limits).
    arm_limit: float = math.pi  # rad
    # The local robot's speeds while the arrows and [ ] are held (override only).
    local_speed: float = 0.25  # m/s
    local_turn: float = 0.6  # rad/s
    # Each override sample hands the local robot over for this long; when samples stop
    # (the teleop quits, crashes or loses the link) autonomy resumes after at most this.
    lease_s: float = 1.0
    # The override lets go by itself after this long without an override key; 0 never.
    override_idle_s: float = 10.0
    # The operator's name: in LocalOverride and as this process's presence on the bus.
    name: str = "teleop"

    def __post_init__(self) -> None:
        if not 2.0 <= self.rate_hz <= 200.0:
            raise ValueError("rate_hz must be within 2..200 (the deadman needs steady commands)")
        if not 0.0 < self.hold_s <= 5.0:
            raise ValueError("hold_s must be within (0, 5]")
        for name in ("linear_speed", "angular_speed", "arm_step", "local_speed", "local_turn"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if not 0 < self.arm_limit <= 2 * math.pi:
            raise ValueError("arm_limit must be within (0, 2π]")
        if not 0.05 <= self.lease_s <= 30.0:
            raise ValueError("lease_s must be within 0.05..30")
        if self.override_idle_s < 0:
            raise ValueError("override_idle_s must be >= 0")
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise ValueError("name must be letters, digits, '-' or '_' (it is a key segment)")
