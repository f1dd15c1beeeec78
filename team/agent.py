"""The agent lifecycle every team member shares: setup -> step loop -> close.

An agent gets its config and its bus handed in (a test can hand a bus of its
own), declares what it publishes and subscribes in `setup`, does one
iteration of work in `step`, and releases what it holds in `close`. The
runner around it announces the agent (a liveliness token and a status
queryable), handles SIGINT/SIGTERM, survives exceptions in `step` (counted,
logged, rate-limited) and exits 0 after a clean stop — 143 (128 + SIGTERM) when
SIGTERM asked for it: the launcher stops its agents with SIGINT, so a SIGTERM came
from elsewhere (a stray `kill`, a host shutting down) and an `on-failure` restart
policy must bring the agent back.
"""

from __future__ import annotations

import collections
import contextlib
import faulthandler
import logging
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any, ClassVar, Generic, NoReturn, TypeVar

from team import codec, keys
from team.bus import Bus, BusLike, UnreachableError
from team.config import AgentSpec, ConfigError, TeamConfig
from team.messages import AgentStatus
from team.security import session_security

__all__ = ["Agent", "SectionTimer", "announce", "exit_promptly", "run_agent", "serve_agent"]

VERSION = "0.1.0"
C = TypeVar("C")

# A client that no router lets in tries again this often (s).
JOIN_RETRY_S = 0.5
# A clean stop must finish within this; past it the process exits hard (code 1).
STOP_DEADLINE_S = 2.0
# Exit codes the launcher tells apart: a refusal a restart can fix (a model still
# being written, an endpoint not up yet) and one it cannot (the configuration).
EXIT_REFUSED = 2
EXIT_CONFIG_ERROR = 3
# A clean stop that SIGTERM asked for (the shell's convention, 128 + the signal).
EXIT_TERMINATED = 128 + signal.SIGTERM
# Exceptions in step() in a row before the agent gives up (and the launcher restarts it).
MAX_CONSECUTIVE_STEP_FAILURES = 100


class SectionTimer:
    """Mean duration of named loop sections over the last ~second, for the status."""

    def __init__(self, window: int = 64) -> None:
        self._samples: dict[str, collections.deque[float]] = collections.defaultdict(
            lambda: collections.deque(maxlen=window)
        )
        self._lock = threading.Lock()

    @contextlib.contextmanager
    def section(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed_ms = (time.perf_counter() - start) * 1000.0
            with self._lock:
                self._samples[name].append(elapsed_ms)

    def record(self, name: str, elapsed_ms: float) -> None:
        """A section timed elsewhere (e.g. inside a pure pipeline)."""
        with self._lock:
            self._samples[name].append(elapsed_ms)

    def means_ms(self) -> dict[str, float]:
        with self._lock:
            return {k: round(sum(v) / len(v), 3) for k, v in self._samples.items() if v}


class Agent(Generic[C]):
    """Base class of every agent. Subclasses set `Config` and override the hooks."""

    Config: ClassVar[type[Any]]
    # Modules its setup imports lazily (torch, the models' code): a standby process imports
    # them ahead, so the launcher's restart after a crash does not wait for them.
    preload: ClassVar[tuple[str, ...]] = ()
    # Loop rate; 0 means "step whenever a message arrives" (or every idle_s).
    rate_hz: float = 0.0
    idle_s: float = 0.1

    def __init__(self, name: str, config: C, bus: BusLike, team: TeamConfig | None = None) -> None:
        self.name = name
        self.config = config
        self.bus = bus
        self.team = team or TeamConfig()
        self.log = logging.getLogger(name)
        self.sections = SectionTimer()
        self.state = "starting"
        self._closed = False

    def setup(self) -> None:
        """Declare publishers and subscribers, load models. Raise to refuse to start."""

    def step(self) -> None:
        """One iteration of the agent's work."""

    def teardown(self) -> None:
        """Release what setup took (the bus is closed by the runner)."""

    def info(self) -> dict[str, str]:
        """Agent-specific status lines (ROI, warning level, mode)."""
        return {}

    def close(self) -> None:
        """Teardown once; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.teardown()

    def __enter__(self) -> Agent[C]:
        self.setup()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def status_of(agent: Agent[Any], kind: str, started: float) -> AgentStatus:
    rates, counters = agent.bus.stats.snapshot()
    return AgentStatus(
        name=agent.name,
        kind=kind,
        host=socket.gethostname(),
        pid=os.getpid(),
        version=VERSION,
        state=agent.state,
        uptime_s=round(time.monotonic() - started, 3),
        rates_hz=rates,
        counters=counters,
        sections_ms=agent.sections.means_ms(),
        info=agent.info(),
    )


def announce(bus: BusLike, team: str, name: str, status: Callable[[], AgentStatus]) -> None:
    """Say who is here, as every member of the team does (DESIGN §2, presence).

    A liveliness token `P/agents/<name>` and a queryable `P/agents/<name>/status`
    answering `status()`; `team status`, the launcher and the console read them.
    """
    bus.declare_token(keys.agent_token(team, name))
    bus.declare_queryable(keys.agent_status(team, name), lambda: codec.encode(status()))


def run_agent(
    spec: AgentSpec,
    team: TeamConfig,
    *,
    listen: tuple[str, ...] | None = None,
    connect: tuple[str, ...] | None = None,
    duration_s: float | None = None,
    standby: bool = False,
) -> NoReturn:
    """Run one agent in this process until SIGINT/SIGTERM (or `duration_s`), then exit.

    The process ends here, with `os._exit`, once the agent and its bus are
    closed: what the interpreter's own teardown would still do (torch's and
    pybullet's finalizers, thread joins) costs seconds on a busy machine and
    could only turn a clean stop into a watchdog kill.
    """
    exit_promptly(
        serve_agent(
            spec, team, listen=listen, connect=connect, duration_s=duration_s, standby=standby
        )
    )


def exit_promptly(code: int) -> NoReturn:
    """Flush what was said, then end the process without the interpreter's teardown."""
    with contextlib.suppress(Exception):
        logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def serve_agent(
    spec: AgentSpec,
    team: TeamConfig,
    *,
    listen: tuple[str, ...] | None = None,
    connect: tuple[str, ...] | None = None,
    duration_s: float | None = None,
    standby: bool = False,
) -> int:
    """The agent's life in this process: setup, the loop, close; its exit code.

    As a `standby` it imports its code (and `preload`) first, says `standby ready` and
    waits for a line on stdin before it opens its session: the launcher keeps one ready
    to take over when the agent dies. End of stdin (the launcher gone) ends it with 0.

    A stop asked for before setup has finished ends the process at once with 0:
    the agent has announced nothing and holds nothing outside this process, and
    an import of torch or a model load cannot be interrupted any other way.
    """
    from team.registry import agent_class_for

    stop = threading.Event()
    starting = True
    terminated = False

    def on_signal(signum: int, _frame: Any) -> None:
        nonlocal terminated
        terminated = terminated or signum == signal.SIGTERM
        if starting:
            print(f"agent {spec.name} stopped before it was running", flush=True)
            exit_promptly(EXIT_TERMINATED if terminated else 0)
        if not stop.is_set():
            _arm_stop_watchdog()  # the deadline counts from the request
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    log = logging.getLogger(spec.name)
    started = time.monotonic()

    agent_cls = agent_class_for(spec.kind)
    if standby:
        if not _wait_as_standby(spec.name, agent_cls):
            return 0
        started = time.monotonic()
    connect = team.zenoh.agent_connect if connect is None else connect
    # Told where to listen, or with nowhere to connect, it stands alone: a peer.
    mode = "peer" if listen is not None or not connect else team.zenoh.agent_mode
    if mode == "peer" and listen is None:
        listen = team.zenoh.agent_listen
    security = session_security(team, spec.name)
    deadline = None if duration_s is None else started + duration_s
    said_unreachable = False
    while True:
        try:
            bus = Bus(
                team.team,
                team.zenoh,
                listen=listen or (),
                connect=connect,
                mode=mode,
                security=security,
            )
            break
        except Exception:
            # A client opens only once a router lets it in (a peer keeps trying inside
            # Zenoh): wait for the team, say so once, stop when told to or at the duration.
            if mode != "client":
                raise
            if not said_unreachable:
                log.warning("%s; still trying", UnreachableError(connect, security))
                said_unreachable = True
            if deadline is not None and time.monotonic() >= deadline:
                print(f"agent {spec.name} stopped before it joined a team", flush=True)
                return 0
            time.sleep(JOIN_RETRY_S)
    agent: Agent[Any] = agent_cls(spec.name, spec.settings, bus, team)
    try:
        agent.setup()
    except Exception as exc:
        code = refusal_exit_code(exc)
        log.error("refused to start: %s", exc)
        log.debug("%s", traceback.format_exc())
        agent.close()
        bus.close()
        return code

    announce(bus, team.team, spec.name, lambda: status_of(agent, spec.kind, started))
    agent.state = "running"
    starting = False
    print(
        f"agent {spec.name} ({spec.kind}) running: pid {os.getpid()}, "
        f"host {socket.gethostname()}, team {team.team}",
        flush=True,
    )

    failures = 0
    last_trace = 0.0
    deadline = None if duration_s is None else time.monotonic() + duration_s
    period = 1.0 / agent.rate_hz if agent.rate_hz > 0 else 0.0
    next_tick = time.monotonic()
    exit_code = 0
    while not stop.is_set():
        if deadline is not None and time.monotonic() >= deadline:
            break
        try:
            agent.step()
            failures = 0
            bus.stats.counters["loop_steps"] += 1  # the loop's rate, for `team bench team`
        except Exception as exc:
            failures += 1
            bus.stats.counters["step_errors"] += 1
            now = time.monotonic()
            if now - last_trace > 5.0:
                last_trace = now
                log.error("step failed (%s): %s\n%s", type(exc).__name__, exc, _short_trace())
            if failures >= MAX_CONSECUTIVE_STEP_FAILURES:
                log.error("giving up after %d failed steps in a row", failures)
                exit_code = 1
                break
        if period:
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_tick = time.monotonic()  # late: don't try to catch up in a burst
        else:
            bus.wake.wait(agent.idle_s)
            bus.wake.clear()

    agent.state = "stopping"
    if not stop.is_set():  # ended by duration or failures, not by a signal
        _arm_stop_watchdog()
    try:
        agent.close()
    finally:
        bus.close()
    print(f"agent {spec.name} stopped", flush=True)
    return exit_code or (EXIT_TERMINATED if terminated else 0)


def _wait_as_standby(name: str, agent_cls: type[Agent[Any]]) -> bool:
    """Import ahead, then wait for the launcher's word; False when it went away."""
    import importlib

    for module in agent_cls.preload:
        importlib.import_module(module)
    print(f"agent {name} standby ready", flush=True)
    if not sys.stdin.readline():
        return False
    print(f"agent {name} standby taking over", flush=True)
    return True


def refusal_exit_code(exc: BaseException) -> int:
    """EXIT_CONFIG_ERROR when a restart cannot fix the refusal (a ConfigError), else 2."""
    return EXIT_CONFIG_ERROR if isinstance(exc, ConfigError) else EXIT_REFUSED


def _short_trace() -> str:
    lines = traceback.format_exc().strip().splitlines()
    return "\n".join(lines[-8:])


def _arm_stop_watchdog() -> None:
    """If the stop hangs, leave anyway: the launcher's stop must stay bounded.

    faulthandler's timer is a C thread: it fires even when the main thread holds
    the GIL inside a native call (a wedged Zenoh or pybullet call), and it dumps
    every thread's stack first, so the log shows where the stop hung. Exit code 1.
    """
    faulthandler.dump_traceback_later(STOP_DEADLINE_S, exit=True, file=sys.stderr)
