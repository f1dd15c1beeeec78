"""`team bench team`: the whole team on this machine, what each agent costs and keeps up with.

Starts `team up` (its own process tree, the default team or `--config`), times it until
the launcher says every agent announced itself, lets it warm up, then measures for
`duration_s`: each agent's CPU (cores, from the utime + stime of /proc/<pid>/stat over
the window; the launcher's own beside), its resident memory, its loop rate against the
rate it is configured to keep, the share of its camera's frames it did not process, its
section timings (from its status queryable), and camera stamp -> warning latency as
`team bench e2e` measures it (the frame's send time carried in the warning, to the
warning's arrival in this process). One JSON object; the README's performance rows come
from it. The machine's load average rides along: other work moves latency more than CPU.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from lab.running import running_team
from team import codec, keys
from team.bus import zenoh_config
from team.config import TeamConfig
from team.messages import AgentStatus, DangerWarning, SimClock

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
PAGE_BYTES = os.sysconf("SC_PAGE_SIZE")
# Which camera's frames an agent kind processes, by the simulator's per-camera counters.
CAMERA_OF_KIND = {"wide_view": "wide", "local_view": "local"}
# The info key in which those agents count the frames they processed.
FRAMES_INFO_KEY = "frames"


@dataclass
class Snapshot:
    """What the bench reads of one agent at one moment."""

    wall: float
    cpu_s: float
    rss_mb: float
    status: AgentStatus | None


@dataclass
class Window:
    """Two snapshots per agent: the window's start and end."""

    start: dict[str, Snapshot] = field(default_factory=dict)
    end: dict[str, Snapshot] = field(default_factory=dict)


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (its threads included), from /proc/<pid>/stat."""
    text = Path(f"/proc/{pid}/stat").read_text()
    fields = text[text.rindex(")") + 2 :].split()  # the name may hold spaces
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def rss_mb(pid: int) -> float:
    resident = int(Path(f"/proc/{pid}/statm").read_text().split()[1])
    return resident * PAGE_BYTES / 1e6


def configured_rate_hz(team: TeamConfig, kind: str, settings: Any) -> float | None:
    """The rate an agent should keep: its loop's, or (event-driven) its camera's."""
    sim = next((s.settings for s in team.agents.values() if s.kind == "worker_sim"), None)
    rtf = float(getattr(sim, "real_time_factor", 1.0))
    if kind == "worker_sim":
        return float(settings.control_hz) * rtf
    if kind in CAMERA_OF_KIND:
        if kind == "local_view" and getattr(settings, "rate_hz", None):
            return float(settings.rate_hz)
        camera = getattr(sim, CAMERA_OF_KIND[kind], None)
        return None if camera is None else float(camera.rate_hz) * rtf
    return None


def _statuses(session: zenoh.Session, team: str) -> dict[str, AgentStatus]:
    found: dict[str, AgentStatus] = {}
    for reply in session.get(f"{keys.prefix(team)}/agents/*/status", timeout=2.0):
        if reply.ok is None:
            continue
        with contextlib.suppress(codec.DecodeError):
            status = codec.decode_as(AgentStatus, reply.ok.payload.to_bytes())
            found[status.name] = status
    return found


def _snapshot(session: zenoh.Session, team: str, pids: dict[str, int]) -> dict[str, Snapshot]:
    statuses = _statuses(session, team)
    for name, status in statuses.items():
        pids.setdefault(name, status.pid)
    out = {}
    for name, pid in pids.items():
        with contextlib.suppress(OSError):
            out[name] = Snapshot(time.time(), cpu_seconds(pid), rss_mb(pid), statuses.get(name))
    return out


def _frame_counts(status: AgentStatus | None) -> dict[str, int]:
    """The simulator's per-camera frame counters ("local:12, wide:30")."""
    counts: dict[str, int] = {}
    if status is None:
        return counts
    for part in status.info.get("frames", "").split(","):
        name, _, value = part.strip().partition(":")
        if value.isdigit():
            counts[name] = int(value)
    return counts


def _processed(status: AgentStatus | None) -> int | None:
    if status is None:
        return None
    value = status.info.get(FRAMES_INFO_KEY, "")
    return int(value) if value.isdigit() else None


def _loop_steps(status: AgentStatus | None) -> int | None:
    return None if status is None else status.counters.get("loop_steps")


def summarise(window: Window, team: TeamConfig) -> dict[str, Any]:
    """Per agent: cores, RSS, rate against configured, dropped frames, sections."""
    sim_name = next((n for n, s in team.agents.items() if s.kind == "worker_sim"), None)
    sim_start = _frame_counts(window.start[sim_name].status) if sim_name in window.start else {}
    sim_end = _frame_counts(window.end[sim_name].status) if sim_name in window.end else {}
    agents: dict[str, Any] = {}
    for name, end in window.end.items():
        start = window.start.get(name)
        if start is None or name == "launcher":
            continue
        span = max(end.wall - start.wall, 1e-6)
        spec = team.agents.get(name)
        kind = spec.kind if spec is not None else (end.status.kind if end.status else "")
        row: dict[str, Any] = {
            "cpu_cores": round((end.cpu_s - start.cpu_s) / span, 3),
            "rss_mb": round(end.rss_mb, 1),
            "rate_hz": None,
            "configured_rate_hz": None
            if spec is None
            else configured_rate_hz(team, kind, spec.settings),
            "frames_dropped_frac": None,
        }
        steps0, steps1 = _loop_steps(start.status), _loop_steps(end.status)
        if steps0 is not None and steps1 is not None:
            row["rate_hz"] = round((steps1 - steps0) / span, 2)
        camera = CAMERA_OF_KIND.get(kind)
        done0, done1 = _processed(start.status), _processed(end.status)
        if camera and camera in sim_start and camera in sim_end and None not in (done0, done1):
            sent = sim_end[camera] - sim_start[camera]
            processed = done1 - done0  # type: ignore[operator]
            if sent > 0:
                row["frames_sent"] = sent
                row["frames_processed"] = processed
                row["frames_dropped_frac"] = round(max(0.0, 1.0 - processed / sent), 4)
            if kind == "wide_view":  # event-driven: its rate is the frames it answers
                row["rate_hz"] = round(processed / span, 2)
        if end.status is not None:
            row["sections_ms"] = end.status.sections_ms
            row["rates_hz"] = end.status.rates_hz
        agents[name] = row
    return agents


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def bench_team(
    *,
    duration_s: float = 20.0,
    warmup_s: float = 5.0,
    config: str | None = None,
    overrides: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Run the team, measure it over `duration_s` after `warmup_s`, stop it; one report."""
    load_start = [round(x, 2) for x in os.getloadavg()]
    latencies: list[float] = []
    measuring = threading.Event()

    def on_warning(sample: zenoh.Sample) -> None:
        if not measuring.is_set():
            return
        try:
            warning = codec.decode_as(DangerWarning, sample.payload.to_bytes())
        except codec.DecodeError:
            return
        if warning.frame_sent_wall > 0:
            latencies.append(time.time() - warning.frame_sent_wall)

    # Sim seconds played in the window (an episode that ends starts again at 0).
    sim_clock = {"last": -1.0, "played": 0.0}

    def on_clock(sample: zenoh.Sample) -> None:
        try:
            stamp = codec.decode_as(SimClock, sample.payload.to_bytes()).stamp
        except codec.DecodeError:
            return
        last = sim_clock["last"]
        if measuring.is_set() and last >= 0 and stamp > last:
            sim_clock["played"] += stamp - last
        sim_clock["last"] = stamp

    window = Window()
    with running_team(config, overrides, duration_s=3600, record=False) as run:
        team = run.team
        run.wait_announced()
        with contextlib.closing(
            zenoh.open(zenoh_config(team.zenoh, connect=(run.endpoint,)))
        ) as session:
            sub = session.declare_subscriber(keys.key(team.team, keys.WARNING), on_warning)
            clock = session.declare_subscriber(keys.key(team.team, keys.SIM_CLOCK), on_clock)
            time.sleep(warmup_s)
            pids = {"launcher": run.process.pid}
            window.start = _snapshot(session, team.team, pids)
            measuring.set()
            time.sleep(duration_s)
            measuring.clear()
            window.end = _snapshot(session, team.team, pids)
            sub.undeclare()
            clock.undeclare()
    agents = summarise(window, team)
    played = sim_clock["played"]
    for row in agents.values():  # less sensitive to load: CPU per second the site played
        row["cpu_s_per_sim_s"] = (
            round(row["cpu_cores"] * duration_s / played, 3) if played else None
        )
    launcher_cores = None
    if "launcher" in window.start and "launcher" in window.end:
        a, b = window.start["launcher"], window.end["launcher"]
        launcher_cores = round((b.cpu_s - a.cpu_s) / max(b.wall - a.wall, 1e-6), 3)
    agents_total = sum(row["cpu_cores"] for row in agents.values())
    e2e: dict[str, Any] = {"warnings": len(latencies)}
    if latencies:
        e2e["p50_ms"] = round(statistics.median(latencies) * 1e3, 2)
        e2e["p99_ms"] = round(_percentile(latencies, 0.99) * 1e3, 2)
        e2e["rate_hz"] = round(len(latencies) / duration_s, 2)
    return {
        "agents": agents,
        "cpu_cores_total": round(agents_total + (launcher_cores or 0.0), 3),
        "cpu_cores_agents": round(agents_total, 3),
        "launcher_cpu_cores": launcher_cores,
        "e2e": e2e,
        # Below 1 the simulator could not keep real time: rates and latencies suffer.
        "sim_real_time_factor": round(sim_clock["played"] / duration_s, 3),
        "startup_s": round(run.startup_s, 2) if run.startup_s is not None else None,
        "duration_s": duration_s,
        "warmup_s": warmup_s,
        "config": config or str(team.source),
        "load_avg_start": load_start,
        "load_avg_end": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
    }
