"""The rule that shares the ROI out between several local monitors, on hand-made scenes."""

from __future__ import annotations

import itertools
import math

import pytest

from agents.local_view.coverage import (
    CoverageBook,
    CoverageParams,
    MemberSpot,
    MonitorState,
    assign_coverage,
    group_members,
)
from team.messages import Coverage

PARAMS = CoverageParams()


def spots(*xy: tuple[float, float]) -> list[MemberSpot]:
    return [MemberSpot(i + 1, p) for i, p in enumerate(xy)]


def every_order(
    members: list[MemberSpot], monitors: list[MonitorState], **kw: object
) -> list[dict[str, frozenset[int]]]:
    """The split as each monitor computes it, from its own copy of the inputs in its own
    order: all the orders of the monitors, the members reversed."""
    return [
        assign_coverage(list(reversed(members)) if flip else members, list(order), PARAMS, **kw)  # type: ignore[arg-type]
        for order in itertools.permutations(monitors)
        for flip in (False, True)
    ]


def test_three_members_spread_apart_and_three_monitors() -> None:
    # Members 1 (-1,-1) and 2 (1,-1) are 2.0 m apart, 3 (0,1.2) is 2.42 m from either:
    # two helpers, three members -> the closest pair (1, 2) merges, 3 stays alone. local2 at
    # (-2,-2) is 2.24 m from (1,2)'s centroid (0,-1), 3.77 m from 3; local3 at (0,2.5) is
    # 3.5 m from (0,-1) and 1.3 m from 3: the cheapest pairing is local2-{1,2}, local3-{3}
    # (3.54 m against 7.27 m). The main monitor takes the whole ROI.
    members = spots((-1.0, -1.0), (1.0, -1.0), (0.0, 1.2))
    monitors = [
        MonitorState("local", (2.0, 0.0, 0.0), main=True),
        MonitorState("local2", (-2.0, -2.0, 0.0)),
        MonitorState("local3", (0.0, 2.5, 0.0)),
    ]
    expected = {
        "local": frozenset({1, 2, 3}),
        "local2": frozenset({1, 2}),
        "local3": frozenset({3}),
    }
    for result in every_order(members, monitors):
        assert result == expected


def test_with_a_helper_per_member_each_takes_the_nearest() -> None:
    members = spots((-1.0, -1.0), (1.0, -1.0), (0.0, 1.2))
    monitors = [
        MonitorState("local", (2.0, 2.0, 0.0), main=True),
        MonitorState("a", (0.0, 2.4, 0.0)),  # nearest 3
        MonitorState("b", (-2.2, -1.0, 0.0)),  # nearest 1
        MonitorState("c", (2.2, -1.0, 0.0)),  # nearest 2
    ]
    for result in every_order(members, monitors):
        assert result["a"] == {3} and result["b"] == {1} and result["c"] == {2}
        assert result["local"] == {1, 2, 3}


def test_a_member_only_one_monitor_can_see_goes_to_it() -> None:
    # Member 4 lies behind a wall for everyone but local3 (far from it, nearer local2):
    # local2 would be the cheaper helper for 4, but only local3 may take it.
    members = spots((-1.0, -1.0), (-0.8, -0.6), (-1.2, -0.8), (1.5, 1.5))
    monitors = [
        MonitorState("local", (0.0, -2.5, 0.0)),
        MonitorState("local2", (2.0, 2.0, 0.0)),
        MonitorState("local3", (-2.5, -2.5, 0.0)),
    ]
    sees = {
        "local": frozenset({1, 2, 3}),
        "local2": frozenset({1, 2, 3}),
        "local3": frozenset({1, 2, 3, 4}),
    }
    for result in every_order(members, monitors, sees=sees):
        assert 4 in result["local3"]
        assert 4 not in result["local2"] and 4 not in result["local"]
        assert result["local"] == {1, 2, 3}  # the first is the main one: all it can see
        assert result["local2"] == {1, 2, 3}
        # every member is someone's
        assert frozenset().union(*result.values()) == {1, 2, 3, 4}


def test_ties_are_broken_by_name() -> None:
    # Mirror images: local2 and local3 stand equally far from either group. The helper first
    # by name takes the group first by its smallest id.
    members = spots((-1.0, -1.0), (1.0, -1.0), (0.0, 1.2))
    left = MonitorState("local2", (-2.0, 0.1, 0.0))
    right = MonitorState("local3", (2.0, 0.1, 0.0))
    main = MonitorState("local", (0.0, -2.5, 0.0))
    for result in every_order(members, [main, left, right]):
        assert result["local2"] == {1, 2} and result["local3"] == {3}
    # the same poses under swapped names: the split follows the names, not the places
    swapped = [main, MonitorState("local3", left.pose), MonitorState("local2", right.pose)]
    for result in every_order(members, swapped):
        assert result["local2"] == {1, 2} and result["local3"] == {3}


def test_poses_a_few_millimetres_apart_give_the_same_split() -> None:
    members = spots((-1.0, -1.0), (1.0, -1.0), (0.0, 1.2))
    base = [
        MonitorState("local", (0.0, -2.5, 0.0)),
        MonitorState("local2", (-2.0, 0.1, 0.0)),
        MonitorState("local3", (2.0, 0.1, 0.0)),
    ]
    nudged = [MonitorState(s.name, (s.pose[0] + 0.003, s.pose[1] - 0.002, s.pose[2])) for s in base]
    assert assign_coverage(members, base, PARAMS) == assign_coverage(members, nudged, PARAMS)


def test_what_a_monitor_covers_already_keeps_it_within_the_bonus() -> None:
    # One group, {1, 2}: local3 is 0.3 m nearer, but local2 covers it and the bonus is 0.5 m.
    members = spots((0.0, 0.0), (0.4, 0.0))
    monitors = [
        MonitorState("local", (0.0, -2.0, 0.0)),
        MonitorState("local2", (2.2, 0.0, 0.0), covering=frozenset({1, 2})),
        MonitorState("local3", (-1.7, 0.0, 0.0)),
    ]
    result = assign_coverage(members, monitors, PARAMS)
    assert result["local2"] == {1, 2}
    # local3, spare, backs the main monitor up with the whole ROI
    assert result["local3"] == {1, 2}
    without = [monitors[0], MonitorState("local2", (2.2, 0.0, 0.0)), monitors[2]]
    assert assign_coverage(members, without, PARAMS)["local2"] == {1, 2}  # spare now


def test_one_monitor_takes_everything_and_a_lost_helpers_members_stay_covered() -> None:
    members = spots((-1.0, -1.0), (1.0, -1.0), (0.0, 1.2))
    alone = [MonitorState("local", (0.0, -2.5, 0.0))]
    assert assign_coverage(members, alone, PARAMS) == {"local": {1, 2, 3}}
    two = [*alone, MonitorState("local3", (0.0, 2.5, 0.0))]
    assert assign_coverage(members, two, PARAMS) == {"local": {1, 2, 3}, "local3": {1, 2, 3}}
    assert assign_coverage([], two, PARAMS) == {"local": frozenset(), "local3": frozenset()}


def test_grouping_keeps_close_members_together_and_respects_the_cap() -> None:
    members = spots((0.0, 0.0), (0.5, 0.0), (3.0, 0.0), (3.4, 0.2))
    assert group_members(members, 3, 1.4) == [(1, 2), (3, 4)]
    assert group_members(members, 1, 1.4) == [(1, 2, 3, 4)]
    # spread wider than the span but more helpers than members: one each
    assert group_members(spots((0.0, 0.0), (2.0, 0.0)), 3, 1.4) == [(1,), (2,)]
    # two members no one helper sees both of never merge
    seen_by = {1: frozenset({"a"}), 2: frozenset({"b"})}
    assert group_members(spots((0.0, 0.0), (0.3, 0.0)), 1, 1.4, seen_by) == [(1,), (2,)]


def coverage(monitor: str, expires: float, members: list[int], based_on: int = 7) -> Coverage:
    return Coverage(
        monitor=monitor,
        stamp=1.0,
        based_on=based_on,
        members=members,
        target=(0.0, 0.0, 0.0),
        pose=(1.0, 1.0, 0.0),
        expires_wall=expires,
    )


def test_the_book_ignores_and_counts_bad_messages_and_forgets_the_lost() -> None:
    book = CoverageBook("local", frozenset({"local", "local2", "local3"}))
    ids = frozenset({1, 2, 3})
    now = 100.0
    assert not book.on_message(coverage("stranger", now + 1, [1]), now, ids)
    assert not book.on_message(coverage("local2", now - 0.1, [1]), now, ids)
    assert not book.on_message(coverage("local2", now + 1e6, [1]), now, ids)
    assert not book.on_message(coverage("local2", now + 1, [1, 99]), now, ids)
    assert not book.on_message(coverage("local", now + 1, [1]), now, ids)
    assert dict(book.ignored) == {
        "unknown_monitor": 1,
        "stale_expiry": 1,
        "absurd_expiry": 1,
        "unknown_members": 1,
        "own_name": 1,
    }
    assert book.live(now) == []
    assert book.on_message(coverage("local2", now + 1.0, [1, 2]), now, ids)
    assert book.on_message(coverage("local3", now + 1.5, [3]), now, ids)
    assert [c.monitor for c in book.live(now + 0.5)] == ["local2", "local3"]
    # local2's promise lapses unrenewed; local3's token goes away
    assert [c.monitor for c in book.live(now + 1.2)] == ["local3"]
    book.on_alive(["local"])
    assert book.live(now + 1.3) == []
    assert book.losses == 2 and book.joins == 2


@pytest.mark.parametrize("bad", ["expiry_s", "span_m", "cost_quantum_m"])
def test_bad_parameters_fail_at_start(bad: str) -> None:
    with pytest.raises(ValueError, match=bad):
        CoverageParams(**{bad: -1.0})  # type: ignore[arg-type]
    assert math.isfinite(CoverageParams().expiry_s)
