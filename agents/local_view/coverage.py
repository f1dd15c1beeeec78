"""Several local monitors share the ROI out between them (DESIGN §7, several local monitors).

There is no central planner: every monitor publishes on `P/<m>/coverage` what it undertakes
to show, and every monitor computes the same split from the same inputs — the wide view's
proposal (its members by id) and the monitors' latest coverage messages (their poses and
what they covered) — with one deterministic rule, `assign_coverage`:

- the main monitor (the operator's main view) takes every member it can see: it shows as
  much of the ROI as one view can, as a lone monitor does;
- the other monitors split the members into at most one group each: members closer than
  `span_m` (the spread one view frames well) stay together, and groups merge, closest
  first, until there are no more than the monitors; the groups go to the monitors by a
  cost assignment (scipy's linear_sum_assignment) on the distance from each monitor to
  each group, less a bonus for the members it already covers (so the split does not flip
  on small moves), costs rounded to `cost_quantum_m` so that two monitors whose copies of
  a pose differ by a few millimetres still agree, and ties broken by name (the monitor
  first by name takes the group first by its smallest member id);
- a monitor left without a group backs the main one up: it takes every member it can see,
  from a spot of its own (teammates' targets are kept clear of, `spot_radius_m`);
- a member only some monitors can see (`sees`) goes only to one of them;
- while no live monitor is the main one (it died, or has not spoken yet), the first live one
  by name stands in for it: the whole ROI stays someone's.

So every member is undertaken by the main monitor and, where the ROI spreads, by one other;
no two non-main monitors chase the same member, and no two chase the same spot.

`CoverageBook` keeps the teammates' coverage messages: a message from a monitor the team
file does not list, whose expiry has passed (or lies absurdly far ahead), or that names
members the proposal does not have, is ignored and counted. A teammate whose message
expired or whose liveliness token went away is gone: the split is computed without it at
the next tick, so the others re-cover what it showed.

Pure: no bus, no clock (the caller says the time); scipy and the standard library only.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from team.messages import Coverage, Pose2

__all__ = [
    "CoverageBook",
    "CoverageParams",
    "MemberSpot",
    "MonitorState",
    "assign_coverage",
    "group_members",
]

#: Cost of a group a monitor cannot see every member of (m): never chosen while any other will do.
UNSEEN_COST_M = 1.0e4
#: Expiries further ahead than this (s) are not a monitor's promise but a broken clock.
MAX_EXPIRY_AHEAD_S = 30.0


@dataclass(frozen=True, slots=True)
class CoverageParams:
    # This monitor is the operator's main view (DESIGN §7); none says so: the team file's first.
    main: bool = False
    # A coverage message holds for this long (s, wall clock) unless renewed; teammates
    # re-cover what it named once it passes (the 3 s take-over leaves travel time).
    expiry_s: float = 1.0
    # How often a monitor renews its coverage message (s).
    publish_period_s: float = 0.2
    # Members farther apart than this (m, on the floor) are not asked of one non-main view:
    # a view from 1.5-2.5 m frames about this much of the floor (58° across).
    span_m: float = 1.4
    # A monitor's cost for a group it already covers part of is lower by this (m): hysteresis.
    keep_bonus_m: float = 0.5
    # Costs are compared rounded to this (m), so copies of a pose a few mm apart agree.
    cost_quantum_m: float = 0.05
    # A teammate's target counts as a disc of this radius (m) that candidate viewpoints keep
    # the safety distance from, as from its base: no two monitors chase the same spot.
    spot_radius_m: float = 0.18
    # How often a monitor asks who is alive (liveliness tokens, s).
    liveliness_period_s: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "expiry_s",
            "publish_period_s",
            "span_m",
            "cost_quantum_m",
            "liveliness_period_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"coverage.{name} must be > 0, got {value!r}")
        for name in ("keep_bonus_m", "spot_radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"coverage.{name} must be >= 0, got {value!r}")
        if self.publish_period_s >= self.expiry_s:
            raise ValueError("coverage.publish_period_s must be shorter than coverage.expiry_s")


@dataclass(frozen=True, slots=True)
class MemberSpot:
    """An ROI member as the split sees it: its wide-view id and where it stands."""

    id: int
    xy: tuple[float, float]


@dataclass(frozen=True, slots=True)
class MonitorState:
    """A live monitor as the split sees it (from its latest coverage message)."""

    name: str
    pose: Pose2
    covering: frozenset[int] = frozenset()  # what it undertook last
    main: bool = False


def _span(points: Sequence[tuple[float, float]]) -> float:
    """The largest distance between two of the points (0 for one)."""
    return max((math.dist(a, b) for a in points for b in points), default=0.0)


def group_members(
    members: Sequence[MemberSpot],
    groups_at_most: int,
    span_m: float,
    seen_by: Mapping[int, frozenset[str]] | None = None,
) -> list[tuple[int, ...]]:
    """Members in groups one view each: complete-linkage, closest pair first, merging while
    there are more groups than `groups_at_most` or a merge keeps within `span_m`. Two groups
    no one monitor can see all of (`seen_by`: member -> monitors) never merge. Deterministic:
    ties go to the groups first by their smallest id. Groups sorted by their smallest id."""
    if groups_at_most < 1 or not members:
        return []
    where = {m.id: m.xy for m in members}
    groups: list[tuple[int, ...]] = [(m.id,) for m in sorted(members, key=lambda m: m.id)]

    def viewers(group: Iterable[int]) -> frozenset[str] | None:
        if seen_by is None:
            return None
        sets = [seen_by.get(i) for i in group]
        known = [s for s in sets if s is not None]
        return frozenset.intersection(*known) if known else None

    while len(groups) > 1:
        best: tuple[float, int, int] | None = None
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                merged = groups[a] + groups[b]
                seeing = viewers(merged)
                if seeing is not None and not seeing:
                    continue
                span = _span([where[i] for i in merged])
                if best is None or span < best[0] - 1e-12:
                    best = (span, a, b)
        if best is None:
            break
        span, a, b = best
        if span > span_m and len(groups) <= groups_at_most:
            break
        merged = tuple(sorted(groups[a] + groups[b]))
        groups = [g for i, g in enumerate(groups) if i not in (a, b)] + [merged]
        groups.sort(key=lambda g: g[0])
    return groups


def assign_coverage(
    members: Sequence[MemberSpot],
    monitors: Sequence[MonitorState],
    params: CoverageParams,
    sees: Mapping[str, frozenset[int]] | None = None,
) -> dict[str, frozenset[int]]:
    """Which members each live monitor undertakes to show (see the module's docstring).

    `sees`: monitor -> the members it can see at all (absent: every member). The result
    names every monitor given, an empty set where there is nothing for it; the same inputs
    in any order give the same result."""
    ordered = sorted(monitors, key=lambda s: s.name)
    if not ordered:
        return {}
    ids = sorted(m.id for m in members)

    def visible_to(name: str) -> frozenset[int]:
        if sees is None or name not in sees:
            return frozenset(ids)
        return frozenset(ids) & sees[name]

    flagged = [s for s in ordered if s.main]
    main = flagged[0] if flagged else ordered[0]
    out: dict[str, frozenset[int]] = {s.name: frozenset() for s in ordered}
    out[main.name] = visible_to(main.name)
    helpers = [s for s in ordered if s.name != main.name]
    if not helpers or not ids:
        return out

    seen_by: dict[int, frozenset[str]] | None = None
    if sees is not None:
        seen_by = {i: frozenset(s.name for s in helpers if i in visible_to(s.name)) for i in ids}
        # A member no helper can see is the main monitor's alone: not grouped here.
        members = [m for m in members if seen_by[m.id]]
    groups = group_members(members, len(helpers), params.span_m, seen_by)
    where = {m.id: np.asarray(m.xy, dtype=np.float64) for m in members}
    cost = np.zeros((len(helpers), len(groups)))
    for i, helper in enumerate(helpers):
        xy = np.asarray(helper.pose[:2], dtype=np.float64)
        can_see = visible_to(helper.name)
        for j, group in enumerate(groups):
            centroid = np.mean([where[k] for k in group], axis=0)
            c = float(np.linalg.norm(centroid - xy))
            if helper.covering & set(group):
                c -= params.keep_bonus_m
            if not set(group) <= can_see:
                c += UNSEEN_COST_M
            quantum = params.cost_quantum_m
            # Ties by name: among equal costs the identity pairing (helper k by name, group k
            # by smallest id) is the one cheapest by this tie-break, which stays below a quantum.
            cost[i, j] = round(c / quantum) * quantum + 1e-4 * quantum * abs(i - j)
    rows, cols = linear_sum_assignment(cost)
    taken = set()
    for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
        if cost[i, j] >= UNSEEN_COST_M / 2:
            continue
        out[helpers[i].name] = frozenset(groups[j])
        taken.add(i)
    for i, helper in enumerate(helpers):
        if i not in taken:  # a spare monitor backs the main one up, from a spot of its own
            out[helper.name] = visible_to(helper.name)
    # Whatever no monitor took (its group went unassigned) goes to a monitor that can see it.
    covered = frozenset().union(*out.values())
    for member in ids:
        if member not in covered:
            for helper in helpers:
                if member in visible_to(helper.name):
                    out[helper.name] = out[helper.name] | {member}
                    break
    return out


@dataclass(slots=True)
class _Heard:
    message: Coverage
    expires_wall: float


@dataclass(slots=True)
class CoverageBook:
    """The teammates' latest coverage messages, checked, with their expiry.

    known: the monitors the team file lists (this one included); me: this monitor's name.
    """

    me: str
    known: frozenset[str]
    heard: dict[str, _Heard] = field(default_factory=dict)
    alive: frozenset[str] | None = None  # liveliness: None until asked once
    ignored: collections.Counter[str] = field(default_factory=collections.Counter)
    joins: int = 0
    losses: int = 0

    def on_message(
        self, msg: Coverage, now_wall: float, proposal_ids: frozenset[int] | None
    ) -> bool:
        """Take a teammate's message; False (and counted by reason) when it is ignored."""
        reason = ""
        if msg.monitor == self.me:
            reason = "own_name"  # our own, heard back, or an impostor: either way not news
        elif msg.monitor not in self.known:
            reason = "unknown_monitor"
        elif msg.expires_wall <= now_wall:
            reason = "stale_expiry"
        elif msg.expires_wall > now_wall + MAX_EXPIRY_AHEAD_S:
            reason = "absurd_expiry"
        elif (
            proposal_ids is not None and msg.based_on >= 0 and not set(msg.members) <= proposal_ids
        ):
            reason = "unknown_members"
        if reason:
            self.ignored[reason] += 1
            return False
        if msg.monitor not in self.heard:
            self.joins += 1
        self.heard[msg.monitor] = _Heard(msg, msg.expires_wall)
        return True

    def on_alive(self, names: Iterable[str]) -> None:
        """The monitors whose liveliness tokens are there now."""
        self.alive = frozenset(names)

    def live(self, now_wall: float) -> list[Coverage]:
        """The teammates' messages that hold now (unexpired, and alive when liveliness has
        been asked); the others are dropped, counted as losses."""
        out = []
        for name in sorted(self.heard):
            heard = self.heard[name]
            gone = heard.expires_wall <= now_wall or (
                self.alive is not None and name not in self.alive
            )
            if gone:
                del self.heard[name]
                self.losses += 1
                continue
            out.append(heard.message)
        return out
