"""The scripted operator: drives the working robot through a scenario's plan.

It sees what a person at the controls sees: the robot's own driver state
(WorkerState: pose, arm, gripper, holding) and the layout it was given (a
person who knows the site: where the pipe lies, how big it is). It never reads
ground truth. `ScriptedOperator.command(state)` returns the next WorkerCommand;
run in-process (`run_episode`) or published over Zenoh by the scripted
operator agent, it is the same code.

Verbs of a plan (config/scenarios/*.toml, [[operator]] tables):
  pick   object          drive up to it, reach down, close the gripper, lift
  place  object, offset  carry to the point `offset` from the object, set down, back off
  peg    object          carry over the holder, lower the held object into it, release
  via    points          drive through waypoints
  ram    object          drive straight at it and on through `overshoot` metres
  wait   seconds         stand still
  back   distance        reverse
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass

from agents.worker_sim import robots as rb
from agents.worker_sim.catalog import build_learned, is_learned
from agents.worker_sim.geometry import wrap_angle
from agents.worker_sim.layout import Layout, PlacedObject
from agents.worker_sim.scenario import ScenarioSpec, Step
from team.messages import TaskMode, WorkerCommand, WorkerState

REACH = 0.62  # m from the cart centre to the grasp point when picking from the floor
STANDOFF = 0.35  # m: line up this far before the final approach
DRIVE_SPEED = 0.35  # m/s cruising
APPROACH_SPEED = 0.15  # m/s on the last stretch
POSITION_TOLERANCE = 0.03  # m
HEADING_TOLERANCE = 0.03  # rad
JOINT_TOLERANCE = 0.01  # rad
HOVER = 0.12  # m above the grasp height before descending
GRASP_TIMEOUT_S = 3.0
CREEP = 0.15  # m: closer than this the operator only inches forward or back
# m: lining up from this near where the cart will stand, the whole drive is the approach;
# from farther, the drive to the standoff point is navigation (the task mode's ground truth)
APPROACH_RANGE = 1.0


@dataclass(frozen=True, slots=True)
class Control:
    linear: float = 0.0
    angular: float = 0.0
    arm: tuple[float, ...] = ()
    gripper: float = 0.0


Script = Generator[Control, WorkerState, WorkerState]


@dataclass(frozen=True, slots=True)
class ObjectInfo:
    """What the operator knows of an object: where it was put and how to hold it."""

    position: tuple[float, float]
    yaw: float
    size: tuple[float, float, float]
    grip_height: float
    long_axis: bool  # lying with a length worth aligning the gripper to


def object_info(obj: PlacedObject) -> ObjectInfo:
    if is_learned(obj.cls):
        shape = build_learned(obj.cls, obj.shape_seed, obj.scale, obj.colour, obj.upright)
        size, grip = shape.size, shape.grip_height
    else:
        size, grip = (0.25, 0.25, 0.25), 0.12
    return ObjectInfo(obj.position, obj.yaw, size, grip, size[0] > 1.5 * size[1])


class ScriptedOperator:
    def __init__(
        self,
        spec: ScenarioSpec,
        layout: Layout,
        control_hz: float = 30.0,
        limits: rb.WorkerLimits | None = None,
    ) -> None:
        self.spec = spec
        self.layout = layout
        self.dt = 1.0 / control_hz
        self.limits = limits or rb.WorkerLimits()
        self.info = {o.name: object_info(o) for o in layout.objects}
        self.seq = 0
        self.step_index = -1
        self.step_name = ""
        self.done = False
        self.failed = ""
        # What the plan is doing now, the ground truth of the task mode (DESIGN §7): for the
        # evaluation only, which compares the wide view's estimate with it.
        self.phase = TaskMode.NAVIGATION
        self._arm = tuple(rb.stow_pose())
        self._gripper = 0.0
        self._held: ObjectInfo | None = None
        self._script: Generator[Control, WorkerState, None] | None = None
        self._last = Control()

    # --- the public face ----------------------------------------------------------

    def command(self, state: WorkerState, sent_wall: float = 0.0) -> WorkerCommand:
        control = self._next(state)
        self.seq += 1
        return WorkerCommand(
            seq=self.seq,
            sent_wall=sent_wall,
            linear=control.linear,
            angular=control.angular,
            arm=list(control.arm),
            gripper=control.gripper,
            source="scripted_operator",
        )

    def _next(self, state: WorkerState) -> Control:
        if self._script is None:
            script = self._plan()
            self._script = script
            self._last = next(script)
            return self._last
        if self.done:
            return Control(arm=self._arm, gripper=self._gripper)
        try:
            self._last = self._script.send(state)
        except StopIteration:
            self.done = True
            self.phase = TaskMode.NAVIGATION
            self._last = Control(arm=self._arm, gripper=self._gripper)
        return self._last

    # --- the plan -------------------------------------------------------------------

    def _plan(self) -> Generator[Control, WorkerState, None]:
        state = yield self._hold()
        for i, step in enumerate(self.spec.operator):
            self.step_index, self.step_name = i, step.do
            verb: Callable[[WorkerState, Step], Script] = getattr(self, f"_do_{step.do}")
            state = yield from verb(state, step)

    def _hold(self, linear: float = 0.0, angular: float = 0.0) -> Control:
        return Control(linear, angular, self._arm, self._gripper)

    # primitives: each takes the latest state and returns the latest state when it ends

    def _wait(
        self, state: WorkerState, seconds: float
    ) -> Generator[Control, WorkerState, WorkerState]:
        end = state.stamp + seconds
        while state.stamp < end:
            state = yield self._hold()
        return state

    def _turn_to(
        self, state: WorkerState, heading: float
    ) -> Generator[Control, WorkerState, WorkerState]:
        while True:
            err = wrap_angle(heading - state.pose[2])
            if abs(err) < HEADING_TOLERANCE and abs(state.velocity[2]) < 0.1:
                return state
            state = yield self._hold(angular=self._turn_rate(err))

    def _turn_rate(self, err: float) -> float:
        # slow down so that the angular deceleration limit can stop the turn on target
        w_max = self.limits.max_angular
        a = self.limits.max_angular_accel
        w = min(w_max, math.sqrt(2 * a * abs(err) * 0.5), 3.0 * abs(err) + 0.05)
        return math.copysign(w, err)

    def _drive_to(
        self, state: WorkerState, point: tuple[float, float], speed: float, *, reverse: bool = False
    ) -> Generator[Control, WorkerState, WorkerState]:
        """Turn towards the point, drive to it, steering on the way; stop on it.
        A point a short way behind is reached in reverse, as a driver would."""
        dx, dy = point[0] - state.pose[0], point[1] - state.pose[1]
        behind = math.cos(math.atan2(dy, dx) - state.pose[2]) < -0.5
        reverse = reverse or (behind and math.hypot(dx, dy) < 0.6)
        while True:
            dx, dy = point[0] - state.pose[0], point[1] - state.pose[1]
            dist = math.hypot(dx, dy)
            along = dx * math.cos(state.pose[2]) + dy * math.sin(state.pose[2])
            if dist < POSITION_TOLERANCE or (dist < CREEP and abs(along) < POSITION_TOLERANCE):
                break
            if dist < CREEP:
                # nearly there: creep along the heading instead of turning on the spot;
                # the arm makes up the few centimetres to the side
                state = yield self._hold(max(-0.1, min(0.1, 1.5 * along)), 0.0)
                continue
            bearing = math.atan2(dy, dx)
            if reverse:
                bearing = wrap_angle(bearing + math.pi)
            err = wrap_angle(bearing - state.pose[2])
            if abs(err) > 0.3 and dist > 0.08:
                state = yield from self._turn_to(state, bearing)
                continue
            # stop on the point within the deceleration limit
            v_stop = math.sqrt(2 * self.limits.max_linear_accel * dist * 0.6)
            v = min(speed, v_stop, 1.5 * dist + 0.03) * max(math.cos(err), 0.0)
            w = 0.0 if dist < 0.08 else max(-1.0, min(1.0, 2.5 * err))
            state = yield self._hold(-v if reverse else v, w)
        while abs(state.velocity[0]) + abs(state.velocity[1]) > 0.01:
            state = yield self._hold()
        return state

    def _move_arm(
        self, state: WorkerState, q: tuple[float, ...], gripper: float | None = None
    ) -> Generator[Control, WorkerState, WorkerState]:
        self._arm = q
        if gripper is not None:
            self._gripper = gripper
        while True:
            arm_ok = len(state.arm) == len(q) and all(
                abs(a - b) < JOINT_TOLERANCE for a, b in zip(state.arm, q, strict=True)
            )
            if arm_ok and abs(state.gripper - self._gripper) < 0.02:
                return state
            state = yield self._hold()

    def _reach(
        self, state: WorkerState, point: tuple[float, float, float], roll: float = 0.0
    ) -> Generator[Control, WorkerState, WorkerState]:
        """Put the grasp point on a world point, computed from where the cart really is."""
        x, y, yaw = state.pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = point[0] - x, point[1] - y
        local = (c * dx + s * dy, -s * dx + c * dy, point[2])
        q = rb.arm_inverse(local, roll)
        if q is None:
            self.failed = f"step {self.step_index} ({self.step_name}): {point} out of reach"
            q = rb.arm_inverse(rb.STOW_POINT)
            assert q is not None
        return (yield from self._move_arm(state, q))

    def _line_up(
        self, state: WorkerState, target: tuple[float, float], heading: float, speed: float
    ) -> Generator[Control, WorkerState, WorkerState]:
        """Bring the cart to where the grasp point can reach `target` straight ahead: the
        slow last stretch is the approach, and so is all of it from nearby."""
        u = (math.cos(heading), math.sin(heading))
        base = (target[0] - REACH * u[0], target[1] - REACH * u[1])
        pre = (base[0] - STANDOFF * u[0], base[1] - STANDOFF * u[1])
        rx, ry = state.pose[0] - base[0], state.pose[1] - base[1]
        along, lateral = rx * u[0] + ry * u[1], -rx * u[1] + ry * u[0]
        lined_up = (
            along < -0.05 and abs(lateral) < 0.12 and abs(wrap_angle(state.pose[2] - heading)) < 0.4
        )
        near = math.dist(state.pose[:2], base) <= APPROACH_RANGE
        self.phase = TaskMode.APPROACH if near else TaskMode.NAVIGATION
        if not lined_up:  # already on the approach line: no detour to the standoff point
            state = yield from self._drive_to(state, pre, speed or DRIVE_SPEED)
        state = yield from self._turn_to(state, heading)
        self.phase = TaskMode.APPROACH
        state = yield from self._drive_to(state, base, APPROACH_SPEED)
        return (yield from self._turn_to(state, heading))

    def _approach_heading(self, state: WorkerState, info: ObjectInfo) -> float:
        ox, oy = info.position
        direct = math.atan2(oy - state.pose[1], ox - state.pose[0])
        if not info.long_axis:
            return direct
        # come in square to a long object, from the side the robot is on
        a = info.yaw + math.pi / 2
        return a if math.cos(wrap_angle(a - direct)) >= 0 else wrap_angle(a + math.pi)

    def _roll_for(self, state: WorkerState, info: ObjectInfo) -> float:
        """Wrist roll that closes the fingers across a long object's axis."""
        if not info.long_axis:
            return 0.0
        x, y, yaw = state.pose
        q1 = math.atan2(
            -math.sin(yaw) * (info.position[0] - x) + math.cos(yaw) * (info.position[1] - y),
            math.cos(yaw) * (info.position[0] - x)
            + math.sin(yaw) * (info.position[1] - y)
            - rb.TURRET_X,
        )
        closing = yaw + q1  # the fingers close along the arm's heading with roll 0
        wanted = info.yaw + math.pi / 2
        # the roll axis points down: a positive roll turns the fingers clockwise seen from above
        roll = wrap_angle(closing - wanted)
        if roll > math.pi / 2:
            roll -= math.pi
        elif roll < -math.pi / 2:
            roll += math.pi
        return roll

    # verbs

    def _do_wait(self, state: WorkerState, step: Step) -> Script:
        self.phase = TaskMode.NAVIGATION
        return (yield from self._wait(state, step.seconds))

    def _do_via(self, state: WorkerState, step: Step) -> Script:
        self.phase = TaskMode.NAVIGATION
        for point in step.points:
            state = yield from self._drive_to(state, point, step.speed or DRIVE_SPEED)
        return state

    def _do_back(self, state: WorkerState, step: Step) -> Script:
        self.phase = TaskMode.NAVIGATION
        x, y, yaw = state.pose
        point = (x - step.distance * math.cos(yaw), y - step.distance * math.sin(yaw))
        return (yield from self._drive_to(state, point, step.speed or APPROACH_SPEED, reverse=True))

    def _do_ram(self, state: WorkerState, step: Step) -> Script:
        self.phase = TaskMode.NAVIGATION
        info = self.info[step.object]
        ox, oy = info.position
        heading = math.atan2(oy - state.pose[1], ox - state.pose[0])
        state = yield from self._turn_to(state, heading)
        dist = math.hypot(ox - state.pose[0], oy - state.pose[1]) + step.overshoot
        end = (state.pose[0] + dist * math.cos(heading), state.pose[1] + dist * math.sin(heading))
        speed = step.speed or DRIVE_SPEED
        # an operator who does not see the obstacle: full speed, no slowing down near it
        while math.hypot(end[0] - state.pose[0], end[1] - state.pose[1]) > POSITION_TOLERANCE:
            rest = math.hypot(end[0] - state.pose[0], end[1] - state.pose[1])
            state = yield self._hold(min(speed, 1.5 * rest + 0.03), 0.0)
        return (yield from self._wait(state, 0.5))

    def _do_pick(self, state: WorkerState, step: Step) -> Script:
        info = self.info[step.object]
        heading = self._approach_heading(state, info)
        state = yield from self._move_arm(state, tuple(rb.stow_pose()), gripper=0.0)
        state = yield from self._line_up(state, info.position, heading, step.speed)
        roll = self._roll_for(state, info)
        ox, oy = info.position
        self.phase = TaskMode.MANIPULATION
        state = yield from self._reach(state, (ox, oy, info.grip_height + HOVER), roll)
        state = yield from self._reach(state, (ox, oy, info.grip_height), roll)
        self.phase = TaskMode.GRASP
        self._gripper = 1.0
        end = state.stamp + GRASP_TIMEOUT_S
        while not state.holding and state.stamp < end:
            state = yield self._hold()
        if not state.holding:
            self.failed = (
                f"step {self.step_index} (pick {step.object}): the gripper closed on nothing"
            )
        self._held = info
        self.phase = TaskMode.MANIPULATION
        state = yield from self._reach(state, (ox, oy, info.grip_height + HOVER), roll)
        carry = rb.arm_inverse(rb.CARRY_POINT)
        assert carry is not None
        return (yield from self._move_arm(state, carry))

    def _set_down(
        self, state: WorkerState, point: tuple[float, float], height: float, step: Step
    ) -> Generator[Control, WorkerState, WorkerState]:
        heading = math.atan2(point[1] - state.pose[1], point[0] - state.pose[0])
        state = yield from self._line_up(state, point, heading, step.speed)
        self.phase = TaskMode.MANIPULATION
        state = yield from self._reach(state, (point[0], point[1], height + HOVER))
        state = yield from self._reach(state, (point[0], point[1], height))
        self.phase = TaskMode.RELEASE
        state = yield from self._move_arm(state, self._arm, gripper=0.0)
        state = yield from self._wait(state, 0.3)
        self._held = None
        self.phase = TaskMode.MANIPULATION
        state = yield from self._reach(state, (point[0], point[1], height + HOVER))
        state = yield from self._move_arm(state, tuple(rb.stow_pose()))
        return (yield from self._do_back(state, Step(do="back", distance=0.3)))

    def _do_place(self, state: WorkerState, step: Step) -> Script:
        dest = self.info[step.object]
        held = self._held
        height = (held.grip_height if held else 0.05) + 0.01
        point = (dest.position[0] + step.offset[0], dest.position[1] + step.offset[1])
        return (yield from self._set_down(state, point, height, step))

    def _do_peg(self, state: WorkerState, step: Step) -> Script:
        holder = self.info[step.object]
        held = self._held
        # the held object's bottom 2 cm inside the holder's rim, then let go
        height = holder.size[2] - 0.02 + (held.grip_height if held else 0.15)
        return (yield from self._set_down(state, holder.position, height, step))


def run_episode(
    spec: ScenarioSpec,
    episode: int = 0,
    *,
    max_time_s: float | None = None,
    render_every: int = 0,
) -> tuple[object, ScriptedOperator]:
    """Run one scenario episode in-process, headless; returns (site truth at the end, operator)."""
    from agents.worker_sim.scenario import resolve
    from agents.worker_sim.site import Site

    layout = resolve(spec, episode)
    with Site(layout, episode=episode) as site:
        operator = ScriptedOperator(spec, layout, site.config.control_hz)
        limit = max_time_s if max_time_s is not None else spec.task.time_limit_s
        while not site.judge.done and site.time < limit:
            site.apply_worker_command(operator.command(site.worker_state()))
            site.step()
            if render_every and site.step_count % render_every == 0:
                for cam in site.due_cameras():
                    site.render(cam)
        return site.truth(), operator
