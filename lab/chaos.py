"""`team chaos`: the default team under faults while it works, and how it recovers.

At seeded random moments it kills an agent (SIGKILL or SIGTERM, as a crash or a stray
`kill` would), stops a camera's stream for a few seconds (the simulator's fault drill,
SIGUSR1 / SIGUSR2), or cuts the link to an agent on a second host (a network namespace;
only where one can be made). For each fault it watches the bus from outside and says:

- `back_s`: kill -> the agent's liveliness token is up again (the launcher restarted it);
- `wide_roi_s`, `local_roi_s`, `warning_s`: the fault's end -> the ROI proposal, the
  merged ROI and a warning that is not `stale` flow again (after the agent is back);
- `recovery_s`: the largest of those; `recovered` when all came within `recover_timeout_s`;
- `base_stop_s`: when a base's commander died (operator -> the working robot, local view
  -> the local robot), sim seconds from the kill until the simulator reports it stopped
  (its deadman engaged or it stands still), and `standstill_s` until it stands still;
- `turned_stale`, `green_while_stale`: while the wide view had no fresh frame, whether a
  receiver was shown `stale`, and how many green warnings it could still have shown
  (None: fresh again before a warning had to turn stale, as when a standby takes over);
- `orphans`: processes of the run left behind (in the killed agent's session, or naming
  the run's port without being one of the live agents).

One JSON object at the end; the exit code is 0 only when every fault recovered, no
green was shown on stale data and nothing was left behind.
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import math
import os
import random
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from lab.bench.team import _statuses
from lab.running import RunningTeam, processes_of_run, running_team
from team import codec, keys
from team.bus import zenoh_config
from team.messages import (
    DangerWarning,
    LocalBaseCommand,
    LocalOdometry,
    MergedRoi,
    RoiProposal,
    SimClock,
    WarningLevel,
    WorkerCommand,
    WorkerState,
)

KILLS = {"sigkill": signal.SIGKILL, "sigterm": signal.SIGTERM}
STREAM_SIGNALS = {"wide": signal.SIGUSR1, "local": signal.SIGUSR2}
KINDS = (*KILLS, "stream_stop", "link_cut")
#: The base each agent commands: its death must stop that base by the deadman.
COMMANDED_BASE = {"scripted_operator": "worker", "local_view": "local"}
#: A base below this speed (m/s and rad/s) stands still.
STILL = 1e-3
#: After the wide view's input stops, warnings in flight may still arrive this long (s)
#: past frame_timeout_s + warning_valid_s before a receiver must be shown `stale`.
STALE_GRACE_S = 0.5
#: How long the team has, once announced, to have its ROI and warning flowing (s).
READY_TIMEOUT_S = 120.0
#: How long a fault waits for the team's standbys to be ready again (s).
STANDBY_WAIT_S = 120.0


class ChaosError(Exception):
    """A chaos request that cannot run (an unknown fault, no such agent), in one line."""


@dataclass(frozen=True, slots=True)
class FaultPlan:
    """One fault to inject: its kind and the agent (or camera) it hits."""

    kind: str
    target: str

    @classmethod
    def parse(cls, text: str) -> FaultPlan:
        kind, _, target = text.partition(":")
        if kind not in KINDS or not target:
            raise ChaosError(f"a fault is KIND:AGENT with KIND one of {', '.join(KINDS)}: {text!r}")
        return cls(kind, target)


@dataclass
class Observed:
    """What the bus said, as (receive wall time, ...) rows in arrival order."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    alive: dict[str, list[tuple[float, bool]]] = field(default_factory=dict)
    wide_roi: list[tuple[float, int]] = field(default_factory=list)
    local_roi: list[tuple[float, int, str]] = field(default_factory=list)  # based_on, mode
    warnings: list[tuple[float, WarningLevel, float]] = field(default_factory=list)
    bases: dict[str, list[tuple[float, float, float, bool]]] = field(
        default_factory=lambda: {"worker": [], "local": []}
    )
    # (receive wall, sim time then) of each command to a base
    commands: dict[str, list[tuple[float, float]]] = field(
        default_factory=lambda: {"worker": [], "local": []}
    )
    sim_time: float = 0.0

    def first_after(self, rows: Sequence[tuple[Any, ...]], t: float) -> tuple[Any, ...] | None:
        with self.lock:
            i = bisect.bisect_left(rows, (t,))
            return rows[i] if i < len(rows) else None

    def back_after(self, agent: str, t: float) -> float | None:
        with self.lock:
            events = list(self.alive.get(agent, []))
        return next((wall for wall, up in events if up and wall > t), None)

    def went_away(self, agent: str, t: float) -> bool:
        with self.lock:
            return any(not up and wall > t for wall, up in self.alive.get(agent, []))

    def fresh_warning_after(self, t: float) -> float | None:
        with self.lock:
            i = bisect.bisect_left(self.warnings, (t,))
            rows = self.warnings[i:]
        return next((w for w, level, _ in rows if level is not WarningLevel.STALE), None)


def _on(kind: type[Any], handler: Callable[[Any], None]) -> Callable[[zenoh.Sample], None]:
    def callback(sample: zenoh.Sample) -> None:
        with contextlib.suppress(codec.DecodeError):
            handler(codec.decode_as(kind, sample.payload.to_bytes()))

    return callback


def observe(session: zenoh.Session, team: str, seen: Observed) -> list[Any]:
    """Thin subscribers that only append what arrives, stamped with its arrival."""

    def add(rows: list[Any], *row: Any) -> None:
        with seen.lock:
            rows.append((time.time(), *row))

    def on_base(name: str) -> Callable[[Any], None]:
        def handler(msg: WorkerState | LocalOdometry) -> None:
            speed = max(abs(v) for v in msg.velocity)
            add(seen.bases[name], msg.stamp, speed, msg.deadman_stopped)

        return handler

    def on_command(name: str) -> Callable[[Any], None]:
        return lambda _cmd: add(seen.commands[name], seen.sim_time)

    def on_clock(clock: SimClock) -> None:
        seen.sim_time = clock.stamp

    def on_token(sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with seen.lock:
            seen.alive.setdefault(name, []).append(
                (time.time(), sample.kind == zenoh.SampleKind.PUT)
            )

    def sub(topic: keys.Topic, handler: Callable[[zenoh.Sample], None]) -> Any:
        return session.declare_subscriber(keys.key(team, topic), handler)

    return [
        sub(keys.WIDE_ROI, _on(RoiProposal, lambda r: add(seen.wide_roi, r.roi_seq))),
        sub(keys.LOCAL_ROI, _on(MergedRoi, lambda r: add(seen.local_roi, r.based_on, r.mode))),
        sub(
            keys.WARNING,
            _on(DangerWarning, lambda w: add(seen.warnings, w.level, w.expires_wall)),
        ),
        sub(keys.WORKER_STATE, _on(WorkerState, on_base("worker"))),
        sub(keys.LOCAL_ODOM, _on(LocalOdometry, on_base("local"))),
        sub(keys.SIM_CLOCK, _on(SimClock, on_clock)),
        sub(keys.WORKER_CMD, _on(WorkerCommand, on_command("worker"))),
        sub(keys.LOCAL_BASE_CMD, _on(LocalBaseCommand, on_command("local"))),
        session.liveliness().declare_subscriber(
            keys.agent_token(team, "*"), on_token, history=True
        ),
    ]


def _wait(condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@dataclass
class Chaos:
    """One chaos run: the team, the bus as seen from outside, the faults so far."""

    running: RunningTeam
    session: zenoh.Session
    seen: Observed
    recover_timeout_s: float
    started: float = field(default_factory=time.time)
    pids: dict[str, int] = field(default_factory=dict)
    sessions_killed: list[int] = field(default_factory=list)
    link: Any = None  # a lab.netns.Link when one agent runs on a second host

    @property
    def team_name(self) -> str:
        return self.running.team.team

    def refresh_pids(self) -> dict[str, int]:
        for name, status in _statuses(self.session, self.team_name).items():
            self.pids[name] = status.pid
        return self.pids

    def flowing(self, since: float) -> dict[str, float | None]:
        """When the ROI, the merged ROI and a fresh warning first came after `since`."""
        seen = self.seen
        roi, local = seen.first_after(seen.wide_roi, since), seen.first_after(seen.local_roi, since)
        return {
            "wide_roi": None if roi is None else roi[0],
            "local_roi": None if local is None else local[0],
            "warning": seen.fresh_warning_after(since),
        }

    def wait_flowing(self, since: float, timeout_s: float | None = None) -> dict[str, float | None]:
        timeout_s = self.recover_timeout_s if timeout_s is None else timeout_s
        _wait(lambda: None not in self.flowing(since).values(), timeout_s)
        return self.flowing(since)

    def kind_of(self, agent: str) -> str:
        spec = self.running.team.agents.get(agent)
        return "" if spec is None else spec.kind

    # --- the faults ----------------------------------------------------------

    def inject(self, plan: FaultPlan) -> dict[str, Any]:
        if plan.kind in KILLS:
            return self.kill(plan.target, plan.kind)
        if plan.kind == "stream_stop":
            return self.stop_stream(plan.target)
        return self.cut_link(plan.target)

    def kill(self, agent: str, how: str) -> dict[str, Any]:
        pid = self.refresh_pids().get(agent)
        if pid is None:
            raise ChaosError(f"no running agent {agent!r} (running: {', '.join(self.pids)})")
        t0, sim0 = time.time(), self.seen.sim_time
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, KILLS[how])
        self.sessions_killed.append(pid)
        back = None
        if _wait(lambda: self.seen.back_after(agent, t0) is not None, self.recover_timeout_s):
            back = self.seen.back_after(agent, t0)
        flow = self.wait_flowing(back or t0) if back is not None else self.flowing(math.inf)
        fault: dict[str, Any] = {"kind": how, "agent": agent, "pid": pid}
        recovery: dict[str, Any] = {"back_s": _since(back, t0)}
        recovery |= {f"{k}_s": _since(v, t0) for k, v in flow.items()}
        base = COMMANDED_BASE.get(self.kind_of(agent))
        if base is not None:
            recovery |= self.base_stop(base, t0, sim0, until=(back or time.time()) + 1.0)
        if self.kind_of(agent) in ("wide_view", "worker_sim"):
            recovery |= self.stale_check(t0, flow["warning"])
        if self.kind_of(agent) == "wide_view":  # the local view must go on with its own ROI
            with self.seen.lock:
                modes = [m for w, _, m in self.seen.local_roi if t0 + 1.0 < w < (back or t0)]
            recovery["local_own_roi_while_away"] = modes.count("own_roi")
            recovery["local_merged_while_away"] = modes.count("merged")
        return self._finish(fault, recovery, t0)

    def stop_stream(self, camera: str) -> dict[str, Any]:
        if camera not in STREAM_SIGNALS:
            raise ChaosError(
                f"stream_stop takes a camera ({', '.join(STREAM_SIGNALS)}): {camera!r}"
            )
        sim = next((n for n, s in self.running.team.agents.items() if s.kind == "worker_sim"), "")
        pid = self.refresh_pids().get(sim)
        if pid is None:
            raise ChaosError("no running simulator to stop a stream of")
        stop_s = float(getattr(self.running.team.agents[sim].settings, "stream_stop_s", 3.0))
        t0 = time.time()
        os.kill(pid, STREAM_SIGNALS[camera])
        resumed = t0 + stop_s
        time.sleep(stop_s)
        flow = self.wait_flowing(resumed)
        fault: dict[str, Any] = {"kind": "stream_stop", "agent": camera, "stopped_s": stop_s}
        recovery: dict[str, Any] = {f"{k}_s": _since(v, resumed) for k, v in flow.items()}
        if camera == "wide":
            recovery |= self.stale_check(t0, flow["warning"])
        return self._finish(fault, recovery, t0)

    def cut_link(self, agent: str) -> dict[str, Any]:
        if self.link is None or self.link.agent != agent:
            raise ChaosError(f"no link to cut to {agent!r}: it does not run on a second host")
        t0, sim0 = time.time(), self.seen.sim_time
        self.link.cut()
        time.sleep(self.link.cut_s)
        self.link.restore()
        restored = time.time()
        back: float | None = restored
        if self.seen.went_away(agent, t0):  # Zenoh's lease ran out during the cut
            _wait(lambda: self.seen.back_after(agent, t0) is not None, self.recover_timeout_s)
            back = self.seen.back_after(agent, t0)
        flow = self.wait_flowing(back or restored)
        fault: dict[str, Any] = {"kind": "link_cut", "agent": agent, "cut_s": self.link.cut_s}
        with self.seen.lock:  # the cut is real: nothing of the far agent came through it
            fault["merged_roi_during_cut"] = sum(
                1 for wall, *_ in self.seen.local_roi if t0 + 1.0 < wall < restored
            )
        # The token may stay up through a short cut (Zenoh's lease outlives it): then the
        # link is back when the agent's messages flow again.
        recovery: dict[str, Any] = {"back_s": _since(back, restored)}
        recovery |= {f"{k}_s": _since(v, restored) for k, v in flow.items()}
        base = COMMANDED_BASE.get(self.kind_of(agent))
        if base is not None:
            recovery |= self.base_stop(base, t0, sim0, until=(back or restored) + 1.0)
        return self._finish(fault, recovery, t0)

    # --- what each fault must show ----------------------------------------------

    def base_stop(self, base: str, t0: float, sim0: float, until: float) -> dict[str, Any]:
        """The base must stop by its deadman when its commander's commands stop for longer.

        Over the commands from the last one before the fault (`t0`, wall) to the first one
        after its end (`until`): the first gap longer than the deadman. `base_stop_s`: sim
        seconds from that gap's last command to the first state that says the base stopped
        (deadman engaged, or standing still); None when no gap was that long (the commander
        was back before the deadman was due). `standstill_s` until it stood still.
        """
        seen = self.seen
        with seen.lock:
            cmds = seen.commands[base]
            lo = max(bisect.bisect_left(cmds, (t0,)) - 1, 0)
            hi = bisect.bisect_left(cmds, (until,)) + 1
            sims = [sim for _, sim in cmds[lo:hi]] or [sim0]
            rows = list(seen.bases[base])
        if not cmds or cmds[lo][0] >= t0:  # no command before the fault: it was idle
            sims = [sim0, *sims]
        sims.append(math.inf if hi > len(cmds) else sims[-1])  # none after: a gap to now
        deadman = self.deadman_s()
        gaps = list(itertools.pairwise(sims))
        gap = next(((a, b) for a, b in gaps if b - a > deadman), None)
        out: dict[str, Any] = {"base": base, "deadman_s": deadman}
        finite = [b - a for a, b in gaps if not math.isinf(b)]
        out["longest_command_gap_s"] = round(max(finite), 3) if finite else None
        if gap is None:
            out["base_stop_s"] = None  # its commander was back before the deadman was due
            return out
        last_cmd = gap[0]
        recent = [r for r in rows if r[0] >= t0 - 1.0]
        reset = next(
            (i for i in range(1, len(recent)) if recent[i][1] < recent[i - 1][1] - 1e-6), None
        )
        if reset is not None:  # a new episode began (sim time from 0): bases placed anew
            out["episode_reset"] = True
            recent = recent[:reset]
        after = [r for r in recent if r[1] >= last_cmd]
        stop = next((r for r in after if r[3] or r[2] < STILL), None)
        still = next((r for r in after if r[2] < STILL), None)
        out["base_stop_s"] = None if stop is None else round(stop[1] - last_cmd, 3)
        out["standstill_s"] = None if still is None else round(still[1] - last_cmd, 3)
        out["base_stopped"] = stop is not None
        out["last_command_sim_s"] = round(last_cmd, 3)
        out["stopped_at_sim_s"] = None if stop is None else round(stop[1], 3)
        return out

    def deadman_s(self) -> float:
        sim = next(s.settings for s in self.running.team.agents.values() if s.kind == "worker_sim")
        return float(sim.deadman_s)

    def stale_check(self, t0: float, fresh_again: float | None) -> dict[str, Any]:
        """While the wide view had no fresh frame: was `stale` shown, and any green?"""
        wide = next(s.settings for s in self.running.team.agents.values() if s.kind == "wide_view")
        grace = wide.frame_timeout_s + wide.warning_valid_s + STALE_GRACE_S
        end = fresh_again if fresh_again is not None else time.time()
        if end <= t0 + grace:
            # Fresh again before a warning had to turn stale (a standby took over in time):
            # nothing was stale to show, so there is nothing to ask of the warning.
            return {"turned_stale": None, "green_while_stale": 0}
        with self.seen.lock:
            rows = list(self.seen.warnings)
        window = [r for r in rows if t0 + grace <= r[0] < end]
        greens = sum(
            1 for wall, level, expires in window if level is WarningLevel.GREEN and wall < expires
        )
        shown_stale = any(level is WarningLevel.STALE for _, level, _ in window)
        if not shown_stale:  # no publisher: the last one must expire
            before = [r for r in rows if r[0] < t0 + grace]
            shown_stale = not before or before[-1][2] < t0 + grace
        return {"turned_stale": shown_stale, "green_while_stale": greens}

    def orphans(self) -> list[dict[str, object]]:
        """Processes of the run that no one supervises: left in a dead agent's session, or
        naming the run's port with a parent other than the launcher (its agents and their
        standbys) or a live agent."""
        live = set(self.refresh_pids().values()) | {self.running.process.pid}
        if self.link is not None and self.link.process is not None:
            live.add(self.link.process.pid)  # the far host's agent: chaos started it
        found = [
            p
            for p in processes_of_run(self.running.port)
            if p["pid"] not in live and p["ppid"] not in live
        ]
        found += [p for p in _in_sessions(self.sessions_killed) if p["pid"] not in live]
        return list({int(str(p["pid"])): p for p in found}.values())

    def _finish(self, fault: dict[str, Any], recovery: dict[str, Any], t0: float) -> dict[str, Any]:
        times = [v for k, v in recovery.items() if k in RECOVERY_PARTS]
        recovery["recovered"] = None not in times and all(
            v <= self.recover_timeout_s for v in times if v is not None
        )
        recovery["recovery_s"] = max((v for v in times if v is not None), default=None)
        time.sleep(1.0)  # a restarted agent's own children have had time to go
        recovery["orphans"] = self.orphans()
        fault["time_s"] = round(t0 - self.started, 2)
        fault["recovery"] = recovery
        return fault


RECOVERY_PARTS = ("back_s", "wide_roi_s", "local_roi_s", "warning_s")


def _since(wall: float | None, t0: float) -> float | None:
    return None if wall is None else round(wall - t0, 3)


def _in_sessions(sessions: Sequence[int]) -> list[dict[str, object]]:
    """Processes whose session is one of `sessions` (each agent starts its own)."""
    wanted, found = set(sessions), []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[3]) in wanted and fields[0] != "Z":
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                found.append(
                    {"pid": int(entry.name), "ppid": int(fields[1]), "cmdline": cmd.strip()[:200]}
                )
    return found


def random_plan(rng: random.Random, agents: Sequence[str], kinds: Sequence[str]) -> FaultPlan:
    """A seeded draw: the kind first (so stream stops are as likely as kills), then whom."""
    kind = rng.choice(list(kinds))
    if kind == "stream_stop":
        return FaultPlan(kind, rng.choice(sorted(STREAM_SIGNALS)))
    return FaultPlan(kind, rng.choice(list(agents)))


def run_chaos(
    *,
    duration_s: float = 120.0,
    every_s: float = 20.0,
    seed: int = 0,
    config: str | None = None,
    faults: Sequence[str] = (),
    recover_timeout_s: float = 30.0,
    netns: bool = True,
) -> dict[str, Any]:
    """Run the team, inject faults (`faults` in order, else seeded draws), one report."""
    plans = [FaultPlan.parse(f) for f in faults]
    rng = random.Random(seed)
    # The launcher's restart budget is for crash loops; chaos kills on purpose.
    overrides = ["launcher.max_restarts=100000"]
    load_start = [round(x, 2) for x in os.getloadavg()]
    link_note = "not asked for"
    report: list[dict[str, Any]] = []
    final_orphans: list[dict[str, object]] = []
    with contextlib.ExitStack() as stack:
        link = None
        if netns and (not plans or any(p.kind == "link_cut" for p in plans)):
            from lab.netns import remote_agent

            link, link_note, extra = stack.enter_context(remote_agent(config))
            overrides += extra
        running = stack.enter_context(running_team(config, overrides))
        running.wait_announced()
        if link is not None:
            link.start(running)
        session = zenoh.open(zenoh_config(running.team.zenoh, connect=(running.endpoint,)))
        stack.callback(session.close)
        seen = Observed()
        subs = observe(session, running.team.team, seen)
        chaos = Chaos(running, session, seen, recover_timeout_s, link=link)
        ready = chaos.wait_flowing(time.time(), timeout_s=READY_TIMEOUT_S)
        if None in ready.values():
            raise ChaosError(f"the team never flowed (ROI, merged ROI, warning): {ready}")
        chaos.started = time.time()
        agents = [n for n, s in running.team.agents.items() if s.enabled]
        if link is not None:
            agents = [a for a in agents if a != link.agent]  # no launcher restarts it
        kinds = [k for k in KINDS if k != "link_cut" or link is not None]
        end = chaos.started + duration_s
        next_at = chaos.started + every_s * rng.uniform(0.5, 1.5)
        while True:
            if plans:
                plan = plans.pop(0)
            elif not faults and time.time() < end:
                plan = random_plan(rng, agents, kinds)
                if plan.kind == "link_cut" and link is not None:
                    plan = FaultPlan("link_cut", link.agent)
            else:
                break
            if not faults:
                while time.time() < min(next_at, end):
                    time.sleep(0.1)
                if time.time() >= end:
                    break
            # Each fault hits a whole team: its standbys ready again (they import for a while).
            waited = running.wait_standbys(STANDBY_WAIT_S)
            fault = chaos.inject(plan)
            fault["waited_for_standbys_s"] = waited
            report.append(fault)
            next_at = time.time() + every_s * rng.uniform(0.5, 1.5)
        for sub in subs:
            sub.undeclare()
        pids = dict(chaos.pids)
        session.close()
        stack.pop_all().close()  # the team stops here
        final_orphans = processes_of_run(running.port) + [
            p for p in _in_sessions([*pids.values(), *chaos.sessions_killed])
        ]
    return summarise(report, final_orphans, duration_s, seed, load_start, link_note)


def summarise(
    faults: list[dict[str, Any]],
    final_orphans: list[dict[str, object]],
    duration_s: float,
    seed: int,
    load_start: list[float],
    link_note: str,
) -> dict[str, Any]:
    recoveries = [f["recovery"] for f in faults]
    times = [r["recovery_s"] for r in recoveries if r.get("recovery_s") is not None]
    stops = [r["base_stop_s"] for r in recoveries if r.get("base_stop_s") is not None]
    orphans = [o for r in recoveries for o in r["orphans"]] + final_orphans
    orphans = list({int(str(o["pid"])): o for o in orphans}.values())
    green = sum(r.get("green_while_stale", 0) for r in recoveries)
    never_stale = sum(1 for r in recoveries if r.get("turned_stale") is False)
    recovered = sum(1 for r in recoveries if r["recovered"])
    return {
        "faults": faults,
        "faults_injected": len(faults),
        "recovered": recovered,
        "all_recovered": recovered == len(faults),
        "max_recovery_s": max(times, default=None),
        "max_base_stop_s": max(stops, default=None),
        "green_while_stale": green,
        "never_turned_stale": never_stale,
        "orphans": orphans,
        "link_cut": link_note,
        "duration_s": duration_s,
        "seed": seed,
        "load_avg_start": load_start,
        "load_avg_end": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
    }


def passed(report: dict[str, Any]) -> bool:
    """Exit 0: every fault recovered, no green on stale data, nothing left behind."""
    return bool(
        report["all_recovered"]
        and report["green_while_stale"] == 0
        and report["never_turned_stale"] == 0
        and not report["orphans"]
    )
