"""Latched common fate (DESIGN §5): carried objects stay carried, left-behind ones clear."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.relations import CommonFateLatch, RelationParams, common_fate_step

MOVING = (0.3, 0.0)
STANDING = (0.0, 0.0)


def test_carried_object_that_stops_with_the_robot_stays_carried() -> None:
    latch: CommonFateLatch[str] = CommonFateLatch()
    # Frame 1: both move at 0.3 m/s, |v_ro| = 0 → CF; offset (0.5, 0) − (0, 0) = (0.5, 0).
    assert latch.update("pipe", (0.0, 0.0), MOVING, (0.5, 0.0), MOVING)
    assert latch.latched_offset("pipe") == (0.5, 0.0)
    # Frame 2: both have moved 0.1 m and stopped. |v_r| = 0 < v_min: no CF from velocities,
    # but the offset (0.6 − 0.1, 0) = (0.5, 0) has not changed → CF holds.
    assert latch.update("pipe", (0.1, 0.0), STANDING, (0.6, 0.0), STANDING)
    # Many standing frames later, with 1 cm of tracker jitter (< ε_cf = 5 cm), still carried.
    for _ in range(100):
        assert latch.update("pipe", (0.1, 0.0), STANDING, (0.61, 0.0), STANDING)


def test_object_left_behind_clears() -> None:
    latch: CommonFateLatch[str] = CommonFateLatch()
    assert latch.update("pipe", (0.0, 0.0), MOVING, (0.5, 0.0), MOVING)
    # Frame 2: the robot drives on 0.1 m; the object lies still. |v_ro| / |v_r| = 1 > δ, and the
    # offset is now (0.5 − 0.1, 0) = (0.4, 0): changed by 0.1 ≥ ε_cf → cleared.
    assert not latch.update("pipe", (0.1, 0.0), MOVING, (0.5, 0.0), STANDING)
    assert latch.latched_offset("pipe") is None
    # Cleared means cleared: coming back to the old offset does not revive it.
    assert not latch.update("pipe", (0.0, 0.0), STANDING, (0.5, 0.0), STANDING)


def test_object_put_down_while_the_robot_stands_clears() -> None:
    latch: CommonFateLatch[str] = CommonFateLatch()
    assert latch.update("pencil", (0.0, 0.0), MOVING, (0.4, 0.0), MOVING)
    # The robot stands and its arm sets the object 6 cm further out: 0.06 ≥ 0.05 → cleared.
    assert not latch.update("pencil", (0.0, 0.0), STANDING, (0.46, 0.0), STANDING)


def test_slow_creep_clears_against_the_offset_at_latch_time() -> None:
    latch: CommonFateLatch[str] = CommonFateLatch()
    assert latch.update("debris", (0.0, 0.0), MOVING, (1.0, 0.0), MOVING)
    # The robot stands; the object's offset creeps 2 cm a frame without velocity evidence.
    # Against the previous frame it never moves 5 cm, but against the latch (1.0, 0) it has
    # moved 0.02, 0.04 (held) and then 0.06 (cleared).
    assert latch.update("debris", (0.0, 0.0), STANDING, (1.02, 0.0), STANDING)
    assert latch.update("debris", (0.0, 0.0), STANDING, (1.04, 0.0), STANDING)
    assert not latch.update("debris", (0.0, 0.0), STANDING, (1.06, 0.0), STANDING)


def test_reference_follows_the_object_while_velocities_agree() -> None:
    latch: CommonFateLatch[str] = CommonFateLatch()
    # While carrying at 0.3 m/s (0.1 m a frame), the object slides 3 cm a frame in the gripper:
    # offsets 0.5, 0.53, 0.56, 0.59. v_o = 0.31 → |v_ro| / |v_r| = 0.033: CF from velocities,
    # and the reference is refreshed each frame.
    for step, offset in enumerate((0.5, 0.53, 0.56, 0.59)):
        robot_x = 0.1 * step
        assert latch.update("pipe", (robot_x, 0.0), MOVING, (robot_x + offset, 0.0), (0.31, 0.0))
    assert latch.latched_offset("pipe") == pytest.approx((0.59, 0.0))
    # The robot stops at x = 0.3 with the object at 0.9: offset 0.60 is 1 cm from the refreshed
    # reference 0.59 → holds; it is 10 cm from the first offset 0.5, which would clear.
    assert latch.update("pipe", (0.3, 0.0), STANDING, (0.9, 0.0), STANDING)


def test_latch_tracks_objects_separately_and_forgets_dropped_tracks() -> None:
    latch: CommonFateLatch[int] = CommonFateLatch()
    assert latch.update(1, (0.0, 0.0), MOVING, (0.5, 0.0), MOVING)
    assert not latch.update(2, (0.0, 0.0), MOVING, (2.0, 1.0), STANDING)
    assert len(latch) == 1
    latch.retain([2, 3])
    assert latch.latched_offset(1) is None
    # Track 1 reappears (a reused id) standing still at the same offset: no inherited CF.
    assert not latch.update(1, (0.0, 0.0), STANDING, (0.5, 0.0), STANDING)


def test_latch_uses_the_given_parameters() -> None:
    params = RelationParams(eps_cf=0.2)
    latch: CommonFateLatch[str] = CommonFateLatch.from_params(params)
    assert latch.update("pipe", (0.0, 0.0), MOVING, (0.5, 0.0), MOVING)
    # 0.15 of change: clears at the default ε_cf = 0.05, holds at 0.2.
    assert latch.update("pipe", (0.0, 0.0), STANDING, (0.65, 0.0), STANDING)
    with pytest.raises(ValueError, match="eps_cf"):
        CommonFateLatch(eps_cf=0.0)


def test_update_many_rejects_mismatched_rows() -> None:
    latch: CommonFateLatch[int] = CommonFateLatch()
    with pytest.raises(ValueError):
        latch.update_many([1, 2], (0.0, 0.0), MOVING, np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="distinct"):
        latch.update_many([1, 1], (0.0, 0.0), MOVING, np.zeros((2, 2)), np.zeros((2, 2)))


def test_step_function_carries_the_state_explicitly() -> None:
    cf, offset = common_fate_step(None, (1.0, 1.0), MOVING, (1.5, 1.0), MOVING)
    assert cf and offset == (0.5, 0.0)
    cf, offset = common_fate_step(offset, (2.0, 1.0), STANDING, (2.5, 1.04), STANDING)
    # offset (0.5, 0.04): changed by 0.04 < 0.05 → held, reference kept at (0.5, 0).
    assert cf and offset == (0.5, 0.0)
    cf, offset = common_fate_step(offset, (2.0, 1.0), STANDING, (2.5, 0.9), STANDING)
    assert not cf and offset is None


small = st.floats(-0.3, 0.3, allow_nan=False)
frames = st.lists(
    st.tuples(
        st.tuples(small, small),  # robot position
        st.sampled_from([(0.0, 0.0), (0.3, 0.0), (0.0, -0.2)]),  # robot velocity
        st.lists(  # three objects: position offsets and velocities
            st.tuples(st.tuples(small, small), st.sampled_from([(0.0, 0.0), (0.3, 0.0)])),
            min_size=3,
            max_size=3,
        ),
    ),
    min_size=1,
    max_size=12,
)


@given(frames)
def test_update_many_equals_update_per_object(
    sequence: list[
        tuple[
            tuple[float, float],
            tuple[float, float],
            list[tuple[tuple[float, float], tuple[float, float]]],
        ]
    ],
) -> None:
    scalar: CommonFateLatch[int] = CommonFateLatch()
    vector: CommonFateLatch[int] = CommonFateLatch()
    keys = [0, 1, 2]
    for robot_xy, robot_v, objects in sequence:
        # Objects near the robot, positions given relative to it to hit the ε_cf scale.
        xy = np.array([(robot_xy[0] + dx, robot_xy[1] + dy) for (dx, dy), _ in objects])
        v = np.array([velocity for _, velocity in objects])
        expected = [scalar.update(key, robot_xy, robot_v, xy[key], v[key]) for key in keys]
        got = vector.update_many(keys, robot_xy, robot_v, xy, v)
        assert got.tolist() == expected
        for key in keys:
            assert vector.latched_offset(key) == scalar.latched_offset(key)
