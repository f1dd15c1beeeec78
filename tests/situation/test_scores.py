"""CR / AP and the warning metrics (agents.situation.scores), on hand-made frames."""

from __future__ import annotations

import pytest

from agents.situation import (
    Level,
    Situation,
    collision_lead_time,
    frame_theta,
    red_fraction,
    situation_scores,
    warned_fraction,
)

T, A, C = Situation.TRANSPORTATION, Situation.AVOIDANCE, Situation.COLLISION


def theta(t: float, a: float, c: float) -> dict[Situation, float]:
    return {T: t, A: a, C: c}


def test_cr_and_ap_by_hand() -> None:
    frames = [
        (C, theta(0.1, 0.2, 0.7)),  # hit
        (C, theta(0.1, 0.6, 0.3)),  # miss
        (C, theta(0.0, 0.1, 0.9)),  # hit
        (T, theta(0.8, 0.1, 0.1)),  # hit
        (T, theta(0.4, 0.4, 0.2)),  # tie for the top: not a hit
    ]
    scores = situation_scores(frames)
    # Collision: CR 2/3; AP (0.7 + 0.3 + 0.9) / 3 = 0.6333. Transportation: CR 1/2,
    # AP (0.8 + 0.4) / 2 = 0.6. No avoidance frames: left out.
    assert scores[C] == pytest.approx({"CR": 2 / 3, "AP": 1.9 / 3})
    assert scores[T] == pytest.approx({"CR": 0.5, "AP": 0.6})
    assert A not in scores


def test_scores_refuse_nan() -> None:
    with pytest.raises(ValueError):
        situation_scores([(C, theta(float("nan"), 0.5, 0.5))])


def test_frame_theta_weighs_objects_by_relation_value() -> None:
    # (0.9 · E 0.75 + 0.0 · E 0.25) / 1.0 = 0.675 collision.
    frame = frame_theta([(theta(0.05, 0.05, 0.9), 0.75), (theta(0.0, 1.0, 0.0), 0.25)])
    assert frame == pytest.approx(theta(0.0375, 0.2875, 0.675))
    # All weights 0: the plain mean.
    assert frame_theta([(theta(1, 0, 0), 0.0), (theta(0, 1, 0), 0.0)]) == pytest.approx(
        theta(0.5, 0.5, 0.0)
    )
    assert frame_theta([]) is None


def test_lead_time_counts_the_first_red_before_contact() -> None:
    levels = [
        (1.0, Level.GREEN),
        (1.5, Level.YELLOW),
        (2.0, Level.RED),
        (2.5, Level.YELLOW),
        (3.0, Level.RED),
        (5.0, Level.RED),  # after contact: does not count
    ]
    assert collision_lead_time(levels, contact_stamp=3.4) == pytest.approx(1.4)
    assert collision_lead_time(levels, contact_stamp=1.9) is None
    assert collision_lead_time([], contact_stamp=1.0) is None


def test_warned_fraction_and_red_fraction() -> None:
    # Leads 1.4 and 1.0 count (≥ 1 s); 0.6 and "never red" do not: 2 / 4.
    assert warned_fraction([1.4, 0.6, None, 1.0]) == 0.5
    assert red_fraction([Level.GREEN, Level.RED, Level.YELLOW, Level.GREEN]) == 0.25
    with pytest.raises(ValueError):
        warned_fraction([])
    with pytest.raises(ValueError):
        red_fraction([])
