"""Motion of the local robot (DESIGN §7): jerk-limited, camera on the ROI, clear of everything.

Each tick:
1. Ruckig (online, one tick of `dt`) moves a reference state (x, y, yaw) toward the target
   pose under velocity, acceleration and jerk limits. x and y are time-synchronised (straight
   approach); yaw is not, so it turns as fast as its limits allow. Where that line crosses an
   obstacle's keep-out circle, or a circle the caller wants passed at a distance (the ROI,
   too close there to frame), the base heads for a detour point past it instead.
2. The yaw target is recomputed every tick to face the ROI centroid from where the base is
   now, so the camera stays on the ROI while the base travels.
3. The reference velocity plus a proportional pull of the base toward the reference gives the
   commanded world velocity, which a safety filter then clamps: toward any obstacle (objects
   and the working robot, as footprint circles) the base may close only the gap left above the
   safety distance, at a bounded rate, and inside it it is pushed out. The blocked part of the
   motion is turned into a slide along the obstacle so the base goes around, not into it.
4. The world velocity becomes a body twist (the odometry's yaw) and three wheel speeds,
   scaled together if a wheel would exceed its limit.

When the filter has changed the velocity, or the base strays from the reference, the
reference restarts from the odometry, so ruckig always plans from where the base really is.
No bus, no clock: the caller hands in odometry and the scene each tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import ruckig

from agents.local_view.kinematics import (
    OmniGeometry,
    Twist,
    WheelSpeeds,
    body_to_world,
    limit_wheel_speeds,
    wheel_speeds,
    world_to_body,
    wrap_angle,
)
from agents.local_view.safety import SafetyParams
from team.messages import Pose2, Vec2

#: The least share of the planar acceleration and jerk limits an axis gets (see `step`).
MIN_AXIS_SHARE = 0.3


@dataclass(frozen=True, slots=True)
class Obstacle:
    """An obstacle's footprint circle and its floor velocity, world frame."""

    x: float
    y: float
    radius: float
    vx: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True, slots=True)
class MotionParams:
    """`[agents.local_view.settings.motion]`: the base's limits and the controller's gains."""

    # Planar speed, acceleration, jerk (m/s, m/s², m/s³) and the yaw's (rad/s, ...).
    max_speed: float = 0.5
    max_acceleration: float = 0.8
    max_jerk: float = 3.0
    max_yaw_rate: float = 1.5
    max_yaw_acceleration: float = 3.0
    max_yaw_jerk: float = 12.0
    # On its way to a target the base goes round the ROI's centroid at this distance (m):
    # nearer, the ROI does not fit the image (the candidate rings start at 1.5 m). 0: off.
    roi_keep_away_m: float = 1.3
    # Rate (1/s) at which the gap above the safety distance may close; with gain·dt < 1 a
    # discrete step never crosses into the safety distance.
    approach_gain: float = 2.0
    # Speed (m/s per m of intrusion) that pushes the base back out of the safety distance.
    repulsion_gain: float = 2.0
    # Pull (1/s) of the base toward the reference state: corrects slip and lag.
    tracking_gain: float = 1.5
    # Farther than this from the reference (m or rad), restart it from the odometry.
    resync_error: float = 0.25
    # Within these of the target the base holds still (m, rad): no creeping at arrival.
    arrive_position_m: float = 0.02
    arrive_yaw: float = 0.02
    # Extra room (m) a detour leaves around an obstacle beyond the safety distance.
    detour_margin_m: float = 0.1

    def __post_init__(self) -> None:
        limits = (
            "max_speed",
            "max_acceleration",
            "max_jerk",
            "max_yaw_rate",
            "max_yaw_acceleration",
            "max_yaw_jerk",
            "approach_gain",
            "repulsion_gain",
            "tracking_gain",
            "resync_error",
            "detour_margin_m",
        )
        for name in limits:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not (math.isfinite(self.roi_keep_away_m) and 0 <= self.roi_keep_away_m <= 5.0):
            raise ValueError(
                f"roi_keep_away_m must be within [0, 5] m, got {self.roi_keep_away_m!r}"
            )

    def check_rate(self, dt: float) -> None:
        if not (0 < dt <= 1.0):
            raise ValueError(f"the control tick must lie in (0, 1] s, got {dt!r}")
        if self.approach_gain * dt >= 1.0:
            raise ValueError("approach_gain / rate_hz must stay below 1 (see the comment)")


@dataclass(frozen=True, slots=True)
class MotionCommand:
    twist: Twist  # body frame: vx, vy, wz
    wheels: WheelSpeeds  # rad/s
    velocity_world: Twist  # the same motion in the world frame
    clearance_m: float  # now, to the nearest obstacle (inf with none)
    limited: bool  # the safety filter changed the motion this tick
    arrived: bool


def clearances(xy: Vec2, obstacles: Sequence[Obstacle], base_radius: float) -> list[float]:
    return [math.hypot(xy[0] - o.x, xy[1] - o.y) - o.radius - base_radius for o in obstacles]


def safety_filter(
    xy: Vec2,
    velocity: Vec2,
    goal_xy: Vec2 | None,
    obstacles: Sequence[Obstacle],
    params: MotionParams,
    safety: SafetyParams,
) -> tuple[Vec2, bool]:
    """The velocity with every approach toward an obstacle limited (see module doc)."""
    vx, vy = velocity
    limited = False
    for o in obstacles:
        dx, dy = xy[0] - o.x, xy[1] - o.y
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            continue
        nx, ny = dx / dist, dy / dist  # away from the obstacle
        gap = dist - o.radius - safety.footprint_radius_m - safety.distance_m
        allowed = max(gap, 0.0) * params.approach_gain  # closing speed still allowed
        # Closing speed relative to the obstacle: a working robot driving at the base makes
        # the base give way.
        closing = -((vx - o.vx) * nx + (vy - o.vy) * ny)
        if closing > allowed:
            excess = closing - allowed
            vx += excess * nx
            vy += excess * ny
            # Slide: give the blocked speed back along the obstacle, toward the goal's side
            # (to the left when the goal lies straight behind the obstacle).
            tx, ty = -ny, nx
            side = 1.0
            if goal_xy is not None:
                to_goal = (goal_xy[0] - xy[0]) * tx + (goal_xy[1] - xy[1]) * ty
                side = -1.0 if to_goal < -1e-6 else 1.0
            along = vx * tx + vy * ty
            if abs(along) < 0.5 * excess:
                vx += side * 0.5 * excess * tx
                vy += side * 0.5 * excess * ty
            limited = True
        if gap < 0.0:
            push = -gap * params.repulsion_gain
            vx += push * nx
            vy += push * ny
            limited = True
    return (vx, vy), limited


def detour(
    xy: Vec2,
    goal: Vec2,
    obstacles: Sequence[Obstacle],
    params: MotionParams,
    safety: SafetyParams,
) -> Vec2:
    """Where to head for now: the goal, or past the first obstacle in the way.

    The straight line to the goal is checked against each obstacle's keep-out circle (its
    footprint grown by the base radius and the safety distance). For the first one it crosses
    the base heads along the tangent to that circle grown by `detour_margin_m`, on the side the
    line passes (left when dead centre), to a point a margin beyond the tangent point; from
    inside the grown circle, along the circle. Recomputed every tick, so once the base has come
    round, the line clears and it heads for the goal. Obstacles that hold the goal itself are
    ignored: nothing but the safety filter can help there.
    """
    dx, dy = goal[0] - xy[0], goal[1] - xy[1]
    length = math.hypot(dx, dy)
    if length < 1e-6:
        return goal
    ux, uy = dx / length, dy / length
    first: tuple[float, tuple[float, float, float], float] | None = None
    for obstacle in obstacles:
        ox, oy = obstacle.x, obstacle.y
        keep_out = obstacle.radius + safety.footprint_radius_m + safety.distance_m
        grown = keep_out + params.detour_margin_m
        if math.hypot(goal[0] - ox, goal[1] - oy) <= grown:
            continue
        t = (ox - xy[0]) * ux + (oy - xy[1]) * uy  # along the line, closest approach
        if t <= 0.0 or t >= length:
            continue
        # Which side of the line the obstacle lies on: pass on the other.
        cross = ux * (oy - xy[1]) - uy * (ox - xy[0])
        miss = abs(cross)
        if miss >= keep_out + 0.5 * params.detour_margin_m:
            continue
        side = 1.0 if cross <= 0.0 else -1.0  # +1: pass to the left (counter-clockwise)
        if first is None or t < first[0]:
            first = (t, (ox, oy, grown), side)
    if first is None:
        return goal
    _, (ox, oy, grown), side = first
    cx, cy = ox - xy[0], oy - xy[1]
    d = math.hypot(cx, cy)
    margin = params.detour_margin_m
    if d > grown * (1.0 + 1e-6):
        reach = math.sqrt(d * d - grown * grown) + margin
        heading = math.atan2(cy, cx) + side * math.asin(grown / d)
        return (xy[0] + reach * math.cos(heading), xy[1] + reach * math.sin(heading))
    # Inside the grown circle: step along it (and out to it) on the chosen side.
    nx, ny = -cx / d, -cy / d  # away from the obstacle
    tx, ty = side * ny, -side * nx  # clockwise round it when passing on its left
    out = grown - d
    step = max(3.0 * margin, 0.2)
    return (xy[0] + step * tx + out * nx, xy[1] + step * ty + out * ny)


class MotionController:
    """The local robot's motion, one `step` per control tick."""

    def __init__(
        self, params: MotionParams, geometry: OmniGeometry, safety: SafetyParams, dt: float
    ) -> None:
        params.check_rate(dt)
        self.params = params
        self.geometry = geometry
        self.safety = safety
        self._otg = ruckig.Ruckig(3, dt)
        self._inp = ruckig.InputParameter(3)
        self._out = ruckig.OutputParameter(3)
        self._inp.max_velocity = [params.max_speed, params.max_speed, params.max_yaw_rate]
        self._inp.max_acceleration = [
            params.max_acceleration,
            params.max_acceleration,
            params.max_yaw_acceleration,
        ]
        self._inp.max_jerk = [params.max_jerk, params.max_jerk, params.max_yaw_jerk]
        self._inp.per_dof_synchronization = [
            ruckig.Synchronization.Time,
            ruckig.Synchronization.Time,
            ruckig.Synchronization.No,
        ]
        self._synced = False
        self.resyncs = 0

    def reset(self) -> None:
        """Forget the reference: the next step plans from the odometry (after an override)."""
        self._synced = False

    def _sync(self, pose: Pose2, velocity_world: Twist) -> None:
        self._inp.current_position = [pose[0], pose[1], pose[2]]
        self._inp.current_velocity = list(velocity_world)
        self._inp.current_acceleration = [0.0, 0.0, 0.0]
        self._synced = True
        self.resyncs += 1

    def _plan(self) -> ruckig.Result:
        """One ruckig tick. Synchronising x and y can fail by rounding when the base already
        moves at a limit; then plan once more with the limits just above the current speeds
        and without synchronisation (the path bends slightly for that one tick)."""
        try:
            return self._otg.update(self._inp, self._out)
        except (RuntimeError, ruckig.RuckigError):
            pass
        saved = list(self._inp.max_velocity)
        current = list(self._inp.current_velocity)
        self._inp.max_velocity = [
            max(m, 1.02 * abs(v)) for m, v in zip(saved, current, strict=True)
        ]
        self._inp.per_dof_synchronization = [ruckig.Synchronization.No] * 3
        try:
            return self._otg.update(self._inp, self._out)
        except (RuntimeError, ruckig.RuckigError):
            return ruckig.Result.Error
        finally:
            self._inp.max_velocity = saved
            self._inp.per_dof_synchronization = [
                ruckig.Synchronization.Time,
                ruckig.Synchronization.Time,
                ruckig.Synchronization.No,
            ]

    def step(
        self,
        pose: Pose2,
        velocity_world: Twist,
        target: Pose2 | None,
        aim_xy: Vec2 | None,
        obstacles: Sequence[Obstacle],
        go_around: Sequence[Obstacle] = (),
    ) -> MotionCommand:
        """The command for this tick from the odometry (pose, world velocity).

        target: where the base should go (None: come to a stop where it is). aim_xy: the ROI
        centroid the camera must face (None: keep the target's yaw, or the current one).
        go_around: circles the path detours round like obstacles but the safety filter does
        not hold the base out of (the ROI itself, too close to be seen whole).
        """
        p = self.params
        if not self._synced:
            self._sync(pose, velocity_world)
        ref = list(self._inp.current_position)
        # Keep the reference's yaw continuous and next to the odometry's.
        yaw = ref[2] + wrap_angle(pose[2] - ref[2])
        error = (pose[0] - ref[0], pose[1] - ref[1], yaw - ref[2])
        if max(math.hypot(error[0], error[1]), abs(error[2])) > p.resync_error:
            self._sync(pose, velocity_world)
            ref = list(self._inp.current_position)
            error = (0.0, 0.0, 0.0)

        goal_xy = (target[0], target[1]) if target is not None else (ref[0], ref[1])
        if target is not None:
            goal_xy = detour((pose[0], pose[1]), goal_xy, [*obstacles, *go_around], p, self.safety)
        if aim_xy is not None and math.hypot(aim_xy[0] - ref[0], aim_xy[1] - ref[1]) > 0.05:
            # DESIGN §7: the camera stays on the ROI while moving.
            aim = math.atan2(aim_xy[1] - ref[1], aim_xy[0] - ref[0])
        elif target is not None:
            aim = target[2]
        else:
            aim = ref[2]
        goal_yaw = ref[2] + wrap_angle(aim - ref[2])
        # The bearing of the aim point turns as the base moves; the yaw should arrive at it
        # turning at that rate, or it lags behind all the way.
        aim_rate = 0.0
        if aim_xy is not None:
            rx, ry = aim_xy[0] - ref[0], aim_xy[1] - ref[1]
            r2 = rx * rx + ry * ry
            if r2 > 0.05**2:
                rvx, rvy = self._inp.current_velocity[0], self._inp.current_velocity[1]
                aim_rate = (ry * rvx - rx * rvy) / r2
                aim_rate = max(-0.5 * p.max_yaw_rate, min(0.5 * p.max_yaw_rate, aim_rate))

        arrived = (
            math.hypot(goal_xy[0] - pose[0], goal_xy[1] - pose[1]) <= p.arrive_position_m
            and abs(wrap_angle(goal_yaw - pose[2])) <= p.arrive_yaw
        )
        # x and y are time-synchronised, so the path is straight; share the planar limits
        # along its direction so that the speed along it, not each axis, meets the limit.
        dx, dy = goal_xy[0] - ref[0], goal_xy[1] - ref[1]
        dist = math.hypot(dx, dy)
        share = (abs(dx) / dist, abs(dy) / dist) if dist > 1e-6 else (1.0, 1.0)
        planar_v, planar_a, planar_j = p.max_speed, p.max_acceleration, p.max_jerk
        # An axis the line hardly uses still has to brake what speed it has when the target
        # moves: with its limits at that small share, time synchronisation stretched the
        # whole move to its slow braking (the base crawled at 0.19 m/s for seconds in `team
        # eval viewpoint`). It keeps at least MIN_AXIS_SHARE of the acceleration and jerk,
        # and a speed limit no lower than its speed now.
        v_now = self._inp.current_velocity
        self._inp.max_velocity = [
            max(planar_v * share[0], abs(v_now[0])),
            max(planar_v * share[1], abs(v_now[1])),
            p.max_yaw_rate,
        ]
        a_share = (max(share[0], MIN_AXIS_SHARE), max(share[1], MIN_AXIS_SHARE))
        self._inp.max_acceleration = [
            planar_a * a_share[0],
            planar_a * a_share[1],
            p.max_yaw_acceleration,
        ]
        self._inp.max_jerk = [planar_j * a_share[0], planar_j * a_share[1], p.max_yaw_jerk]
        self._inp.target_position = [goal_xy[0], goal_xy[1], goal_yaw]
        self._inp.target_velocity = [0.0, 0.0, aim_rate]
        self._inp.target_acceleration = [0.0, 0.0, 0.0]
        result = self._plan()
        if result in (ruckig.Result.Working, ruckig.Result.Finished):
            ref_v = list(self._out.new_velocity)
        else:  # no valid plan: stop and plan afresh next tick
            ref_v = [0.0, 0.0, 0.0]
            self._synced = False

        k = p.tracking_gain
        vx = ref_v[0] - k * error[0]
        vy = ref_v[1] - k * error[1]
        wz = ref_v[2] - k * error[2]
        (vx, vy), limited = safety_filter(
            (pose[0], pose[1]),
            (vx, vy),
            goal_xy if target is not None else None,
            obstacles,
            p,
            self.safety,
        )
        # The filter may add speed (slide, push): never beyond the base's limits.
        speed = math.hypot(vx, vy)
        vmax = p.max_speed
        if speed > vmax:
            vx, vy = vx * vmax / speed, vy * vmax / speed
        wz = max(-p.max_yaw_rate, min(p.max_yaw_rate, wz))

        twist = world_to_body((vx, vy, wz), pose[2])
        wheels = wheel_speeds(twist, self.geometry)
        peak = max(abs(w) for w in wheels)
        max_wheel = self.geometry.max_wheel_speed
        if peak > max_wheel:
            scale = max_wheel / peak
            twist = (twist[0] * scale, twist[1] * scale, twist[2] * scale)
            wheels = limit_wheel_speeds(wheels, max_wheel)
        world = body_to_world(twist, pose[2])

        if limited or result not in (ruckig.Result.Working, ruckig.Result.Finished):
            # Plan from where the base is really going next tick.
            self._inp.current_position = [pose[0], pose[1], yaw]
            self._inp.current_velocity = [world[0], world[1], world[2]]
            self._inp.current_acceleration = [0.0, 0.0, 0.0]
        else:
            self._out.pass_to_input(self._inp)
        gaps = clearances((pose[0], pose[1]), obstacles, self.safety.footprint_radius_m)
        return MotionCommand(
            twist=twist,
            wheels=wheels,
            velocity_world=world,
            clearance_m=min(gaps) if gaps else math.inf,
            limited=limited,
            arrived=arrived,
        )
