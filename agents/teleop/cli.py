"""`team teleop`: the keyboard loop, joined to the team's bus.

`add_arguments(parser)` declares the flags, `run(args)` runs the teleop and
returns the exit code; `main()` is the same as a program of its own
(`python -m agents.teleop`). One Bus, opened after start, closed on the way out.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import socket
import sys
import time
from collections.abc import Sequence
from typing import IO, Any

from agents.teleop import terminal
from agents.teleop.config import TeleopConfig
from agents.teleop.control import HELP, Teleop
from team import codec, keys
from team.agent import VERSION
from team.bus import Bus
from team.config import ConfigError, TeamConfig, check_endpoint, load_team_config
from team.launcher import LEVEL_COLOURS, RESET
from team.messages import AgentStatus, DangerWarning, WarningLevel, WorkerState

# The status line is redrawn at most this often (the command loop runs faster).
STATUS_PERIOD_S = 0.1
# A note (the answer to a key) stays on the status line this long.
NOTE_S = 3.0

# Flag -> TeleopConfig field, for the settings a flag may override.
_FLAGS = {
    "rate": "rate_hz",
    "hold": "hold_s",
    "speed": "linear_speed",
    "turn": "angular_speed",
    "lease": "lease_s",
    "name": "name",
}


def add_arguments(parser: argparse.ArgumentParser, *, config_args: bool = True) -> None:
    """The teleop's flags; `config_args=False` when the caller already added --config/--set."""
    if config_args:
        parser.add_argument("--config", metavar="FILE", help="team file (default config/team.toml)")
        parser.add_argument(
            "--set", metavar="KEY=VALUE", action="append", default=[],
            help="override a team config key (repeatable)",
        )  # fmt: skip
    parser.add_argument(
        "--connect", action="append", metavar="E",
        help="endpoint of the team (default: the team file's)",
    )  # fmt: skip
    parser.add_argument("--rate", type=float, metavar="HZ", help="commands per second (20)")
    parser.add_argument("--hold", type=float, metavar="S", help="how long a key press holds (0.55)")
    parser.add_argument("--speed", type=float, metavar="M/S", help="drive speed (0.3)")
    parser.add_argument("--turn", type=float, metavar="RAD/S", help="turn rate (0.8)")
    parser.add_argument("--lease", type=float, metavar="S", help="local override lease (1.0)")
    parser.add_argument("--name", help="operator name on the bus (teleop)")


def teleop_config(args: argparse.Namespace) -> TeleopConfig:
    given = {
        field: getattr(args, flag)
        for flag, field in _FLAGS.items()
        if getattr(args, flag, None) is not None
    }
    try:
        return dataclasses.replace(TeleopConfig(), **given)
    except ValueError as exc:
        raise ConfigError(f"team teleop: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Run the teleop in this terminal until q / Ctrl-C; the exit code."""
    team = load_team_config(args.config, args.set)
    config = teleop_config(args)
    connect = tuple(args.connect or ()) or team.zenoh.agent_connect
    for endpoint in connect:
        try:
            check_endpoint(endpoint)
        except ValueError as exc:
            raise ConfigError(f"endpoint: {exc}") from None
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        print("team teleop: needs a terminal on stdin (it reads keys one by one)", file=sys.stderr)
        return 2
    return teleop(team, config, connect, fd=fd, out=sys.stdout)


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
        bus = Bus(team.team, team.zenoh, connect=connect)
    except Exception as exc:
        print(f"team teleop: cannot open the bus to {', '.join(connect)}: {exc}", file=sys.stderr)
        return 2
    try:
        commands = bus.publisher(keys.WORKER_CMD)
        overrides = bus.publisher(keys.LOCAL_OVERRIDE)
        worker_states = bus.subscribe(keys.WORKER_STATE, mode="latest")
        warnings = bus.subscribe(keys.WARNING, mode="latest")
        latest: dict[str, DangerWarning] = {}

        def status() -> bytes:
            rates, counters = bus.stats.snapshot()
            return codec.encode(
                AgentStatus(
                    name=config.name, kind="teleop", host=socket.gethostname(), pid=os.getpid(),
                    version=VERSION, state="running", uptime_s=time.monotonic() - started,
                    rates_hz=rates, counters=counters, sections_ms={},
                    info={"paused": str(state.paused), "override": str(state.override)},
                )
            )  # fmt: skip

        bus.declare_token(keys.agent_token(team.team, config.name))
        bus.declare_queryable(keys.agent_status(team.team, config.name), status)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="team teleop", description="drive the working robot from the keyboard"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        print(f"team teleop: configuration error: {exc}", file=sys.stderr)
        return 2
