"""Danger levels, the frame's warning and its expiry (agents.situation.danger)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.situation import Level, WarningMonitor, danger_level, frame_warning, worst_level
from team.messages import DangerousObject, DangerWarning


@pytest.mark.parametrize(
    "theta, level",
    [
        (0.0, Level.GREEN),
        (math.nextafter(0.3, 0.0), Level.GREEN),
        (0.3, Level.YELLOW),
        (0.5, Level.YELLOW),
        (math.nextafter(0.7, 0.0), Level.YELLOW),
        (0.7, Level.RED),
        (1.0, Level.RED),
    ],
)
def test_levels_at_and_just_below_the_thresholds(theta: float, level: Level) -> None:
    assert danger_level(theta) is level


@pytest.mark.parametrize("theta", [math.nan, -0.1, 1.5, math.inf])
def test_level_refuses_what_is_not_a_probability(theta: float) -> None:
    with pytest.raises(ValueError):
        danger_level(theta)


def test_worst_level() -> None:
    assert worst_level([Level.GREEN, Level.RED, Level.YELLOW]) is Level.RED
    assert worst_level([Level.YELLOW, Level.STALE, Level.RED]) is Level.STALE
    assert worst_level([]) is Level.GREEN


def obj(object_id: int, theta: float, name: str = "box") -> DangerousObject:
    return DangerousObject(
        id=object_id, name=name, theta_collision=theta, sentence=f"sentence of {object_id}"
    )


def test_frame_warning_takes_the_worst_object_and_says_why() -> None:
    warning = frame_warning(
        12.5, [obj(1, 0.1), obj(2, 0.75, "unknown"), obj(3, 0.4)], now=100.0, valid_for_s=0.5
    )
    assert warning.level is Level.RED
    assert warning.theta_danger == 0.75
    assert [o.id for o in warning.dangerous] == [2, 3]  # red first, the green one left out
    assert warning.sentence == "sentence of 2"
    assert warning.stamp == 12.5
    assert warning.expires_wall == 100.5


def test_an_empty_frame_is_a_fresh_green() -> None:
    warning = frame_warning(3.0, [], now=10.0)
    assert warning.level is Level.GREEN
    assert warning.dangerous == [] and warning.theta_danger == 0.0


def warning(stamp: float, level: Level, expires_wall: float) -> DangerWarning:
    return DangerWarning(
        stamp=stamp,
        level=level,
        theta_danger=0.8 if level is Level.RED else 0.1,
        dangerous=[obj(7, 0.8)] if level is Level.RED else [],
        sentence="robot approaches unknown" if level is Level.RED else "",
        expires_wall=expires_wall,
    )


def test_monitor_is_stale_before_anything_arrives() -> None:
    monitor = WarningMonitor()
    assert monitor.level(now=0.0) is Level.STALE
    assert monitor.current(now=0.0).sentence == "no warning received yet"


def test_monitor_passes_a_fresh_warning_then_goes_stale_on_expiry() -> None:
    monitor = WarningMonitor(max_age_s=1.0)
    assert monitor.observe(warning(5.0, Level.GREEN, expires_wall=100.5), now=100.0)
    assert monitor.level(now=100.4) is Level.GREEN
    # Frames stopped: at the expiry it is stale, never a silent green.
    assert monitor.level(now=100.5) is Level.STALE


def test_stale_keeps_what_was_dangerous() -> None:
    monitor = WarningMonitor()
    monitor.observe(warning(5.0, Level.RED, expires_wall=100.5), now=100.0)
    stale = monitor.current(now=101.3)
    assert stale.level is Level.STALE
    assert [o.id for o in stale.dangerous] == [7]
    assert stale.sentence == "no fresh warning for 1.3 s; last red: robot approaches unknown"


def test_monitor_does_not_trust_a_sender_clock_that_runs_ahead() -> None:
    # The sender's clock is 10 s ahead: expires_wall alone would keep this warning for 10 s.
    monitor = WarningMonitor(max_age_s=1.0)
    monitor.observe(warning(5.0, Level.GREEN, expires_wall=110.5), now=100.0)
    assert monitor.level(now=100.9) is Level.GREEN
    assert monitor.level(now=101.1) is Level.STALE


def test_monitor_ignores_a_late_warning_while_the_current_one_is_fresh() -> None:
    monitor = WarningMonitor()
    monitor.observe(warning(5.0, Level.RED, expires_wall=100.5), now=100.0)
    assert not monitor.observe(warning(4.9, Level.GREEN, expires_wall=100.6), now=100.1)
    assert monitor.level(now=100.2) is Level.RED
    # Once stale, an older stamp is a restart of the wide view or the simulator: taken.
    assert monitor.observe(warning(0.1, Level.GREEN, expires_wall=102.5), now=102.0)
    assert monitor.level(now=102.1) is Level.GREEN


@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 10.0),  # stamp
            st.sampled_from([Level.GREEN, Level.YELLOW, Level.RED]),
            st.floats(0.0, 2.0),  # validity
            st.floats(0.0, 1.0),  # gap before it arrives
        ),
        max_size=20,
    ),
    st.floats(0.0, 5.0),
)
def test_monitor_is_never_green_once_its_warning_is_too_old(
    arrivals: list[tuple[float, Level, float, float]], wait: float
) -> None:
    monitor = WarningMonitor(max_age_s=1.0)
    now = 0.0
    last_taken: tuple[float, float] | None = None  # (received, expires_wall)
    for stamp, level, validity, gap in arrivals:
        now += gap
        if monitor.observe(warning(stamp, level, expires_wall=now + validity), now=now):
            last_taken = (now, now + validity)
    now += wait
    shown = monitor.level(now=now)
    if last_taken is None or now >= last_taken[1] or now - last_taken[0] > 1.0:
        assert shown is Level.STALE
    else:
        assert shown is not Level.STALE
