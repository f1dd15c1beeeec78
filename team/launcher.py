"""`team up`: one OS process per agent, supervised, with a live status.

The launcher listens on the team's endpoint (agents and outside tools connect
to it), starts each enabled agent as `python -m team.cli run NAME --child`,
waits until every agent announces itself, restarts agents by their policy
with backoff, and on Ctrl-C / SIGTERM / --duration stops them all: SIGINT
first, SIGKILL after the stop timeout. Children die with the launcher even if
it is killed (PR_SET_PDEATHSIG), so no orphan is left behind. Every line an
agent prints reaches the terminal prefixed with its name and is kept in
runs/<time>/logs/<agent>.log.

With `launcher.standby`, each agent has a second process started once the team
is up, which has imported the agent's code and waits (`team run --standby`):
when the agent dies, the standby takes over at once instead of a cold start
(seconds of torch imports on a busy machine), and a new standby follows.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import datetime
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from team import access, codec, keys
from team.agent import EXIT_CONFIG_ERROR
from team.bus import Bus
from team.config import AgentSpec, ConfigError, TeamConfig, start_problems
from team.messages import AgentStatus, DangerWarning, RoiProposal, WarningLevel
from team.security import secure_endpoint, session_security

TAIL_LINES = 20
# A standby starts this long after the team is up or after the last took over (s): its
# imports then do not compete with the agent that is starting.
STANDBY_DELAY_S = 5.0
_PR_SET_PDEATHSIG = 1

LEVEL_COLOURS = {
    WarningLevel.GREEN: "\033[32m",
    WarningLevel.YELLOW: "\033[33m",
    WarningLevel.RED: "\033[31m",
    WarningLevel.STALE: "\033[35m",
}
RESET = "\033[0m"


def _die_with_parent() -> None:
    """Run in the child before exec: SIGTERM it when the launcher dies."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class Child:
    spec: AgentSpec
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    failures_in_row: int = 0
    next_start: float = 0.0
    finished: bool = False  # exited and will not be restarted
    failed_for_good: bool = False
    last_exit: int | None = None
    # Why it refused to start, when a restart cannot fix it (exit EXIT_CONFIG_ERROR).
    refusal: str = ""
    tail: collections.deque[str] = field(
        default_factory=lambda: collections.deque(maxlen=TAIL_LINES)
    )
    reader: threading.Thread | None = None
    started_at: float = 0.0  # monotonic, of the running process
    standby: subprocess.Popen[bytes] | None = None
    standby_reader: threading.Thread | None = None
    next_standby: float = 0.0  # monotonic: when to start a new standby


def new_run_dir(team: TeamConfig) -> Path:
    """runs/<time>/ for one `team up`: its logs and, by default, its recording."""
    return Path(team.launcher.runs_dir) / datetime.datetime.now().strftime("%Y%m%d-%H%M%S")


class Launcher:
    def __init__(
        self,
        team: TeamConfig,
        *,
        config_path: str | None,
        overrides: Sequence[str] = (),
        duration_s: float | None = None,
        out: IO[str] | None = None,
        status_extra: Callable[[], str] | None = None,
        run_dir: Path | None = None,
    ) -> None:
        self.team = team
        self.config_path = config_path
        self.overrides = list(overrides)
        self.duration_s = duration_s
        self.out = out or sys.stdout
        self.colour = self.out.isatty()
        self.stop_requested = threading.Event()
        self._print_lock = threading.Lock()
        self.run_dir = run_dir or new_run_dir(team)
        self.log_dir = self.run_dir / "logs"
        self.children: dict[str, Child] = {}
        self.latest_warning: DangerWarning | None = None
        self.latest_roi: RoiProposal | None = None
        self.status_extra = status_extra

    # --- output -------------------------------------------------------------

    def say(self, text: str) -> None:
        with self._print_lock:
            print(text, file=self.out, flush=True)

    def _pump(self, child: Child, stream: IO[bytes]) -> None:
        name = child.spec.name
        with child.log_path.open("ab") as log_file:
            for raw in iter(stream.readline, b""):
                log_file.write(raw)
                log_file.flush()
                line = raw.decode(errors="replace").rstrip("\n")
                child.tail.append(line)
                self.say(f"{name:>18} | {line}")

    # --- children ---------------------------------------------------------------

    def _command(self, spec: AgentSpec) -> list[str]:
        cmd = [sys.executable, "-m", "team.cli", "run", spec.name, "--child"]
        if self.config_path:
            cmd += ["--config", self.config_path]
        for item in self.overrides:
            cmd += ["--set", item]
        if spec.kind == "worker_sim":  # the first episode waits for the team's monitors
            cmd += ["--set", f"agents.{spec.name}.settings.hold_until_monitors=true"]
        return cmd

    def _spawn(self, child: Child, *, standby: bool) -> tuple[Any, threading.Thread]:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        process = subprocess.Popen(
            self._command(child.spec) + (["--standby"] if standby else []),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.PIPE if standby else subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=_die_with_parent,
            env=env,
        )
        assert process.stdout is not None
        reader = threading.Thread(target=self._pump, args=(child, process.stdout), daemon=True)
        reader.start()
        return process, reader

    def _start(self, child: Child) -> None:
        child.started_at = time.monotonic()
        standby = child.standby
        if standby is not None and standby.poll() is None and self._wake(standby):
            child.process, child.reader = standby, child.standby_reader
            child.standby = child.standby_reader = None
            child.next_standby = child.started_at + STANDBY_DELAY_S
            self.say(f"[team] {child.spec.name}: its standby takes over, pid {standby.pid}")
            return
        child.process, child.reader = self._spawn(child, standby=False)
        self.say(f"[team] started {child.spec.name} ({child.spec.kind}), pid {child.process.pid}")

    @staticmethod
    def _wake(standby: subprocess.Popen[bytes]) -> bool:
        try:
            assert standby.stdin is not None
            standby.stdin.write(b"go\n")
            standby.stdin.flush()
            return True
        except (BrokenPipeError, OSError):
            return False

    def _keep_standby(self, child: Child, now: float) -> None:
        """A standby for each running agent (once the team is up), replaced when used."""
        if not self.team.launcher.standby or child.finished or now < child.next_standby:
            return
        if child.standby is not None and child.standby.poll() is None:
            return
        child.standby, child.standby_reader = self._spawn(child, standby=True)

    def _supervise(self, child: Child, now: float) -> None:
        """Restart or retire a child that exited, by its restart policy."""
        proc = child.process
        if child.finished or proc is None:
            if not child.finished and now >= child.next_start and not self.stop_requested.is_set():
                self._start(child)
            return
        code = proc.poll()
        if code is None:
            return
        if child.reader is not None:
            child.reader.join(timeout=1.0)
        child.process = None
        child.last_exit = code
        policy = child.spec.restart
        failed = code != 0
        self.say(f"[team] {child.spec.name} exited with code {code}")
        if failed:
            self.say(f"[team] last lines of {child.spec.name}:")
            for line in child.tail:
                self.say(f"[team]   {line}")
        restart = policy == "always" or (policy == "on-failure" and failed)
        if code == EXIT_CONFIG_ERROR:  # a configuration fault: a restart would refuse again
            child.refusal = _refusal(child.tail)
            restart = False
        if not restart:
            self._drop_standby(child)
            child.finished = True
            child.failed_for_good = failed
            return
        if now - child.started_at >= self.team.launcher.healthy_after_s:
            child.failures_in_row = 0  # it ran well: this is a new fault, not a loop
            child.restarts = 0
        child.failures_in_row = child.failures_in_row + 1 if failed else 0
        if child.restarts >= self.team.launcher.max_restarts:
            self.say(f"[team] {child.spec.name} failed for good after {child.restarts} restarts")
            self._drop_standby(child)
            child.finished = True
            child.failed_for_good = True
            return
        backoff = min(
            self.team.launcher.backoff_s * 2 ** max(child.failures_in_row - 1, 0),
            self.team.launcher.backoff_max_s,
        )
        child.restarts += 1
        child.next_start = now + backoff
        self.say(f"[team] restarting {child.spec.name} in {backoff:.1f} s ({policy})")

    @staticmethod
    def _drop_standby(child: Child) -> None:
        standby, child.standby = child.standby, None
        if standby is not None and standby.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(standby.pid, signal.SIGKILL)  # it holds nothing yet
            standby.wait()

    def _stop_all(self) -> None:
        for child in self.children.values():
            self._drop_standby(child)
        running = [c for c in self.children.values() if c.process is not None]
        for child in running:
            assert child.process is not None
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.process.pid, signal.SIGINT)
        deadline = time.monotonic() + self.team.launcher.stop_timeout_s
        for child in running:
            assert child.process is not None
            try:
                child.process.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                self.say(f"[team] {child.spec.name} did not stop in time: SIGKILL")
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.process.pid, signal.SIGKILL)
                child.process.wait()
            child.last_exit = child.process.returncode
            if child.reader is not None:
                child.reader.join(timeout=1.0)
            child.process = None

    # --- status -------------------------------------------------------------------

    def statuses(self, bus: Bus) -> dict[str, AgentStatus]:
        found: dict[str, AgentStatus] = {}
        selector = f"{keys.prefix(self.team.team)}/agents/*/status"
        for _key, payload in bus.get(selector, timeout_s=0.5):
            with contextlib.suppress(codec.DecodeError):
                status = codec.decode_as(AgentStatus, payload)
                found[status.name] = status
        return found

    def _status_line(self, statuses: dict[str, AgentStatus]) -> str:
        parts = []
        for name, child in self.children.items():
            status = statuses.get(name)
            if status is not None:
                out_rate = sum(v for k, v in status.rates_hz.items() if k.startswith("out:"))
                parts.append(f"{name}[{status.pid}] {status.state} {out_rate:.0f}/s")
            elif child.finished:
                parts.append(f"{name} exited({child.last_exit})")
            else:
                parts.append(f"{name} starting")
        line = "[status] " + " | ".join(parts)
        if self.latest_roi is not None:
            names = ", ".join(m.name for m in self.latest_roi.members) or "-"
            line += f" | ROI #{self.latest_roi.roi_seq} T={self.latest_roi.threshold:.2f}: {names}"
        if self.latest_warning is not None:
            level = self.latest_warning.level
            if time.time() > self.latest_warning.expires_wall:
                level = WarningLevel.STALE
            text = level.value.upper()
            if self.colour:
                text = f"{LEVEL_COLOURS[level]}{text}{RESET}"
            line += f" | warning {text}"
        if self.status_extra is not None:
            line += self.status_extra()
        return line

    # --- main -------------------------------------------------------------------

    def run(self) -> int:
        enabled = [s for s in self.team.agents.values() if s.enabled]
        if not enabled:
            self.say("[team] no enabled agents in the config: nothing to run")
            return 2
        problems = start_problems(self.team)
        if problems:  # refused before anything starts, in one paragraph
            self.say(f"[team] cannot start the team from {self.team.source}: {'; '.join(problems)}")
            return 2
        self.log_dir.mkdir(parents=True, exist_ok=True)
        previous = {
            sig: signal.signal(sig, lambda *_: self.stop_requested.set())
            for sig in (signal.SIGINT, signal.SIGTERM)
        }
        try:
            security = session_security(self.team, access.LAUNCHER)
        except ConfigError as exc:
            self.say(f"[team] {exc}")
            return 2
        try:
            # A router: it answers outside tools for every agent connected to it.
            bus = Bus(
                self.team.team,
                self.team.zenoh,
                listen=self.team.zenoh.listen,
                mode="router",
                security=security,
            )
        except Exception as exc:
            endpoints = ", ".join(self.team.zenoh.listen)
            self.say(f"[team] cannot listen on {endpoints}: {exc}")
            return 2
        try:
            return self._run(bus, enabled)
        finally:
            self._stop_all()
            bus.close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _run(self, bus: Bus, enabled: list[AgentSpec]) -> int:
        bus.subscribe(keys.WARNING, on_message=lambda w: setattr(self, "latest_warning", w))
        bus.subscribe(keys.WIDE_ROI, on_message=lambda r: setattr(self, "latest_roi", r))
        endpoints = ", ".join(self.team.zenoh.listen)
        if self.team.zenoh.security == "mtls":
            endpoints = ", ".join(secure_endpoint(e) for e in self.team.zenoh.listen)
            endpoints += " (mutual TLS, access rules of the key-space table)"
        self.say(
            f"[team] team '{self.team.team}' from {self.team.source}, listening on {endpoints}; "
            f"logs in {self.log_dir}"
        )
        for spec in enabled:
            child = Child(spec, self.log_dir / f"{spec.name}.log")
            self.children[spec.name] = child
            self._start(child)

        started = time.monotonic()
        end = None if self.duration_s is None else started + self.duration_s
        announced = False
        next_status = started
        while not self.stop_requested.is_set():
            now = time.monotonic()
            if end is not None and now >= end:
                self.say(f"[team] {self.duration_s:g} s elapsed: stopping")
                break
            for child in self.children.values():
                self._supervise(child, now)
                if announced:
                    self._keep_standby(child, now)
            if any(c.failed_for_good for c in self.children.values()):
                break
            if all(c.finished for c in self.children.values()):
                self.say("[team] every agent has finished")
                break
            if not announced:
                alive = self._alive(bus)
                missing = [n for n, c in self.children.items() if n not in alive and not c.finished]
                if not missing:
                    announced = True
                    self.say(f"[team] all {len(self.children)} agents announced themselves")
                    for i, child in enumerate(self.children.values(), start=1):
                        child.next_standby = now + i * STANDBY_DELAY_S  # one import at a time
                elif now - started > self.team.launcher.ready_timeout_s:
                    self.say(f"[team] not announced after the ready timeout: {', '.join(missing)}")
                    return self._finish(failed=missing)
            if now >= next_status:
                next_status = now + self.team.launcher.status_period_s
                self.say(self._status_line(self.statuses(bus)))
            self.stop_requested.wait(0.2)
        return self._finish()

    def _alive(self, bus: Bus) -> set[str]:
        prefix = keys.agent_token(self.team.team, "")
        return {k[len(prefix) :] for k in bus.alive(f"{prefix}*", timeout_s=0.5)}

    def _finish(self, failed: Sequence[str] = ()) -> int:
        self._stop_all()
        bad = list(failed) + [n for n, c in self.children.items() if c.failed_for_good]
        unclean = [
            n for n, c in self.children.items() if c.last_exit not in (0, None) and n not in bad
        ]
        refused = {n: c.refusal for n, c in self.children.items() if c.refusal}
        if bad:
            self.say(f"[team] failed: {', '.join(sorted(set(bad)))}")
            for name, reason in refused.items():  # the reason is what the user needs: last
                self.say(f"[team] {name} refused to start: {reason}")
            return 2 if refused else 1
        if unclean:
            codes = ", ".join(f"{n} ({self.children[n].last_exit})" for n in unclean)
            self.say(f"[team] stopped, but not cleanly: {codes}")
            return 1
        self.say("[team] all agents stopped cleanly")
        return 0


def _refusal(tail: Sequence[str]) -> str:
    """The reason in an agent's last "refused to start: ..." line (else its last line)."""
    marker = "refused to start: "
    for line in reversed(tail):
        if marker in line:
            return line.split(marker, 1)[1]
    return tail[-1] if tail else "no reason given"


def launch(team: TeamConfig, **kwargs: Any) -> int:
    return Launcher(team, **kwargs).run()
