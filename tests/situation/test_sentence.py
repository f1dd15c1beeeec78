"""The sentence builder on hand-made series (agents.situation.sentence).

Series are 11 samples at 10 Hz (stamps 0.0 ... 1.0 s). The "recent" state is the median over
the last 0.25 s, i.e. the samples at 0.8, 0.9 and 1.0 s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.situation import VOCABULARY, GestaltSample, SituationConfig, Trend, build_sentence
from agents.situation.sentence import robust_slope

STAMPS = [k / 10 for k in range(11)]


def series(
    distance: Callable[[float], float],
    *,
    speed: Callable[[float], float] = lambda t: 0.3,
    phi: Callable[[float], float] = lambda t: 0.0,
    common_fate: bool = False,
    carrying: bool = False,
    height: float | None = None,
) -> list[GestaltSample]:
    return [
        GestaltSample(
            stamp=t,
            robot_speed=speed(t),
            distance=distance(t),
            common_fate=common_fate,
            continuity=phi(t),
            robot_carrying=carrying,
            object_height=height,
        )
        for t in STAMPS
    ]


def test_approaching_an_object_on_the_path() -> None:
    # d = 1.0 - 0.3 t; recent median d = 0.73 m (< close_m 0.8). Closing speed: the robot's
    # 0.3 m/s along a bearing of 0 (Φ = 0). The word: 0.73 / 0.3 = 2.43 s < ttc_short_s 4.0.
    # The time to contact counts from the robot's front (0.33 m) to the face of the object
    # (radius 0 here): (0.73 - 0.33) / 0.3 = 1.33 s.
    sentence = build_sentence(series(lambda t: 1.0 - 0.3 * t), "valve")
    assert sentence.tokens == ("robot_moving", "approach_on_path_close", "ttc_short")
    assert sentence.trend is Trend.APPROACH
    assert sentence.on_path is True
    assert sentence.closing_speed == pytest.approx(0.3)
    assert sentence.time_to_contact == pytest.approx(0.40 / 0.3)
    assert sentence.text == (
        "robot approaches valve; robot is moving; valve is on the robot's path; "
        "contact in about 1.3 s"
    )


def test_the_closing_speed_of_the_tracks_reacts_at_once_when_the_robot_sets_off() -> None:
    # The robot stood until 0.65 s, then drives at 0.3 m/s straight at an object 1.2 m away:
    # the slope of the distances over the window is 0.064 m/s (Theil-Sen: most pairs lie in
    # the standing part), a slow approach (1.125 / 0.064 = 17 s to contact, over 4 s).
    def speed(t: float) -> float:
        return 0.0 if t < 0.65 else 0.3

    def distance(t: float) -> float:
        return 1.2 - 0.3 * max(0.0, t - 0.65)

    from_slope = build_sentence(series(distance, speed=speed), "unknown")
    assert from_slope.closing_speed == pytest.approx(0.064, abs=0.001)
    assert from_slope.tokens == ("robot_moving", "approach_slow_on_path_mid")
    # The tracked velocities say 0.3 m/s at once (closing_speed in the samples): 1.125 / 0.3
    # = 3.75 s, a short time to contact.
    tracked = [
        dataclasses.replace(s, closing_speed=s.robot_speed, object_radius=0.2)
        for s in series(distance, speed=speed)
    ]
    sentence = build_sentence(tracked, "unknown")
    assert sentence.tokens == ("robot_moving", "approach_on_path_mid", "ttc_short")
    assert sentence.closing_speed == pytest.approx(0.3)
    # radius 0.2: gap = 1.125 - 0.33 - 0.2 = 0.595 m (median d at 0.8, 0.9, 1.0 s: 1.125 m)
    assert sentence.time_to_contact == pytest.approx(0.595 / 0.3)


def test_moving_away_from_an_object_behind() -> None:
    # d = 0.7 + 0.3 t, recent median 0.97 m (mid); Φ = 4: behind the robot, so off the path.
    sentence = build_sentence(series(lambda t: 0.7 + 0.3 * t, phi=lambda t: 4.0), "debris")
    assert sentence.tokens == ("robot_moving", "away_off_path_mid")
    assert sentence.trend is Trend.AWAY
    assert sentence.text == (
        "robot moves away from debris; robot is moving; debris is off the robot's path"
    )


def test_near_while_standing_has_no_path_words() -> None:
    # Standing (speed 0 < v_min), 0.4 m away (< near_m 0.5), no trend: near, bucket close.
    # Φ is 0 at standstill by DESIGN §5, so "on the path" would be a lie.
    sentence = build_sentence(series(lambda t: 0.4, speed=lambda t: 0.0), "valve")
    assert sentence.tokens == ("robot_standing", "near_close")
    assert sentence.on_path is None
    assert sentence.text == "robot is near valve; robot is standing"


def test_standing_far_from_an_object() -> None:
    sentence = build_sentence(series(lambda t: 2.0, speed=lambda t: 0.0), "box")
    assert sentence.tokens == ("robot_standing", "steady_far")
    assert sentence.text == "robot keeps its distance from box; robot is standing"


def test_has_a_carried_object_and_nothing_else() -> None:
    # A carried object sits in the gripper: on the path and close. Those words would make it
    # the obstacle of a collision, so it only "has".
    sentence = build_sentence(series(lambda t: 0.35, common_fate=True), "spray_can")
    assert sentence.tokens == ("robot_moving", "robot_carrying", "has")
    assert sentence.trend is Trend.HAS
    assert sentence.text == "robot has spray can; robot is moving"


def test_an_object_moving_with_the_robot_low_over_the_floor_is_pushed_not_carried() -> None:
    # The crate a collision ran into, shoved along at 0.14 m (its centre): no "has", no
    # "robot_carrying" (nothing is in the gripper), and contact now.
    pushed = build_sentence(series(lambda t: 0.45, common_fate=True, height=0.14), "crate")
    assert pushed.tokens == ("robot_moving", "pushes")
    assert pushed.trend is Trend.PUSHES and pushed.time_to_contact == 0.0
    assert pushed.text == "robot pushes crate; robot is moving"
    # the same in the gripper at 0.5 m, or at a height nobody measured: carried
    for height in (0.5, None):
        carried = build_sentence(series(lambda t: 0.55, common_fate=True, height=height), "pipe")
        assert carried.tokens == ("robot_moving", "robot_carrying", "has"), height
    # a standing robot pushes nothing: its relation is the distance's
    still = build_sentence(
        series(lambda t: 1.2, speed=lambda t: 0.0, common_fate=True, height=0.14), "cone"
    )
    assert still.trend is Trend.STEADY and "pushes" not in still.tokens
    assert "robot_carrying" not in still.tokens
    # common fate with a cone 1.2 m off: a coincidence of velocities, no push
    far = build_sentence(series(lambda t: 1.2, common_fate=True, height=0.14), "cone")
    assert "pushes" not in far.tokens and far.trend is Trend.STEADY


def test_relations_of_a_loaded_robot_are_words_of_their_own() -> None:
    sentence = build_sentence(series(lambda t: 1.0 - 0.3 * t, carrying=True), "valve")
    assert sentence.tokens == (
        "robot_moving",
        "robot_carrying",
        "carrying_approach_on_path_close",
        "carrying_ttc_short",
    )
    assert sentence.text.startswith("robot approaches valve; robot is moving, carrying;")


def test_off_path_when_the_offset_from_the_line_of_travel_is_large() -> None:
    # Φ = 1: φ = π/2, bearing β = π/4. At 1.0 m the offset is 1.0 sin 45° = 0.71 m, beyond
    # path_half_width_m 0.45: off. At 0.6 m it is 0.42 m: in the way, although Φ ≥ 0.5.
    far = build_sentence(series(lambda t: 1.0, phi=lambda t: 1.0), "box")
    near = build_sentence(series(lambda t: 0.6, phi=lambda t: 1.0), "box")
    assert far.tokens == ("robot_moving", "steady_off_path_mid")
    assert near.tokens == ("robot_moving", "steady_on_path_close")
    # Φ below phi_on_path is on the path at any distance: Φ = 0.3 at 1.6 m (offset 0.67 m).
    ahead = build_sentence(series(lambda t: 1.6, phi=lambda t: 0.3), "box")
    assert ahead.tokens == ("robot_moving", "steady_on_path_far")


def test_leaving_the_path() -> None:
    # Φ = 2 t rises at 2 /s (≥ leaving_path_rate 1 /s); recent Φ 1.8: bearing 60°, offset
    # 0.87 m at 1 m: off the path, and leaving it.
    sentence = build_sentence(series(lambda t: 1.0, phi=lambda t: 2.0 * t), "debris")
    assert sentence.tokens == ("robot_moving", "steady_off_path_mid", "leaving_path")
    assert "debris is off the robot's path and leaving it" in sentence.text


def test_slowing_robot() -> None:
    # Robot speed 0.4 - 0.2 t: slope -0.2 m/s² ≤ -slowing 0.15.
    sentence = build_sentence(series(lambda t: 2.0, speed=lambda t: 0.4 - 0.2 * t), "valve")
    assert sentence.tokens[:2] == ("robot_moving", "robot_slowing")
    assert "robot is moving, slowing down" in sentence.text


@pytest.mark.parametrize("name", [None, "", "   "])
def test_unknown_objects_are_called_unknown(name: str | None) -> None:
    sentence = build_sentence(series(lambda t: 1.0 - 0.3 * t), name)
    assert sentence.name == "unknown"
    assert sentence.text.startswith("robot approaches unknown;")


def test_the_name_never_reaches_the_tokens() -> None:
    # Unlearned objects are "unknown": the words, hence the warning, must come from geometry.
    known = build_sentence(series(lambda t: 1.0 - 0.3 * t), "valve")
    unknown = build_sentence(series(lambda t: 1.0 - 0.3 * t), None)
    assert known.tokens == unknown.tokens
    assert not any("valve" in token for token in known.tokens)


def test_too_short_a_series_gives_no_trend_word() -> None:
    short = series(lambda t: 1.0 - 0.3 * t)[:2]
    sentence = build_sentence(short, "valve")
    assert sentence.trend is Trend.UNKNOWN
    assert sentence.tokens == ("robot_moving", "on_path_mid")
    assert sentence.text.startswith("robot sees valve;")
    # ... unless the object is already near.
    assert build_sentence(series(lambda t: 0.3)[:1], "valve").trend is Trend.NEAR


def test_trend_is_robust_to_a_tracking_glitch_and_to_noise() -> None:
    rng = np.random.default_rng(4)
    noise = dict(zip(STAMPS, rng.normal(0.0, 0.015, len(STAMPS)), strict=True))
    steady = build_sentence(series(lambda t: 1.2 + noise[t]), "box")
    assert steady.trend is Trend.STEADY
    # One frame jumps 0.5 m (a mis-association): the least-squares slope would be -0.02 m/s
    # (0.5 · 0.4 / 1.1 = +0.18 on top of -0.2), "steady"; Theil-Sen still sees the approach.
    glitch = build_sentence(series(lambda t: 1.2 - 0.2 * t + (0.5 if t == 0.9 else 0.0)), "box")
    assert glitch.trend is Trend.APPROACH
    assert glitch.closing_speed == pytest.approx(0.2, abs=0.02)


def test_robust_slope_by_hand() -> None:
    # Pairs of (0,0), (1,1), (2,4): slopes 1, 2, 3 -> median 2.
    assert robust_slope([0.0, 1.0, 2.0], [0.0, 1.0, 4.0]) == 2.0
    with pytest.raises(ValueError):
        robust_slope([1.0, 1.0], [0.0, 1.0])


def test_build_sentence_needs_a_sample() -> None:
    with pytest.raises(ValueError):
        build_sentence([], "valve")


finite = st.floats(min_value=0.0, max_value=3.0, allow_nan=False)


@given(
    st.lists(
        st.tuples(finite, finite, st.floats(0.0, 4.0), st.booleans(), st.booleans()),
        min_size=1,
        max_size=20,
    ),
    st.sampled_from(["valve", None, "spray_can"]),
)
def test_tokens_are_always_from_the_vocabulary(
    rows: list[tuple[float, float, float, bool, bool]], name: str | None
) -> None:
    samples = [
        GestaltSample(
            stamp=k / 15,
            robot_speed=speed,
            distance=distance,
            common_fate=cf,
            continuity=phi,
            robot_carrying=carrying,
        )
        for k, (speed, distance, phi, cf, carrying) in enumerate(rows)
    ]
    sentence = build_sentence(samples, name)
    assert set(sentence.tokens) <= set(VOCABULARY)
    assert sum(t in ("robot_moving", "robot_standing") for t in sentence.tokens) == 1
    assert len(set(sentence.tokens)) == len(sentence.tokens)
    assert sentence.text and math.isfinite(sentence.distance)


def test_config_rejects_bad_values_naming_the_key() -> None:
    with pytest.raises(ValueError, match="near_m"):
        SituationConfig(near_m=-1.0)
    with pytest.raises(ValueError, match="document_max_sentences"):
        SituationConfig(document_max_sentences=0)
    with pytest.raises(ValueError, match="unknown situation config keys"):
        SituationConfig.from_mapping({"nearm": 0.5})
    with pytest.raises(ValueError, match="far_m"):
        SituationConfig.from_mapping({"far_m": "far"})
    assert SituationConfig.from_mapping(SituationConfig().to_dict()) == SituationConfig()
