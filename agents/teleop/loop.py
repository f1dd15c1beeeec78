"""The teleop's loop: keys from the terminal, commands on the bus at a steady rate.

One Bus, opened after start and closed on the way out; a presence token and a
status queryable like every member of the team. On the way out (q, Ctrl-C,
SIGTERM, the terminal gone) the worker gets a last stop and the local robot is
given back.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
from typing import IO, Any

from agents.teleop import terminal
from agents.teleop.config import TeleopConfig
from agents.teleop.control import HELP, Teleop
from team import keys
from team.agent import VERSION, announce
from team.bus import Bus
from team.config import TeamConfig
from team.launcher import LEVEL_COLOURS, RESET
from team.messages import AgentStatus, DangerWarning, WarningLevel, WorkerState
from team.security import session_security

# The status line is redrawn at most this often (the command loop runs faster).
STATUS_PERIOD_S = 0.1
# A note (the answer to a key) stays on the status line this long.
NOTE_S = 3.0


def teleop(
    team: TeamConfig, config: TeleopConfig, connect: tuple[str, ...], *, fd: int, out: IO[str]
) -> int:
    state = Teleop(config)
    started = time.monotonic()

    def on_signal(_signum: int, _frame: Any) -> None:
        state.quit = True

    previous = {
        sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    }
    try:
        # A client: the launcher's router then shows it to every tool, as it does the agents.
        bus = Bus(
            team.team,
            team.zenoh,
            connect=connect,
            mode="client",
            security=session_security(team, config.name),
        )
    except Exception as exc:
        print(f"team teleop: cannot open the bus to {', '.join(connect)}: {exc}", file=sys.stderr)
        return 2
    try:
        commands = bus.publisher(keys.WORKER_CMD)
        overrides = bus.publisher(keys.LOCAL_OVERRIDE)
        worker_states = bus.subscribe(keys.WORKER_STATE, mode="latest")
        warnings = bus.subscribe(keys.WARNING, mode="latest")
        latest: dict[str, DangerWarning] = {}

        def status() -> AgentStatus:
            rates, counters = bus.stats.snapshot()
            return AgentStatus(
                name=config.name, kind="teleop", host=socket.gethostname(), pid=os.getpid(),
                version=VERSION, state="running", uptime_s=time.monotonic() - started,
                rates_hz=rates, counters=counters, sections_ms={},
                info={"paused": str(state.paused), "override": str(state.override)},
            )  # fmt: skip

        announce(bus, team.team, config.name, status)
        with terminal.cbreak(fd):
            _say(out, f"teleop ready: team {team.team} via {', '.join(connect)}")
            _say(out, HELP)
            _loop(state, fd, out, commands, overrides, worker_states, warnings, latest)
            command, release = state.final_commands(time.time())
            if command is not None:
                commands.put(command)
            if release is not None:
                overrides.put(release)
            _say(out, "teleop stopped: the worker is told to stop" + (
                ", the local robot is given back" if release is not None else ""))  # fmt: skip
    finally:
        bus.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _loop(
    state: Teleop,
    fd: int,
    out: IO[str],
    commands: Any,
    overrides: Any,
    worker_states: Any,
    warnings: Any,
    latest: dict[str, DangerWarning],
) -> None:
    decoder = terminal.KeyDecoder()
    period = 1.0 / state.config.rate_hz
    next_tick = time.monotonic()
    next_status = next_tick
    note, note_until = "", 0.0
    while not state.quit:
        keys_typed = terminal.read_keys(fd, decoder, next_tick - time.monotonic())
        if keys_typed is None:
            note = "the terminal is gone"
            state.quit = True
            break
        for key in keys_typed:
            said = state.press(key, time.monotonic())
            if said == HELP:
                _say(out, HELP)
            elif said:
                note, note_until = said, time.monotonic() + NOTE_S
        now = time.monotonic()
        if now < next_tick:
            continue
        next_tick += period
        if next_tick < now:  # late (a stalled terminal): no burst to catch up
            next_tick = now + period
        state_msg: WorkerState | None = worker_states.take()
        if state_msg is not None:
            state.on_worker_state(state_msg)
        warning: DangerWarning | None = warnings.take()
        if warning is not None:
            latest["warning"] = warning
        wall = time.time()
        command = state.worker_command(now, wall)
        if command is not None:
            commands.put(command)
        override = state.override_command(now, wall)
        if override is not None:
            overrides.put(override)
        if now >= next_status:
            next_status = now + STATUS_PERIOD_S
            level = _warning_level(latest.get("warning"), wall)
            line = state.status_line(now) + f" | warning {level.value.upper() if level else '-'}"
            if note and now < note_until:
                line += f" | {note}"
            out.write(f"\r{_fit(line, level, out)}\x1b[K")
            out.flush()


def _warning_level(warning: DangerWarning | None, wall: float) -> WarningLevel | None:
    if warning is None:
        return None
    return WarningLevel.STALE if wall > warning.expires_wall else warning.level


def _fit(line: str, level: WarningLevel | None, out: IO[str]) -> str:
    """The status line cut to the terminal's width (a wrapped line breaks the redraw),
    with the warning level in its colour."""
    try:
        width = os.get_terminal_size(out.fileno()).columns
    except (OSError, ValueError):
        width = 0
    if width <= 0:  # a pty nobody sized
        width = 160
    line = line[: max(width - 1, 20)]
    if level is not None and out.isatty():
        word = f"warning {level.value.upper()}"
        line = line.replace(word, f"warning {LEVEL_COLOURS[level]}{level.value.upper()}{RESET}")
    return line


def _say(out: IO[str], line: str) -> None:
    out.write(f"\r\x1b[K{line}\n")
    out.flush()
