"""`team teleop` on the command line: its flags and its entry point.

`add_arguments(parser)` declares the flags, `run(args)` runs the teleop and
returns the exit code; `main()` is the same as a program of its own
(`python -m agents.teleop`). Light to import (no Zenoh until `run`), so the
`team` CLI can declare the subcommand without paying for it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence

from agents.teleop.config import TeleopConfig
from team.config import ConfigError, check_endpoint, load_team_config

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
    from agents.teleop.loop import teleop

    return teleop(team, config, connect, fd=fd, out=sys.stdout)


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
