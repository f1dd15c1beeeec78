"""`team soak`'s arithmetic: growth per hour from samples, the window, rising counters."""

from __future__ import annotations

from lab.bench.team import Snapshot
from lab.soak import agent_report, slope_per_hour, window_start
from team.messages import AgentStatus


def _status(counters: dict[str, int], rate: float, pid: int = 1) -> AgentStatus:
    return AgentStatus(
        name="a",
        kind="k",
        host="h",
        pid=pid,
        version="0",
        state="running",
        uptime_s=1.0,
        rates_hz={"out:x": rate, "in:y": 99.0},
        counters=counters,
        sections_ms={},
        info={},
    )


def test_a_steady_climb_is_its_slope_per_hour() -> None:
    points = [(t, 100.0 + 0.01 * t) for t in range(0, 600, 10)]  # 0.01 MB/s
    assert abs(slope_per_hour(points) - 36.0) < 1e-6
    assert slope_per_hour([(0.0, 5.0)]) == 0.0


def test_the_window_skips_five_minutes_or_takes_the_second_half() -> None:
    assert window_start(3600.0)[0] == 300.0
    start, why = window_start(120.0)
    assert start == 60.0 and "too short" in why


def test_an_agent_report_from_its_samples() -> None:
    samples = [
        (
            float(t),
            Snapshot(
                wall=1000.0 + t,
                cpu_s=0.5 * t,  # half a core
                rss_mb=200.0 + (0.02 * t if t >= 300 else 0.0),
                status=_status({"dropped_malformed": 3 if t > 500 else 0, "sent": t}, 10.0),
            ),
        )
        for t in range(0, 901, 10)
    ]
    report = agent_report(samples, 300.0)
    assert abs(report["rss_growth_mb_per_hour"] - 72.0) < 1e-6  # 0.02 MB/s after settling
    assert abs(report["rss_growth_per_hour"] - 72.0 / 206.0) < 1e-3  # of the RSS at 300 s
    assert abs(report["cpu"] - 0.5) < 1e-9
    assert report["errors_rising"] == {"dropped_malformed": 3}
    assert report["rates"] == {"out:x": {"first_hz": 10.0, "last_hz": 10.0, "change": 0.0}}
    assert report["restarted"] is False


def test_a_bounded_saw_tooth_has_flat_peaks_and_a_leak_has_rising_ones() -> None:
    from lab.soak import block_peaks

    tooth = [(float(t), 200.0 + (t % 300) * 0.1) for t in range(0, 1800, 10)]  # resets each 300 s
    peaks = block_peaks(tooth, 300.0)
    assert len(peaks) == 6 and abs(slope_per_hour(peaks)) < 1e-6
    leak = [(t, v + t * 0.01) for t, v in tooth]
    assert slope_per_hour(block_peaks(leak, 300.0)) > 30.0  # 0.01 MB/s = 36 MB/h
