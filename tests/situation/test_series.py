"""GestaltSample validation and the stamp-ordered window (agents.situation.series)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.situation import GestaltSample, SeriesWindow, distance_from_proximity


def sample(stamp: float, distance: float = 1.0) -> GestaltSample:
    return GestaltSample(
        stamp=stamp, robot_speed=0.3, distance=distance, common_fate=False, continuity=0.0
    )


def stamps(window: SeriesWindow) -> list[float]:
    return [s.stamp for s in window.items()]


@pytest.mark.parametrize(
    "field, value",
    [
        ("stamp", math.nan),
        ("robot_speed", -0.1),
        ("distance", math.inf),
        ("distance", -0.01),
        ("continuity", 4.5),
        ("continuity", -0.5),
        ("relation_value", 1.2),
    ],
)
def test_sample_rejects_values_the_relations_cannot_produce(field: str, value: float) -> None:
    fields = dict(stamp=0.0, robot_speed=0.3, distance=1.0, common_fate=False, continuity=0.0)
    fields[field] = value
    with pytest.raises(ValueError, match=field):
        GestaltSample(**fields)  # type: ignore[arg-type]


def test_distance_from_proximity_inverts_design_5() -> None:
    # D = (d / R_d)², R_d = 3.5 / 2 = 1.75: D = 1 at d = 1.75; d = 0.5 gives D = 0.0816.
    assert distance_from_proximity(1.0) == pytest.approx(1.75)
    assert distance_from_proximity((0.5 / 1.75) ** 2) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        distance_from_proximity(-1.0)


def test_window_keeps_one_second_by_stamp() -> None:
    window = SeriesWindow(window_s=1.0)
    for k in range(21):
        window.add(sample(k / 10))
    # Newest 2.0: everything from 1.0 on stays, older is gone.
    assert stamps(window) == [k / 10 for k in range(10, 21)]
    assert window.newest_stamp == 2.0


def test_window_inserts_late_samples_in_order_and_replaces_duplicates() -> None:
    window = SeriesWindow(window_s=1.0)
    for stamp in (0.0, 0.2, 0.1, 0.4, 0.3):
        assert window.add(sample(stamp))
    assert stamps(window) == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert window.add(sample(0.2, distance=0.5))  # the same frame again, re-sent
    assert len(window) == 5
    assert [s.distance for s in window.items()][2] == 0.5


def test_window_drops_samples_older_than_the_window() -> None:
    window = SeriesWindow(window_s=1.0)
    window.add(sample(3.0))
    assert not window.add(sample(1.5))
    assert stamps(window) == [3.0]


def test_window_restarts_on_a_clock_reset() -> None:
    # A restarted simulator starts its clock at 0 again; without the reset rule every new
    # sample would be "too old" until sim time passed 10 s again.
    window = SeriesWindow(window_s=1.0, clock_reset_s=5.0)
    for k in range(5):
        window.add(sample(10.0 + k / 10))
    assert window.add(sample(0.0))
    assert stamps(window) == [0.0]


def test_window_caps_its_size() -> None:
    window = SeriesWindow(window_s=1.0, max_items=4)
    for k in range(10):
        window.add(sample(k / 100))
    assert stamps(window) == [0.06, 0.07, 0.08, 0.09]


@given(st.lists(st.floats(min_value=0.0, max_value=20.0), min_size=1, max_size=80))
def test_window_invariants_under_any_arrival_order(arrivals: list[float]) -> None:
    window = SeriesWindow(window_s=1.0, clock_reset_s=5.0, max_items=64)
    for stamp in arrivals:
        window.add(sample(stamp))
    kept = stamps(window)
    assert kept == sorted(set(kept))  # sorted, no duplicate stamps
    assert kept[-1] - kept[0] <= 1.0
    assert 1 <= len(kept) <= 64
    assert window.newest_stamp == kept[-1]
