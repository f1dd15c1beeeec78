"""The ROI merge of DESIGN §7: the wide view's proposal and the local view's own objects.

1. Association: the proposal's members (and the wide view's other tracked objects, when
   known) against the objects the local view sees itself, in the world frame, by gated
   nearest neighbour (one-to-one, `scipy.optimize.linear_sum_assignment`, pairs farther apart
   than the gate are no pair).
2. Merge: members both see (source "both"), members only the wide view has ("wide"), and
   objects only the local view sees — hidden from the wide view — whose relation value E
   passes the local view's own ROI threshold ("local", by `agents.relations.select_roi` over
   the local view's own values), and the wide view's threshold T too.
3. A proposal older than the timeout is no proposal: the local view runs on its own ROI and
   says so (mode "own_roi", based_on −1).

Id scheme: a member the wide view has keeps the wide view's track id. An object only the local
view has gets `LOCAL_ID_OFFSET + its local track id`, so the two never collide as long as the
wide view's ids stay below LOCAL_ID_OFFSET (its tracker counts up from 0 or 1; a million tracks
in one run is far beyond any scenario).

Pure: no clocks (the caller hands in the wall-clock times), no bus.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from agents.relations import select_roi
from team.messages import MergedMember, MergedRoi, RoiProposal, Vec3

#: Local-only members' ids are this plus the local track id (see the module docstring).
LOCAL_ID_OFFSET: Final = 100_000

MergeMode = Literal["merged", "own_roi"]


@dataclass(frozen=True, slots=True)
class LocalObject:
    """An object the local view sees, with the relation value it computed from its own view."""

    id: int  # the local tracker's id
    name: str
    position: Vec3  # world, m
    size: Vec3  # m
    value: float  # E, DESIGN §5, from the local view's own measurements


@dataclass(frozen=True, slots=True)
class MergeParams:
    """`[agents.local_view.settings.merge]`: the ROI protocol and the merge (DESIGN §7)."""

    # Farther apart than this (m, on the floor) a wide and a local object are not the same one.
    gate_m: float = 0.3
    # A proposal received longer ago than this (s, wall clock) is stale (DESIGN §7: 1 s);
    # then the local view runs on its own ROI.
    proposal_timeout_s: float = 1.0
    # Own objects older than this (s, wall clock; the camera stopped) are forgotten.
    local_objects_timeout_s: float = 1.0
    # Wide-view objects and the robot track older than this (s, wall clock) are forgotten.
    wide_objects_timeout_s: float = 1.0
    # Late joiner: how long to wait for the wide view's answer to "the latest proposal?",
    # and how often to ask again while no proposal is fresh.
    query_timeout_s: float = 1.0
    query_retry_s: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "gate_m",
            "proposal_timeout_s",
            "local_objects_timeout_s",
            "wide_objects_timeout_s",
            "query_timeout_s",
            "query_retry_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class MergeResult:
    members: list[MergedMember]
    based_on: int  # the roi_seq merged, −1 on the own ROI
    threshold: float  # the wide view's T when merged, the local view's own T otherwise
    mode: MergeMode
    local_threshold: float  # the local view's own T over its own values
    pairs: dict[int, int]  # wide id -> local track id, for every associated pair
    # Local track ids of the objects the wide view does not see (none within the gate of a
    # wide object), members or not; on the own ROI, every local object.
    hidden: frozenset[int] = frozenset()

    def to_message(self, stamp: float, sent_wall: float, *, override: bool = False) -> MergedRoi:
        """P/local/roi; while the operator holds the robot the mode says "override"."""
        return MergedRoi(
            based_on=self.based_on,
            stamp=stamp,
            threshold=self.threshold,
            members=self.members,
            mode="override" if override else self.mode,
            sent_wall=sent_wall,
        )


def local_member_id(local_id: int) -> int:
    return LOCAL_ID_OFFSET + local_id


def associate(wide_xy: np.ndarray, local_xy: np.ndarray, gate_m: float) -> list[tuple[int, int]]:
    """One-to-one pairs (wide row, local row) minimising the summed floor distance, each pair
    closer than `gate_m`. Inputs are (N, 2) and (M, 2); either may be empty."""
    wide = np.asarray(wide_xy, dtype=np.float64).reshape(-1, 2)
    local = np.asarray(local_xy, dtype=np.float64).reshape(-1, 2)
    if len(wide) == 0 or len(local) == 0:
        return []
    distance = np.linalg.norm(wide[:, None, :] - local[None, :, :], axis=2)
    # Out-of-gate entries cost more than any in-gate assignment could save, so the solver
    # never trades a good pair for an impossible one; they are dropped afterwards.
    forbidden = gate_m * (len(wide) + len(local) + 1)
    cost = np.where(distance <= gate_m, distance, forbidden)
    # Imported here: scipy.optimize costs a second or two, and loading a team file
    # (which imports this module's params) must stay quick.
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if distance[r, c] <= gate_m]


def _within_gate(
    wide_xy: Sequence[tuple[float, float]], local_xy: Sequence[tuple[float, float]], gate_m: float
) -> set[int]:
    """Rows of local_xy with some wide object within the gate."""
    if not wide_xy or not local_xy:
        return set()
    wide = np.asarray(wide_xy, dtype=np.float64)
    loc = np.asarray(local_xy, dtype=np.float64)
    distance = np.linalg.norm(loc[:, None, :] - wide[None, :, :], axis=2)
    return {int(j) for j in np.flatnonzero(distance.min(axis=1) <= gate_m)}


def is_stale(proposal_wall: float | None, now_wall: float, timeout_s: float) -> bool:
    """DESIGN §7 step 4: no proposal, or the last one came longer than the timeout ago."""
    return proposal_wall is None or now_wall - proposal_wall > timeout_s


def merge_roi(
    proposal: RoiProposal | None,
    proposal_wall: float | None,
    local: Sequence[LocalObject],
    now_wall: float,
    *,
    wide_positions: Mapping[int, Vec3] | None = None,
    robot_footprint: tuple[tuple[float, float], float] | None = None,
    params: MergeParams | None = None,
) -> MergeResult:
    """Merge the proposal with the local view's objects (DESIGN §7, steps 2 and 4).

    `proposal_wall` is when the proposal arrived (the local wall clock, so a remote host's
    clock offset cannot make it look fresh or stale). `wide_positions` are the positions of
    every object the wide view tracks (P/wide/objects), members or not: a local object near
    one of them is seen by the wide view, so it is not "local-only" even when it is outside
    the wide view's ROI. `robot_footprint` ((x, y), radius) is the working robot's: a local
    object inside it is a piece of the robot (or what it holds, which the wide view sees
    better), never a local-only member.
    """
    p = params or MergeParams()
    own = select_roi({obj.id: obj.value for obj in local})
    if robot_footprint is not None:
        (rx, ry), radius = robot_footprint
        outside = frozenset(
            obj.id
            for obj in local
            if obj.id in own.members
            and math.hypot(obj.position[0] - rx, obj.position[1] - ry) > radius
        )
        own = own._replace(members=outside)
    if proposal is None or is_stale(proposal_wall, now_wall, p.proposal_timeout_s):
        own_members = [_local_member(obj) for obj in local if obj.id in own.members]
        everything = frozenset(obj.id for obj in local)
        return MergeResult(own_members, -1, own.threshold, "own_roi", own.threshold, {}, everything)

    # Everything the wide view sees, members first so their proposal positions win.
    wide_ids: list[int] = [m.id for m in proposal.members]
    wide_xy: list[tuple[float, float]] = [(m.position[0], m.position[1]) for m in proposal.members]
    for wide_id, pos in (wide_positions or {}).items():
        if wide_id not in wide_ids:
            wide_ids.append(wide_id)
            wide_xy.append((pos[0], pos[1]))
    local_xy = [(obj.position[0], obj.position[1]) for obj in local]
    pairs = associate(np.array(wide_xy), np.array(local_xy), p.gate_m)
    local_of_wide = {wide_ids[i]: local[j] for i, j in pairs}
    # Hidden from the wide view means no wide object within the gate, paired or not: the
    # local segmentation may cut one object in two (a valve's wheel and body), and the
    # second piece is no more hidden than the first.
    seen_by_wide = {j for _, j in pairs} | _within_gate(wide_xy, local_xy, p.gate_m)

    members: list[MergedMember] = []
    for m in proposal.members:
        mine = local_of_wide.get(m.id)
        if mine is None:
            members.append(MergedMember(m.id, m.name, m.position, m.size, m.relation.value, "wide"))
        else:
            # The local camera is the closer one, so its position and size are the better
            # measurement; E stays the wide view's (it decided the member).
            members.append(
                MergedMember(m.id, m.name, mine.position, mine.size, m.relation.value, "both")
            )
    # A hidden object joins on its own threshold (DESIGN §7) and, since it will sit in the
    # team's ROI beside the wide view's members, never below the wide view's threshold: the
    # local view's few close objects can make its own Otsu split lenient.
    members.extend(
        _local_member(obj)
        for j, obj in enumerate(local)
        if j not in seen_by_wide and obj.id in own.members and obj.value >= proposal.threshold
    )
    return MergeResult(
        members,
        proposal.roi_seq,
        proposal.threshold,
        "merged",
        own.threshold,
        {wide_id: obj.id for wide_id, obj in local_of_wide.items()},
        frozenset(obj.id for j, obj in enumerate(local) if j not in seen_by_wide),
    )


def _local_member(obj: LocalObject) -> MergedMember:
    return MergedMember(
        local_member_id(obj.id), obj.name, obj.position, obj.size, obj.value, "local"
    )
