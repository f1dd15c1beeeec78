"""The ROI merge of DESIGN §7 on hand-made proposals and local views."""

from __future__ import annotations

import numpy as np
import pytest

from agents.local_view.merge import (
    LOCAL_ID_OFFSET,
    LocalObject,
    MergeParams,
    associate,
    merge_roi,
)
from team.messages import RelationEntry, RoiMember, RoiOther, RoiProposal


def member(id_: int, name: str, x: float, y: float, value: float) -> RoiMember:
    relation = RelationEntry(id_, name, False, 0.1, 0.0, value, 0.0, value)
    return RoiMember(id_, name, (x, y, 0.05), (0.1, 0.1, 0.1), relation)


def proposal(*members: RoiMember, seq: int = 7) -> RoiProposal:
    return RoiProposal(
        roi_seq=seq,
        stamp=3.0,
        threshold=0.55,
        members=list(members),
        others=[RoiOther(50, 0.1)],
    )


def local(id_: int, x: float, y: float, value: float, name: str = "pipe") -> LocalObject:
    return LocalObject(id_, name, (x, y, 0.06), (0.12, 0.1, 0.1), value)


# Local view's own values 0.9, 0.85, 0.2, 0.15: Otsu splits between 0.2 and 0.85
# (two tight groups), so its own ROI is {0.9, 0.85} and T = (0.2 + 0.85) / 2 = 0.525.
OWN = [
    local(1, 1.0, 0.0, 0.9),
    local(2, 2.0, 1.0, 0.85, "valve"),
    local(3, 3.0, -1.0, 0.2, "debris"),
    local(4, 0.5, 1.5, 0.15, "debris"),
]


def test_members_seen_by_both_wide_only_and_local_only() -> None:
    # Wide member 10 is local 1 (0.1 m apart: inside the 0.3 m gate) → both.
    # Wide member 11 at (2.5, -2) has no local object near it → wide.
    # Local 2 has no wide partner and passes the local threshold → local (id 100002).
    # Locals 3 and 4 have no partner but fail the threshold → not in the ROI.
    prop = proposal(member(10, "pipe", 1.1, 0.0, 0.8), member(11, "valve", 2.5, -2.0, 0.7))
    result = merge_roi(prop, 100.0, OWN, 100.5)
    assert result.mode == "merged"
    assert result.based_on == 7
    assert result.threshold == 0.55
    assert result.local_threshold == pytest.approx(0.525)
    by_id = {m.id: m for m in result.members}
    assert set(by_id) == {10, 11, LOCAL_ID_OFFSET + 2}
    assert by_id[10].source == "both"
    assert by_id[10].position == OWN[0].position  # the closer camera's measurement
    assert by_id[10].value == 0.8  # the wide view's E decided the member
    assert by_id[11].source == "wide"
    assert by_id[11].position == (2.5, -2.0, 0.05)
    assert by_id[LOCAL_ID_OFFSET + 2].source == "local"
    assert by_id[LOCAL_ID_OFFSET + 2].name == "valve"
    assert result.pairs == {10: 1}


def test_local_object_the_wide_view_sees_outside_its_roi_is_not_local_only() -> None:
    # Local 2 (E 0.85 locally) lies 0.05 m from wide object 50, which the wide view tracks
    # but left out of its ROI: it is not hidden from the wide view, so the wide decision holds.
    prop = proposal(member(10, "pipe", 1.0, 0.0, 0.8))
    result = merge_roi(prop, 0.0, OWN, 0.2, wide_positions={50: (2.05, 1.0, 0.0)})
    assert {m.id for m in result.members} == {10}
    assert result.pairs == {10: 1, 50: 2}


def test_wide_only_when_the_local_view_sees_nothing() -> None:
    prop = proposal(member(10, "pipe", 1.0, 0.0, 0.8))
    result = merge_roi(prop, 0.0, [], 0.1)
    assert [(m.id, m.source) for m in result.members] == [(10, "wide")]


def test_stale_proposal_falls_back_to_own_roi() -> None:
    # Received 1.2 s ago with a 1 s timeout: stale. The ROI is the local view's own
    # {local 1, local 2}, with its own threshold, based on nothing.
    prop = proposal(member(10, "pipe", 1.1, 0.0, 0.8))
    result = merge_roi(prop, 10.0, OWN, 11.2)
    assert result.mode == "own_roi"
    assert result.based_on == -1
    assert result.threshold == pytest.approx(0.525)
    assert {(m.id, m.source) for m in result.members} == {
        (LOCAL_ID_OFFSET + 1, "local"),
        (LOCAL_ID_OFFSET + 2, "local"),
    }
    # Just inside the timeout it is still merged.
    assert merge_roi(prop, 10.0, OWN, 10.99).mode == "merged"


def test_no_proposal_at_all_is_own_roi() -> None:
    result = merge_roi(None, None, OWN, 5.0)
    assert result.mode == "own_roi"
    assert result.to_message(1.0, 2.0).based_on == -1
    assert result.to_message(1.0, 2.0, override=True).mode == "override"


def test_timeout_is_configurable() -> None:
    prop = proposal(member(10, "pipe", 1.1, 0.0, 0.8))
    params = MergeParams(proposal_timeout_s=3.0)
    assert merge_roi(prop, 10.0, OWN, 12.0, params=params).mode == "merged"


def test_association_is_gated_and_one_to_one() -> None:
    # Wide 0 at x=0 and wide 1 at x=0.25; locals at x=0.2 and x=0.45. Greedy nearest would
    # give local 0 to wide 1 (0.05 m) and leave wide 0 with nothing in its gate; the
    # assignment pairs (0, 0) at 0.2 m and (1, 1) at 0.2 m instead. Wide 2 is 1 m from
    # anything: unpaired.
    wide = np.array([[0.0, 0.0], [0.25, 0.0], [5.0, 5.0]])
    loc = np.array([[0.2, 0.0], [0.45, 0.0]])
    assert sorted(associate(wide, loc, 0.3)) == [(0, 0), (1, 1)]
    assert associate(wide, np.zeros((0, 2)), 0.3) == []
    assert associate(np.array([[0.0, 0.0]]), np.array([[0.31, 0.0]]), 0.3) == []


def test_local_objects_inside_the_robots_footprint_are_never_local_only() -> None:
    # Local 2 (E 0.85) sits 0.2 m from the robot's centre, inside its 0.35 m footprint:
    # a piece of the robot the classifier did not reject, not a hidden object.
    prop = proposal(member(10, "pipe", 1.1, 0.0, 0.8))
    result = merge_roi(prop, 0.0, OWN, 0.1, robot_footprint=((2.0, 1.2), 0.35))
    assert {m.id for m in result.members} == {10}
    own = merge_roi(None, None, OWN, 0.1, robot_footprint=((2.0, 1.2), 0.35))
    assert {m.id for m in own.members} == {LOCAL_ID_OFFSET + 1}


def test_own_relations_hand_checked() -> None:
    # A standing robot at the origin (no continuity, no common fate) and an `unknown` object
    # 1 m away (E_s = 0): D = (1 / 1.75)² = 0.3265, E_g = exp(−0.7 D) = 0.7957,
    # E = 0.75 E_g = 0.5968. Without a robot, E = 0.
    from agents.local_view.own_view import OwnRelations
    from team.messages import NameProbability, TrackedObject

    obj = TrackedObject(
        5,
        [NameProbability("unknown", 1.0)],
        (1.0, 0.0, 0.05),
        (0.0, 0.0, 0.0),
        (0.1,) * 3,
        (0.0, 0.0, 1.0, 1.0),
    )
    relations = OwnRelations()
    (seen,) = relations.evaluate([obj], (0.0, 0.0))
    assert seen.id == 5 and seen.value == pytest.approx(0.5968, abs=1e-4)
    (blind,) = relations.evaluate([obj], None)
    assert blind.value == 0.0


def test_a_second_piece_of_a_wide_object_is_not_local_only() -> None:
    # The local segmentation cut the valve in two (locals 11 and 16, 4 cm apart): the
    # assignment pairs one with wide member 3; the other is within the gate of it too, so it
    # is not "hidden from the wide view", whatever its E.
    prop = proposal(member(3, "valve", -0.57, -1.27, 0.8))
    pieces = [local(11, -0.57, -1.27, 0.9, "valve"), local(16, -0.57, -1.23, 0.85, "unknown")]
    result = merge_roi(prop, 0.0, pieces, 0.1)
    assert [(m.id, m.source) for m in result.members] == [(3, "both")]


def test_a_hidden_object_must_also_pass_the_wide_views_threshold() -> None:
    # Locally, E 0.5 vs 0.1 splits at T = 0.3, so local 2 passes its own threshold; but the
    # wide view's T is 0.55, and a member below it would not be one of the team's ROI.
    prop = proposal(member(10, "pipe", 1.1, 0.0, 0.8))
    mine = [local(1, 1.0, 0.0, 0.9), local(2, 2.0, 1.0, 0.5), local(3, 3.0, -1.0, 0.1)]
    result = merge_roi(prop, 0.0, mine, 0.1)
    assert {m.id for m in result.members} == {10}
