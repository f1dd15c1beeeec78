"""Stand-ins for the simulator's local base and the wide view, for multi-process tests.

FakeBase is an ideal omni base: it drives the wheel speeds (or twist) of P/local/base/cmd,
stops when commands stop (deadman), and publishes P/local/base/odom. FakeWide publishes a
fixed ROI proposal on P/wide/roi (its objects and the robot on P/wide/objects) and answers
queries for the latest one, as the wide view does, or only answers queries (`publish =
false`), which is what a late joiner sees of a wide view that has gone quiet. Not product
code.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from agents.local_view.kinematics import OmniGeometry, body_to_world, body_twist, wrap_angle
from team import codec, keys
from team.agent import Agent
from team.messages import (
    LocalBaseCommand,
    LocalOdometry,
    NameProbability,
    RelationEntry,
    RobotTrack,
    RoiMember,
    RoiProposal,
    TrackedObject,
    WideObjects,
)


@dataclass(frozen=True, slots=True)
class FakeBaseConfig:
    # Control rate of the simulated base.
    rate_hz: float = 50.0
    # Where the base starts: x, y, yaw.
    start: tuple[float, float, float] = (-1.0, -2.0, 0.0)
    # A command older than this (s, wall clock) stops the base.
    deadman_s: float = 0.5


class FakeBase(Agent[FakeBaseConfig]):
    Config = FakeBaseConfig

    def setup(self) -> None:
        self.rate_hz = self.config.rate_hz
        self.geometry = OmniGeometry()
        self.cmds = self.bus.subscribe(keys.LOCAL_BASE_CMD, mode="latest")
        self.odom = self.bus.publisher(keys.LOCAL_ODOM)
        self.pose = self.config.start
        self.stamp = 0.0
        self.last: LocalBaseCommand | None = None
        self.last_wall = 0.0
        self.commands = 0

    def step(self) -> None:
        now = time.time()
        cmd = self.cmds.take()
        if cmd is not None:
            self.last, self.last_wall = cmd, now
            self.commands += 1
        dt = 1.0 / self.rate_hz
        twist = (0.0, 0.0, 0.0)
        stopped = self.last is None or now - self.last_wall > self.config.deadman_s
        if not stopped and self.last is not None:
            if self.last.mode == "wheels":
                twist = body_twist(self.last.wheels, self.geometry)
            else:
                twist = self.last.twist
        vx, vy, wz = body_to_world(twist, self.pose[2])
        x, y, yaw = self.pose
        self.pose = (x + vx * dt, y + vy * dt, wrap_angle(yaw + wz * dt))
        self.stamp += dt
        self.odom.put(LocalOdometry(self.stamp, self.pose, (vx, vy, wz), stopped))

    def info(self) -> dict[str, str]:
        x, y, yaw = self.pose
        return {"pose": f"{x:.3f},{y:.3f},{yaw:.3f}", "commands": str(self.commands)}


@dataclass(frozen=True, slots=True)
class FakeWideConfig:
    rate_hz: float = 10.0
    # The one ROI member: id, name, position.
    member_id: int = 4
    member_name: str = "valve"
    member_position: tuple[float, float, float] = (0.4, 0.0, 0.08)
    member_size: tuple[float, float, float] = (0.16, 0.16, 0.16)
    # The working robot's position.
    robot_position: tuple[float, float, float] = (0.0, 0.6, 0.0)
    # Other objects it tracks, each (id, x, y, z, size x, size y, size z).
    others: tuple[tuple[float, ...], ...] = ()
    # More ROI members, each (id, x, y, z, size x, size y, size z), named "crate<id>".
    more_members: tuple[tuple[float, ...], ...] = ()
    # First roi_seq; false: never publish, only answer queries.
    first_seq: int = 1
    publish: bool = True


class FakeWide(Agent[FakeWideConfig]):
    Config = FakeWideConfig

    def setup(self) -> None:
        c = self.config
        self.rate_hz = c.rate_hz
        self.roi = self.bus.publisher(keys.WIDE_ROI)
        self.objects = self.bus.publisher(keys.WIDE_OBJECTS)
        self.seq = c.first_seq
        self.robot = RobotTrack(c.robot_position, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 1.0), 0.9)
        self.latest = self._proposal()
        self.bus.declare_queryable(
            keys.key(self.team.team, keys.WIDE_ROI), lambda: codec.encode(self.latest)
        )

    def _proposal(self) -> RoiProposal:
        c = self.config
        relation = RelationEntry(c.member_id, c.member_name, False, 0.1, 0.0, 0.9, 0.7, 0.85)
        member = RoiMember(c.member_id, c.member_name, c.member_position, c.member_size, relation)
        more = [
            RoiMember(
                int(o[0]),
                f"crate{int(o[0])}",
                (o[1], o[2], o[3]),
                (o[4], o[5], o[6]),
                RelationEntry(int(o[0]), f"crate{int(o[0])}", False, 0.1, 0.0, 0.9, 0.7, 0.85),
            )
            for o in c.more_members
        ]
        return RoiProposal(
            self.seq, 0.1 * self.seq, 0.5, [member, *more], [], self.robot, time.time()
        )

    def step(self) -> None:
        if not self.config.publish:
            return
        self.seq += 1
        self.latest = self._proposal()
        self.roi.put(self.latest)
        c = self.config
        member = TrackedObject(
            c.member_id,
            [NameProbability(c.member_name, 1.0)],
            c.member_position,
            (0.0, 0.0, 0.0),
            c.member_size,
            (0.0, 0.0, 0.0, 0.0),
        )
        others = [
            TrackedObject(
                int(o[0]),
                [NameProbability("crate", 1.0)],
                (o[1], o[2], o[3]),
                (0.0, 0.0, 0.0),
                (o[4], o[5], o[6]),
                (0.0, 0.0, 0.0, 0.0),
            )
            for o in (*c.others, *c.more_members)
        ]
        self.objects.put(
            WideObjects(self.latest.stamp, self.seq, [member, *others], self.robot, time.time())
        )

    def info(self) -> dict[str, str]:
        return {"roi_seq": str(self.seq)}


def bearing_error(pose: tuple[float, float, float], point: tuple[float, float]) -> float:
    """|angle| between the base's heading and the direction to `point`, rad."""
    return abs(wrap_angle(math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]))
