"""What `team up --viewer / --record FILE / --serve` mean for the console agent.

The launcher turns its flags into `--set` overrides of the console's settings
(so every child reads the same team file plus the same overrides), and the
console decides at start-up which rerun sinks it can really open. Nothing here
imports rerun or Zenoh.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from team.config import TeamConfig

CONSOLE_KIND = "console"
DEFAULT_CONSOLE_NAME = "console"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`team up`'s console flags: --viewer, --record FILE.rrd, --serve."""
    parser.add_argument(
        "--viewer",
        action="store_true",
        help="spawn the rerun viewer (needs a display; without one the console records)",
    )
    parser.add_argument("--record", metavar="FILE.rrd", help="write the run to FILE.rrd")
    parser.add_argument(
        "--serve", action="store_true", help="serve the web viewer on localhost (prints the URL)"
    )


def overrides_from_args(
    args: argparse.Namespace, team: TeamConfig, run_dir: str | Path | None
) -> list[str]:
    """`console_overrides` for the flags `add_arguments` declared."""
    return console_overrides(args.viewer, args.record, args.serve, team=team, run_dir=run_dir)


def console_names(team: TeamConfig) -> list[str]:
    """Names of the team's enabled console agents."""
    return [n for n, s in team.agents.items() if s.kind == CONSOLE_KIND and s.enabled]


def console_overrides(
    viewer: bool,
    record: str | None,
    serve: bool,
    *,
    team: TeamConfig | None = None,
    run_dir: str | Path | None = None,
) -> list[str]:
    """`--set KEY=VALUE` items that hand the launcher's flags and run directory to the console.

    With `team`, they target every enabled console agent in it; when it has none and a flag
    asks for one, a console named "console" is added (so `--viewer` works with any team
    file). Without `team`, they target an agent named "console" and always name its kind, so
    pass `team` unless the team file surely has that console. `run_dir` (the launcher's
    runs/<time>/) is where the console records when no flag says otherwise.
    """
    wanted = viewer or serve or record is not None
    settings: dict[str, object] = {}
    if viewer:
        settings["viewer"] = True
    if serve:
        settings["serve"] = True
    if record is not None:
        # The console may run with another working directory than the shell that typed it.
        settings["record_path"] = str(Path(record).expanduser().resolve())
    if run_dir is not None:
        settings["run_dir"] = str(Path(run_dir).resolve())

    add_console = False
    if team is not None:
        names = console_names(team)
        if not names:
            if not wanted:
                return []  # a team without a console stays without one
            names, add_console = [DEFAULT_CONSOLE_NAME], True
    else:
        names, add_console = [DEFAULT_CONSOLE_NAME], bool(settings)

    items: list[str] = []
    for name in names:
        if add_console:
            items.append(f"agents.{name}.kind={_toml(CONSOLE_KIND)}")
            items.append(f"agents.{name}.enabled=true")
        items += [f"agents.{name}.settings.{k}={_toml(v)}" for k, v in settings.items()]
    return items


def _toml(value: object) -> str:
    # JSON strings and booleans are valid TOML values (team.config parses --set values as TOML).
    return json.dumps(value)


def display_available(env: Mapping[str, str]) -> bool:
    """Whether a native viewer window can open: a Wayland or X11 display that answers.

    A DISPLAY that names no server (ssh without forwarding) would let the viewer start,
    bind its port and die a moment later, so the server itself is checked here.
    """
    wayland = env.get("WAYLAND_DISPLAY")
    if wayland:
        runtime = env.get("XDG_RUNTIME_DIR", "")
        if Path(wayland).is_absolute() or Path(runtime, wayland).exists():
            return True
    display = env.get("DISPLAY")
    return display is not None and display != "" and x_server_answers(display)


def x_server_answers(display: str, timeout_s: float = 0.5) -> bool:
    """Connect to the X server of `display` ("[host]:N[.S]"): its unix socket or TCP 6000+N."""
    import socket

    host, colon, rest = display.rpartition(":")
    number = rest.split(".", 1)[0]
    if not colon or not number.isdigit():
        return False
    try:
        if host in ("", "unix"):
            with socket.socket(socket.AF_UNIX) as sock:
                sock.settimeout(timeout_s)
                sock.connect(f"/tmp/.X11-unix/X{number}")
        else:
            with socket.create_connection((host, 6000 + int(number)), timeout=timeout_s):
                pass
    except OSError:
        return False
    return True


@dataclass(frozen=True, slots=True)
class SinkPlan:
    """Which rerun sinks the console opens, decided before touching rerun."""

    viewer: bool
    serve: bool
    record_path: Path | None
    notes: tuple[str, ...] = ()  # lines for the operator: fallbacks and why


def plan_sinks(
    *,
    viewer: bool,
    serve: bool,
    record_path: str,
    default_record_path: Path,
    display: bool,
) -> SinkPlan:
    """The sinks to open. Something always receives the run: the file is the fallback.

    A viewer without a display cannot open; the console says so and records instead.
    With no viewer and no server, it records to `default_record_path` unless a path is set.
    """
    notes: list[str] = []
    if viewer and not display:
        notes.append("no display answers (DISPLAY / WAYLAND_DISPLAY): cannot spawn a viewer")
        viewer = False
    path: Path | None = Path(record_path) if record_path else None
    if path is None and not viewer and not serve:
        path = default_record_path
    return SinkPlan(viewer=viewer, serve=serve, record_path=path, notes=tuple(notes))
