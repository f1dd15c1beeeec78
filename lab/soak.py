"""`team soak`: the default team for a long while, and whether anything grows or drifts.

Every `every_s` it takes `team bench team`'s snapshot of each agent (CPU seconds and
RSS from /proc, its status queryable: message rates and counters). At the end, per
agent: the RSS trend as growth per hour (a least-squares slope over the window after
the first 5 minutes — for runs too short for that, over their second half, and the
report says which window), CPU in cores over the window, each published rate in the
window's first and last third, and the counters that name errors or drops and rose.
A benchmark: it reports, it does not judge (the targets are in the README).
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

import zenoh

from lab.bench.team import Snapshot, _snapshot
from lab.running import running_team
from team.bus import zenoh_config

#: RSS before this (s) is start-up: imports, models, caches filling.
SETTLE_S = 300.0
#: Blocks (s) whose RSS peaks give the trend of a saw-tooth: the console's segment length.
PEAK_BLOCK_S = 300.0
#: Counters whose rise means something went wrong (or was dropped).
ERROR_WORDS = ("error", "malformed", "rejected", "dropped", "failed", "timeout")


def slope_per_hour(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t seconds, value) in value per hour; 0 for < 2 points."""
    if len(points) < 2:
        return 0.0
    ts = [t for t, _ in points]
    mean_t, mean_v = statistics.fmean(ts), statistics.fmean(v for _, v in points)
    var = sum((t - mean_t) ** 2 for t in ts)
    if var == 0:
        return 0.0
    cov = sum((t - mean_t) * (v - mean_v) for t, v in points)
    return cov / var * 3600.0


def block_peaks(points: list[tuple[float, float]], block_s: float) -> list[tuple[float, float]]:
    """The largest value of each `block_s` block of (t, value), at the block's middle."""
    blocks: dict[int, float] = {}
    for t, v in points:
        key = int(t // block_s)
        blocks[key] = max(blocks.get(key, v), v)
    return [((k + 0.5) * block_s, v) for k, v in sorted(blocks.items())]


def window_start(duration_s: float) -> tuple[float, str]:
    """(seconds into the run where the judged window starts, how it was chosen)."""
    if duration_s >= 2 * SETTLE_S:
        return SETTLE_S, f"after the first {SETTLE_S:g} s"
    return duration_s / 2, f"the second half ({duration_s / 2:g} s on): run too short for 5 min"


def agent_report(samples: list[tuple[float, Snapshot]], start_s: float) -> dict[str, Any]:
    """One agent's trend over its samples from `start_s` (t seconds into the run)."""
    window = [(t, s) for t, s in samples if t >= start_s]
    if len(window) < 2:
        return {"samples": len(window), "note": "too few samples in the window"}
    pids = {s.status.pid for _, s in window if s.status is not None}
    first, last = window[0], window[-1]
    rss = [(t, s.rss_mb) for t, s in window]
    growth_mb_h = slope_per_hour(rss)
    peaks = block_peaks(rss, PEAK_BLOCK_S)
    span = last[0] - first[0]
    third = max(len(window) // 3, 1)
    return {
        "rss_mb_start": round(first[1].rss_mb, 1),
        "rss_mb_end": round(last[1].rss_mb, 1),
        "rss_growth_mb_per_hour": round(growth_mb_h, 2),
        "rss_growth_per_hour": round(growth_mb_h / max(first[1].rss_mb, 1e-6), 4),
        "rss_mb_max": round(max(v for _, v in rss), 1),
        # A saw-tooth (the console's file segments) has a slope inside each tooth; what
        # grows without bound shows in the trend of the blocks' peaks.
        "rss_peaks_growth_per_hour": None
        if len(peaks) < 2
        else round(slope_per_hour(peaks) / max(peaks[0][1], 1e-6), 4),
        "cpu": round((last[1].cpu_s - first[1].cpu_s) / max(span, 1e-6), 3),
        "rates": _rates(window[:third], window[-third:]),
        "errors_rising": _rising(first[1], last[1]),
        "restarted": len(pids) > 1,
        "rss_mb_each_minute": [round(v, 1) for t, v in rss if int(t) % 60 < 10],
        "samples": len(window),
    }


def _rates(early: list[tuple[float, Snapshot]], late: list[tuple[float, Snapshot]]) -> Any:
    """Each published rate (Hz): its mean in the window's first and last third."""

    def means(part: list[tuple[float, Snapshot]]) -> dict[str, float]:
        keys = {k for _, s in part if s.status for k in s.status.rates_hz if k.startswith("out:")}
        return {
            k: statistics.fmean(s.status.rates_hz.get(k, 0.0) for _, s in part if s.status)
            for k in keys
        }

    a, b = means(early), means(late)
    out = {}
    for key in sorted(a.keys() | b.keys()):
        first, last = a.get(key, 0.0), b.get(key, 0.0)
        change = (last - first) / first if first else None
        out[key] = {
            "first_hz": round(first, 2),
            "last_hz": round(last, 2),
            "change": None if change is None else round(change, 3),
        }
    return out


def _rising(first: Snapshot, last: Snapshot) -> dict[str, int]:
    """Error and drop counters that went up over the window, by how much."""
    if first.status is None or last.status is None:
        return {}
    before, after = first.status.counters, last.status.counters
    return {
        name: after[name] - before.get(name, 0)
        for name in sorted(after)
        if any(word in name for word in ERROR_WORDS) and after[name] > before.get(name, 0)
    }


def run_soak(
    *, duration_s: float = 3600.0, every_s: float = 10.0, config: str | None = None
) -> dict[str, Any]:
    """Run the team `duration_s`, sample every `every_s`, report each agent's trends."""
    load_start = [round(x, 2) for x in os.getloadavg()]
    samples: dict[str, list[tuple[float, Snapshot]]] = {}
    loads: list[float] = []
    with running_team(config) as running:
        running.wait_announced()
        session = zenoh.open(zenoh_config(running.team.zenoh, connect=(running.endpoint,)))
        try:
            started = time.monotonic()
            next_at = started
            while time.monotonic() - started < duration_s:
                t = time.monotonic() - started
                pids = {"launcher": running.process.pid}  # fresh: a restart has a new pid
                for name, snap in _snapshot(session, running.team.team, pids).items():
                    samples.setdefault(name, []).append((t, snap))
                loads.append(os.getloadavg()[0])
                next_at += every_s
                time.sleep(max(next_at - time.monotonic(), 0.0))
        finally:
            session.close()
    start_s, window = window_start(duration_s)
    agents = {name: agent_report(rows, start_s) for name, rows in samples.items()}
    growth = [a["rss_growth_per_hour"] for a in agents.values() if "rss_growth_per_hour" in a]
    return {
        "agents": agents,
        "max_rss_growth_per_hour": max(growth, default=None),
        "window": window,
        "duration_s": duration_s,
        "every_s": every_s,
        "load_avg_start": load_start,
        "load_avg_mean": round(statistics.fmean(loads), 2) if loads else None,
        "load_avg_end": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
    }
