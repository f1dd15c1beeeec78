"""Tracker: ids stay with their objects through crossings and a short occlusion."""

from __future__ import annotations

import numpy as np

from agents.perception.tracker import Tracker, TrackerParams, TrackState

RATE = 10.0  # Hz, the wide camera's rate


def _trajectories(t: float) -> np.ndarray:
    """Four 10 cm objects: two passing head-on 15 cm apart (centres), one crossing their
    paths at right angles, one parked. Solid objects cannot come closer than their size."""
    return np.array(
        [
            [0.5 + 0.4 * t, 0.00, 0.05],  # eastwards at 0.4 m/s
            [2.5 - 0.4 * t, 0.15, 0.05],  # westwards, passes object 0 at t = 2.5 s
            [1.8, -1.0 + 0.4 * t, 0.05],  # northwards: behind 0 (x = 1.8 at 3.25 s) ...
            [1.0, 1.0, 0.05],  # parked
        ]
    )


def test_ids_survive_crossings_and_a_short_occlusion() -> None:
    rng = np.random.default_rng(0)
    tracker = Tracker(TrackerParams())
    owner: dict[int, int] = {}  # track id -> true object
    switches = 0
    # ... and in front of 1 (x = 1.8 at 1.75 s, y = 0.15 at 2.9 s); object 1 unseen
    # for 0.6 s right after passing object 0
    occluded = {1: (2.6, 3.2)}
    for k in range(int(5.0 * RATE)):
        t = k / RATE
        truth = _trajectories(t)
        seen = [i for i in range(4) if not (i in occluded and occluded[i][0] <= t < occluded[i][1])]
        order = rng.permutation(seen)  # detections come in no particular order
        meas = truth[order] + rng.normal(0, 0.01, size=(len(order), 3))
        ids = tracker.update(t, meas)
        for tid, obj in zip(ids, order, strict=True):
            if tid in owner and owner[tid] != obj:
                switches += 1
            owner.setdefault(tid, int(obj))
    assert switches == 0
    assert len(owner) == 4, f"one id per object, got {owner}"
    confirmed = [tr for tr in tracker.tracks if tr.state is TrackState.CONFIRMED]
    assert len(confirmed) == 4
    # velocities in the world frame, m/s, from the stamps
    by_obj = {owner[tr.id]: tr for tr in confirmed}
    assert np.allclose(by_obj[0].velocity[:2], [0.4, 0.0], atol=0.08)
    assert np.allclose(by_obj[1].velocity[:2], [-0.4, 0.0], atol=0.08)
    assert np.allclose(by_obj[2].velocity[:2], [0.0, 0.4], atol=0.08)
    assert np.allclose(by_obj[3].velocity[:2], [0.0, 0.0], atol=0.08)


def test_coasting_track_keeps_moving_and_expires() -> None:
    p = TrackerParams(max_coast_s=1.0)
    tracker = Tracker(p)
    for k in range(10):
        tracker.update(k / RATE, np.array([[0.1 * k, 0.0, 0.0]]))  # 1 m/s
    (tr,) = tracker.tracks
    assert tr.state is TrackState.CONFIRMED
    tracker.update(1.5, np.zeros((0, 3)))
    assert tr.state is TrackState.COASTING
    assert np.isclose(tr.position[0], 1.5, atol=0.08), "predicted on at constant velocity"
    tracker.update(2.0, np.zeros((0, 3)))
    assert tracker.tracks == [], "unseen for longer than max_coast_s"


def test_tentative_noise_never_confirms_and_ids_are_not_reused() -> None:
    tracker = Tracker(TrackerParams(confirm_hits=3))
    (first,) = tracker.update(0.0, np.array([[1.0, 1.0, 0.0]]))
    tracker.update(0.1, np.zeros((0, 3)))
    tracker.update(0.2, np.zeros((0, 3)))
    assert tracker.tracks == []
    (second,) = tracker.update(0.3, np.array([[1.0, 1.0, 0.0]]))
    assert second != first


def test_gate_refuses_a_far_detection() -> None:
    tracker = Tracker(TrackerParams(confirm_hits=1))
    (a,) = tracker.update(0.0, np.array([[0.0, 0.0, 0.0]]))
    (b,) = tracker.update(0.1, np.array([[2.0, 0.0, 0.0]]))
    assert a != b


def test_extra_cost_breaks_a_tie_between_equidistant_tracks() -> None:
    tracker = Tracker(TrackerParams(confirm_hits=1))
    ids = tracker.update(0.0, np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]))
    # both detections now sit at the same distance from both tracks
    meas = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    extra = np.array([[0.0, 0.5], [0.5, 0.0]])  # appearance says: keep the order
    assert tracker.update(0.1, meas, extra) == ids
    extra = np.array([[0.5, 0.0], [0.0, 0.5]])
    assert tracker.update(0.2, meas, extra) == ids[::-1]


def test_a_clock_jump_back_is_told_apart_from_a_late_frame() -> None:
    tracker = Tracker(TrackerParams(confirm_hits=1))
    tracker.update(5.0, np.zeros((1, 3)))
    assert not tracker.clock_went_back(4.5), "half a second late: a late frame"
    assert tracker.clock_went_back(0.0)
    first = tracker.tracks[0].id
    tracker.restart()
    assert tracker.tracks == [] and not tracker.clock_went_back(0.0)
    (again,) = tracker.update(0.0, np.zeros((1, 3)))
    assert again > first
