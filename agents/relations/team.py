"""The team's relation model (DESIGN §5, "Beyond the paper"): the path and the task.

The paper's four factors rank a far destination and objects a little off the straight path
low, and its Otsu split takes mid-range objects in. The people the reference panel stands in
for watch footprints: what the robot and its load touch now, what they will sweep over the
next seconds along the robot's tracked motion (curving, not only straight), and where the task
goes once it is close. The team model says that with five named factors, each in [0, 1] and
worth 1/2 exactly at its margin, all from the monitors' own perception (tracked positions,
velocities, sizes and names, the wide view's robot track, and the latched common fate):

Robot footprint: a capsule of radius r_c around the segment from W − a_b u to W + a_f u (u
the robot's heading, from its tracked velocity; a_f covers the gripper), plus a disc of radius
ρ_l = max(ρ_l°, κ_l L_l / 2) around each carried object l (CF_l = 1), held at its offset in
the robot's frame (L_l its tracked long side, κ_l = 1: held at any angle, a carried pipe
reaches half its length each way; ρ_l° its own disc). Object i is a disc of radius
ρ_i = (s_x + s_y) / 4 from its tracked size. gap(i, P) is the least
distance between the object's disc and the robot's footprint at pose P, floored at 0.

Path: the unicycle holding the tracked forward speed v (|v_r|, negative while the robot backs
up: a velocity turned about from one moving frame to the next keeps the heading) and yaw rate ω
(the heading's rate of change, smoothed over the recent frames; `MotionEstimate`):
P(t) = (x(t), y(t), θ(t)), θ(t) = θ_0 + ω t, x(t) = x_0 + (v/ω)(sin θ(t) − sin θ_0),
y(t) = y_0 − (v/ω)(cos θ(t) − cos θ_0) (the straight line when ω → 0), sampled every Δt up to
the horizon H. A robot slower than v_min (|v|) has no path.

**Clearance** (what the robot and its load touch now):
C_i = 2^(−(g_i⁰ / m_n)²), g_i⁰ = gap(i, P(0)), m_n = 0.5 m.

**Sweep** (what they are about to reach along the tracked motion):
S_i = max over t_k ∈ (0, H] of 2^(−(gap(i, P(t_k)) / m_p)²), m_p = 0.3 m, H = 2.5 s. The first
t_k with gap ≤ m_p is the object's time to reach τ_i (reported as `time_to_reach`); S_i ≥ 1/2
exactly when τ_i ≤ H. Objects behind the robot or off its path are never swept: they enter
only through clearance.

**Goal** (the task's target: what the gripper handles): σ_i = E_s(i; tools), the expected
semantic relation of DESIGN §5 against the tool names and the carried side of each partner
pair (pipe, pencil); made sharp, ĝ_i = clip((σ_i − σ_0)/(1 − σ_0), 0, 1), σ_0 = 0.8, so that
only an object named like the goal counts;
G_i = ĝ_i · 2^(−(g_i⁰ / R_g)²) · [v < v_min or cos β_i ≥ c_g], R_g = 1.5 m, β_i the bearing of
O_i off the heading, c_g = 0.8: the target once it is near and the robot heads for it, not a
pipe lying across the site or one it drives past.

**Destination** (where what it handles is going): σᵈ_i = E_s(i; partners), against the
partners of the tools and of the carried objects' names (`partners`, configured pairs such as
pipe → valve, pencil → holder: the WordNet similarity then finds the valve whatever the
classifier's top-k spread), made sharp as the goal's, ĝᵈ_i;
D_i = ĝᵈ_i · 2^(−(gᶜ_i / R_d)²) · [v < v_min or cos β_i ≥ c_d], R_d = 1.5 m, gᶜ_i the
gap between the object's disc and the robot's capsule alone (the cart and gripper, not the
load: how far the gripper is from putting it there), c_d = −1 (any bearing): the destination
counts once it is near whichever way the robot drives to get round to it (peg-in-hole's robot
fetches the pencil by a waypoint that leaves the holder 40–50° off its heading).

**Common fate**: CF_i as DESIGN §5 (latched), worth 1.

**Relation value**: E_i = max(CF_i, C_i, S_i, G_i, D_i) over the kept factors (ablation: a dropped
factor is left out of the max).

**ROI** (the selection step, in place of Otsu): an object enters when E_i ≥ T_in = 1/2 (the
factors' margins) and, once a member, stays while E_i ≥ T_out = 0.4 (hysteresis: a member
at its margin does not flicker out with the tracker's noise).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final, Literal, TypeVar, get_args

import numpy as np
import numpy.typing as npt

from agents.relations.params import RelationParams, kept_subset

TeamFactor = Literal["common_fate", "clearance", "sweep", "goal", "destination"]
#: The team model's factors, in the order the module's docstring introduces them.
TEAM_FACTORS: Final[tuple[TeamFactor, ...]] = get_args(TeamFactor)
ALL_TEAM_FACTORS: Final[frozenset[TeamFactor]] = frozenset(TEAM_FACTORS)
#: Every factor is worth this at its margin; the ROI's entry threshold.
AT_MARGIN: Final = 0.5

FloatArray = npt.NDArray[np.float64]
K = TypeVar("K", bound=Hashable)


def check_team_factors(kept: Iterable[str]) -> frozenset[TeamFactor]:
    """A non-empty subset of TEAM_FACTORS, or one clear error."""
    return kept_subset(kept, TEAM_FACTORS, "team factors")


def margin_value(gap: npt.ArrayLike, margin: float) -> FloatArray:
    """2^(−(gap / margin)²): 1 at contact, 1/2 at the margin, falling fast beyond it."""
    g = np.maximum(np.asarray(gap, dtype=np.float64), 0.0) / margin
    value: FloatArray = np.exp2(-(g * g))
    return value


@dataclass(frozen=True, slots=True)
class Motion:
    """The robot's tracked motion: heading θ (rad), forward speed v (m/s, negative while it
    backs up), yaw rate ω (rad/s)."""

    heading: float
    speed: float
    yaw_rate: float


class MotionEstimate:
    """Heading, signed forward speed and yaw rate from the robot track's velocities.

    The heading is the velocity's direction while the robot moves faster than v_min and is
    held while it stands. A cart cannot turn about in one frame: a velocity more than
    `reverse_angle` off the heading it held while moving at most `reverse_within_s` ago is
    the robot *backing up*, so the heading stays and the speed is negative (the capsule
    keeps its gripper end where it was, the path runs backwards); after a longer stop it may
    have turned on the spot, and the velocity gives the heading again. The yaw rate is the
    heading's change per second, smoothed by an exponential filter of time constant `tau_s`
    (the tracker's velocities are noisy) and clamped to ±max_yaw_rate; it decays to 0 while
    the robot stands.
    """

    def __init__(
        self,
        v_min: float,
        tau_s: float = 0.4,
        max_yaw_rate: float = 1.5,
        reverse_angle: float = math.radians(120.0),
        reverse_within_s: float = 0.0,
    ) -> None:
        self.v_min = v_min
        self.tau_s = tau_s
        self.max_yaw_rate = max_yaw_rate
        self.reverse_angle = reverse_angle
        self.reverse_within_s = reverse_within_s
        self.heading = 0.0
        self.yaw_rate = 0.0
        self._stamp: float | None = None
        self._moving = False
        self._last_moving: float | None = None  # stamp of the last frame it moved

    def update(self, stamp: float, velocity: Sequence[float]) -> Motion:
        vx, vy = float(velocity[0]), float(velocity[1])
        speed = math.sqrt(vx * vx + vy * vy)
        dt = 0.0 if self._stamp is None else stamp - self._stamp
        self._stamp = stamp
        if not (math.isfinite(speed) and math.isfinite(dt)):
            return Motion(self.heading, 0.0, 0.0)
        if speed >= self.v_min:
            heading, forward = math.atan2(vy, vx), speed
            off = abs(math.remainder(heading - self.heading, math.tau))
            recent = self._last_moving is not None and (
                self._moving or stamp - self._last_moving <= self.reverse_within_s
            )
            if recent and off > self.reverse_angle:  # backing up
                heading, forward = math.remainder(heading + math.pi, math.tau), -speed
            if self._moving and dt > 0.0:
                turn = math.remainder(heading - self.heading, math.tau) / dt
                turn = min(self.max_yaw_rate, max(-self.max_yaw_rate, turn))
                k = 1.0 - math.exp(-dt / self.tau_s)
                self.yaw_rate += k * (turn - self.yaw_rate)
            self.heading = heading
            self._moving, self._last_moving = True, stamp
            return Motion(self.heading, forward, self.yaw_rate)
        self._moving = False
        if dt > 0.0:
            self.yaw_rate *= math.exp(-dt / self.tau_s)
        return Motion(self.heading, speed, self.yaw_rate)


def path_poses(xy: Sequence[float], motion: Motion, horizon_s: float, step_s: float) -> FloatArray:
    """(K + 1, 3) poses (x, y, θ) of the unicycle at t = 0, Δt, …, H (row 0: now)."""
    k = int(round(horizon_s / step_s))
    t = np.arange(k + 1, dtype=np.float64) * step_s
    x0, y0, th0, v, w = float(xy[0]), float(xy[1]), motion.heading, motion.speed, motion.yaw_rate
    theta = th0 + w * t
    if abs(w) < 1e-6:
        x = x0 + v * t * math.cos(th0)
        y = y0 + v * t * math.sin(th0)
    else:
        x = x0 + (v / w) * (np.sin(theta) - math.sin(th0))
        y = y0 - (v / w) * (np.cos(theta) - math.cos(th0))
    return np.stack([x, y, theta], -1)


def footprint_gaps(
    poses: FloatArray,
    object_xy: FloatArray,
    object_radius: FloatArray,
    load_offsets: FloatArray,
    load_radius: FloatArray,
    params: RelationParams,
) -> FloatArray:
    """(K + 1, N) gaps (m, floored at 0) between each object's disc and the robot's footprint
    (capsule plus carried discs) at each pose; offsets are in the robot's frame at pose 0."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])  # (K,)
    ox = object_xy[None, :, 0] - poses[:, 0, None]  # (K, N)
    oy = object_xy[None, :, 1] - poses[:, 1, None]
    along = c[:, None] * ox + s[:, None] * oy  # in the robot's frame
    across = -s[:, None] * ox + c[:, None] * oy
    on_spine = np.clip(along, -params.robot_back, params.robot_front)
    gap = np.sqrt((along - on_spine) ** 2 + across**2) - params.robot_radius
    for (lx, ly), radius in zip(load_offsets, load_radius, strict=True):
        load_gap = np.sqrt((along - lx) ** 2 + (across - ly) ** 2) - radius
        gap = np.minimum(gap, load_gap)
    out: FloatArray = np.maximum(gap - object_radius[None, :], 0.0)
    return out


def partner_names(
    carried_names: Iterable[str], tool_names: Iterable[str], partners: Mapping[str, Sequence[str]]
) -> tuple[str, ...]:
    """Where the task goes: the partners of the tools and of what is carried, by name."""
    wanted: list[str] = []
    for name in (*tool_names, *carried_names):
        for partner in partners.get(name, ()):
            if partner not in wanted:
                wanted.append(partner)
    return tuple(wanted)


def parse_partners(pairs: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """("pipe:valve", "pencil:holder") → {"pipe": ("valve",), "pencil": ("holder",)}."""
    out: dict[str, list[str]] = {}
    for pair in pairs:
        carried, sep, partner = pair.partition(":")
        if not sep or not carried.strip() or not partner.strip():
            raise ValueError(f"partners take 'carried:destination', got {pair!r}")
        out.setdefault(carried.strip(), []).append(partner.strip())
    return {k: tuple(v) for k, v in out.items()}


def goal_sharpness(similarity: npt.ArrayLike, floor: float) -> FloatArray:
    """ĝ = clip((σ − σ_0) / (1 − σ_0), 0, 1): only names close to the goal's count."""
    sharp: FloatArray = np.clip((np.asarray(similarity, np.float64) - floor) / (1.0 - floor), 0, 1)
    return sharp


@dataclass(frozen=True)
class TeamTable:
    """Per-object values of the team model for one frame (row i is object i)."""

    cf: npt.NDArray[np.bool_]
    clearance: FloatArray
    sweep: FloatArray
    goal: FloatArray
    destination: FloatArray
    time_to_reach: FloatArray  # s; inf when not reached within the horizon
    e: FloatArray


def team_relations(
    robot_xy: Sequence[float],
    motion: Motion,
    object_xy: npt.ArrayLike,
    object_radius: npt.ArrayLike,
    common_fate: npt.ArrayLike,
    goal_similarity: npt.ArrayLike,
    params: RelationParams,
    *,
    kept: Iterable[str] = ALL_TEAM_FACTORS,
    object_length: npt.ArrayLike | None = None,
    destination_similarity: npt.ArrayLike | None = None,
) -> TeamTable:
    """The five factors and E of the module docstring for N objects at once.

    goal_similarity: σ_i against the tools; destination_similarity: σᵈ_i against the
    partners (None: no destination, D = 0). object_length: each object's long side (m); a
    carried object's disc is half of it (it may be held at any angle). Without it the load's
    disc is its own ρ_i."""
    factors = check_team_factors(kept)
    xy = np.asarray(object_xy, dtype=np.float64).reshape(-1, 2)
    radius = np.asarray(object_radius, dtype=np.float64).reshape(-1)
    cf = np.asarray(common_fate, dtype=np.bool_).reshape(-1)
    n = xy.shape[0]
    reach = radius
    if object_length is not None:
        long_side = np.asarray(object_length, dtype=np.float64).reshape(-1)
        reach = np.maximum(radius, params.load_reach * long_side / 2.0)
    moving = abs(motion.speed) >= params.v_min
    horizon = params.sweep_horizon_s if moving else 0.0
    poses = path_poses(robot_xy, motion, horizon, params.sweep_step_s)
    c0, s0 = math.cos(motion.heading), math.sin(motion.heading)
    rel = xy[cf] - np.asarray(robot_xy[:2], dtype=np.float64)
    load = np.stack([c0 * rel[:, 0] + s0 * rel[:, 1], -s0 * rel[:, 0] + c0 * rel[:, 1]], -1)
    gaps = footprint_gaps(poses, xy, radius, load.reshape(-1, 2), reach[cf], params)
    gaps[:, cf] = 0.0  # what it carries is part of the footprint
    clearance = margin_value(gaps[0], params.near_margin)
    if gaps.shape[0] > 1:
        ahead = gaps[1:]
        sweep = margin_value(ahead.min(axis=0), params.path_margin)
        reached = ahead <= params.path_margin
        first = np.argmax(reached, axis=0)
        time_to_reach = np.where(reached.any(axis=0), (first + 1) * params.sweep_step_s, np.inf)
    else:
        sweep = np.zeros(n)
        time_to_reach = np.full(n, np.inf)
    sharp = goal_sharpness(goal_similarity, params.goal_similarity_floor)
    goal = sharp * margin_value(gaps[0], params.goal_reach_m)
    rx, ry = xy[:, 0] - float(robot_xy[0]), xy[:, 1] - float(robot_xy[1])
    d = np.sqrt(rx * rx + ry * ry)
    cos_bearing = np.divide(c0 * rx + s0 * ry, d, out=np.ones(n), where=d > 0.0)
    if moving:  # a goal counts once the robot heads for it (within the heading cone)
        goal = np.where(cos_bearing >= params.goal_heading_cos, goal, 0.0)
    destination = np.zeros(n)
    if destination_similarity is not None:
        no_load = np.zeros((0, 2))
        capsule_gap = footprint_gaps(poses[:1], xy, radius, no_load, np.zeros(0), params)[0]
        sharp_d = goal_sharpness(destination_similarity, params.goal_similarity_floor)
        destination = sharp_d * margin_value(capsule_gap, params.destination_reach_m)
        if moving:
            destination = np.where(cos_bearing >= params.destination_heading_cos, destination, 0.0)
        destination[cf] = 0.0  # what it carries is no destination of its own
    e = np.zeros(n)
    if "common_fate" in factors:
        e = np.maximum(e, cf.astype(np.float64))
    if "clearance" in factors:
        e = np.maximum(e, clearance)
    if "sweep" in factors:
        e = np.maximum(e, sweep)
    if "goal" in factors:
        e = np.maximum(e, goal)
    if "destination" in factors:
        e = np.maximum(e, destination)
    return TeamTable(cf, clearance, sweep, goal, destination, time_to_reach, e)


def select_with_hysteresis(
    values: Mapping[K, float], previous: Iterable[K], *, enter: float, stay: float
) -> frozenset[K]:
    """Members: E ≥ enter, or E ≥ stay for last frame's members (no flicker at a margin)."""
    was = set(previous)
    return frozenset(k for k, e in values.items() if e >= enter or (k in was and e >= stay))
