"""The teleop's key -> command state machine. Pure: times are handed in, nothing is sent.

Keys (one character, or "up" / "down" / "left" / "right" for the arrows):

    w / s      drive forward / back         a / d   turn left / right
    1 .. 9     select an arm joint          + / -   move its target (also = and _)
    g          toggle the gripper           o / c   open / close it
    l          take / give back the local robot (a lease on local/override)
    arrows     move the local robot (↑↓ forward/back, ←→ left/right), [ / ] turn it
    space      stop everything now          p       pause / resume commanding the worker
    q          quit (Ctrl-C too)            ?       help

Motion keys are held: each press holds its axis for `hold_s`, so terminal key repeat
keeps it moving and letting go brings it to zero. Commands carry the deadman's
contract: `worker_command` is asked for at a steady rate and each command stands only
until the worker's timeout, so silence stops the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.teleop.config import TeleopConfig
from team.messages import LocalOverride, Vec3, WorkerCommand, WorkerState

HELP = (
    "w/s drive  a/d turn  1-9 joint  +/- move joint  g/o/c gripper  "
    "l local override  arrows/[ ] move local  space stop  p pause  q quit"
)
QUIT_KEYS = frozenset({"q", "Q", "\x03", "\x04"})  # q, Ctrl-C, Ctrl-D in raw mode
# Release samples sent after the override ends: one is enough on a reliable link; a few
# more cost nothing and cover a dropped sample.
RELEASE_REPEATS = 3


@dataclass(slots=True)
class _Held:
    """One axis driven by a pair of keys: the sign of the last press and when it came."""

    sign: float = 0.0
    at: float = float("-inf")

    def press(self, sign: float, now: float) -> None:
        self.sign, self.at = sign, now

    def clear(self) -> None:
        self.sign, self.at = 0.0, float("-inf")

    def value(self, now: float, hold_s: float) -> float:
        return self.sign if now - self.at <= hold_s else 0.0


@dataclass(slots=True)
class Teleop:
    config: TeleopConfig
    linear: _Held = field(default_factory=_Held)
    angular: _Held = field(default_factory=_Held)
    local_x: _Held = field(default_factory=_Held)
    local_y: _Held = field(default_factory=_Held)
    local_turn: _Held = field(default_factory=_Held)
    arm: list[float] | None = None  # joint targets once the operator moved the arm
    joint: int = 0  # the selected joint, 0-based
    gripper: float | None = None  # target; None until known from the robot or a key
    paused: bool = False
    override: bool = False
    override_key_at: float = float("-inf")
    releases_due: int = 0
    quit: bool = False
    worker_state: WorkerState | None = None
    worker_seq: int = 0
    override_seq: int = 0

    # --- input ---------------------------------------------------------------------

    def on_worker_state(self, state: WorkerState) -> None:
        self.worker_state = state
        if self.gripper is None:
            # Start from where the gripper is, so the first command never drops a held object.
            self.gripper = state.gripper

    def press(self, key: str, now: float) -> str:
        """Apply one key; returns a short note for the operator ("" when there is none)."""
        if key in QUIT_KEYS:
            self.quit = True
            return "quit"
        drive = {"w": (self.linear, 1.0), "s": (self.linear, -1.0),
                 "a": (self.angular, 1.0), "d": (self.angular, -1.0)}  # fmt: skip
        if key in drive:
            axis, sign = drive[key]
            axis.press(sign, now)
            return "paused: p resumes" if self.paused else ""
        local = {"up": (self.local_x, 1.0), "down": (self.local_x, -1.0),
                 "left": (self.local_y, 1.0), "right": (self.local_y, -1.0),
                 "[": (self.local_turn, 1.0), "]": (self.local_turn, -1.0)}  # fmt: skip
        if key in local:
            if not self.override:
                return "the local robot is autonomous: l takes it"
            axis, sign = local[key]
            axis.press(sign, now)
            self.override_key_at = now
            return ""
        if key == " ":
            for axis in (self.linear, self.angular, self.local_x, self.local_y, self.local_turn):
                axis.clear()
            return "stop"
        if key.isdigit() and key != "0":
            return self._select_joint(int(key) - 1)
        if key in ("+", "=", "-", "_"):
            return self._move_joint(1.0 if key in ("+", "=") else -1.0)
        if key in ("g", "o", "c"):
            if key == "g":
                self.gripper = 0.0 if (self.gripper or 0.0) >= 0.5 else 1.0
            else:
                self.gripper = 0.0 if key == "o" else 1.0
            return "gripper closed" if self.gripper >= 0.5 else "gripper open"
        if key == "l":
            return self._toggle_override(now)
        if key == "p":
            self.paused = not self.paused
            if self.paused:
                self.linear.clear()
                self.angular.clear()
            return "paused: the worker is left to others" if self.paused else "resumed"
        if key in ("?", "h"):
            return HELP
        return ""

    def _select_joint(self, index: int) -> str:
        joints = self._joint_count()
        if joints is not None and index >= joints:
            return f"the arm has {joints} joints"
        self.joint = index
        return f"joint {index + 1}"

    def _move_joint(self, sign: float) -> str:
        if self.arm is None:
            if self.worker_state is None or not self.worker_state.arm:
                return "no arm state from the robot yet"
            self.arm = list(self.worker_state.arm)
        if self.joint >= len(self.arm):
            return f"the arm has {len(self.arm)} joints"
        limit = self.config.arm_limit
        target = self.arm[self.joint] + sign * self.config.arm_step
        self.arm[self.joint] = min(max(target, -limit), limit)
        return f"joint {self.joint + 1} → {self.arm[self.joint]:+.2f} rad"

    def _joint_count(self) -> int | None:
        if self.arm is not None:
            return len(self.arm)
        if self.worker_state is not None and self.worker_state.arm:
            return len(self.worker_state.arm)
        return None

    def _toggle_override(self, now: float) -> str:
        if self.override:
            self._end_override()
            return "local robot given back"
        self.override = True
        self.override_key_at = now
        self.releases_due = 0
        return "local robot taken (lease renewed while you drive it)"

    def _end_override(self) -> None:
        self.override = False
        self.releases_due = RELEASE_REPEATS
        for axis in (self.local_x, self.local_y, self.local_turn):
            axis.clear()

    # --- output --------------------------------------------------------------------

    def drive(self, now: float) -> tuple[float, float]:
        hold = self.config.hold_s
        return (
            self.linear.value(now, hold) * self.config.linear_speed,
            self.angular.value(now, hold) * self.config.angular_speed,
        )

    def local_twist(self, now: float) -> Vec3:
        hold = self.config.hold_s
        speed, turn = self.config.local_speed, self.config.local_turn
        return (
            self.local_x.value(now, hold) * speed,
            self.local_y.value(now, hold) * speed,
            self.local_turn.value(now, hold) * turn,
        )

    def worker_command(self, now: float, wall: float) -> WorkerCommand | None:
        """The command for this tick, or None while paused (others may command the worker).

        Also None until the gripper's target is known (from the robot's state or a gripper
        key): a command must name one, and a guess could drop what the gripper holds. Until
        then the worker gets nothing, which its deadman reads as "stay stopped".
        """
        if self.paused or self.gripper is None:
            return None
        linear, angular = self.drive(now)
        self.worker_seq += 1
        return WorkerCommand(
            seq=self.worker_seq,
            sent_wall=wall,
            linear=linear,
            angular=angular,
            arm=list(self.arm) if self.arm is not None else [],
            gripper=self.gripper,
            source=self.config.name,
        )

    def override_command(self, now: float, wall: float) -> LocalOverride | None:
        """This tick's lease renewal (or release), or None when the local robot is autonomous."""
        idle = self.config.override_idle_s
        if self.override and idle > 0 and now - self.override_key_at > idle:
            self._end_override()  # the operator stopped driving it: hand it back
        if self.override:
            self.override_seq += 1
            return LocalOverride(
                self.override_seq, wall, self.config.lease_s, self.local_twist(now),
                operator=self.config.name,
            )  # fmt: skip
        if self.releases_due > 0:
            self.releases_due -= 1
            self.override_seq += 1
            return LocalOverride(
                self.override_seq, wall, 0.0, (0.0, 0.0, 0.0), release=True,
                operator=self.config.name,
            )  # fmt: skip
        return None

    def final_commands(self, wall: float) -> tuple[WorkerCommand | None, LocalOverride | None]:
        """What to send on the way out: the worker stopped, the local robot given back."""
        for axis in (self.linear, self.angular):
            axis.clear()
        command = self.worker_command(float("inf"), wall)
        release = None
        if self.override or self.releases_due:
            self.override_seq += 1
            release = LocalOverride(
                self.override_seq, wall, 0.0, (0.0, 0.0, 0.0), release=True,
                operator=self.config.name,
            )  # fmt: skip
            self.override = False
            self.releases_due = 0
        return command, release

    def status_line(self, now: float) -> str:
        linear, angular = self.drive(now)
        if self.paused:
            drive = "PAUSED"
        elif self.gripper is None:
            drive = "waiting for the robot's state (or g/o/c)"
        else:
            drive = f"drive {linear:+.2f} m/s {angular:+.2f} rad/s"
        parts = [
            drive,
            f"joint {self.joint + 1}",
        ]
        if self.arm is not None:
            parts.append("arm [" + " ".join(f"{q:+.2f}" for q in self.arm) + "]")
        if self.gripper is not None:
            parts.append(f"gripper {self.gripper:.1f}")
        if self.override:
            vx, vy, wz = self.local_twist(now)
            parts.append(f"local OVERRIDE {vx:+.2f} {vy:+.2f} {wz:+.2f}")
        else:
            parts.append("local auto")
        return " | ".join(parts)
