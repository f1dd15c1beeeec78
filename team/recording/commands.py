"""`team record`, `team record info` and `team replay`: their arguments and what they run.

`team.cli` adds these parsers and dispatches here, so the CLI module itself only
grows by a few lines. Faults a person can fix (a file that exists, one that is not
a recording, a bad option) print one line and exit non-zero.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from team.config import AgentSpec, ConfigError, TeamConfig, endpoints_from_cli

RECORD_HELP = (
    "record the team's keys into FILE.mcap (all keys, or the KEYs given); "
    "`team record info FILE.mcap` tells what a recording holds"
)


def add_parsers(sub: Any, add_config_args: Any) -> None:
    """The `record` and `replay` subcommands on the CLI's subparsers."""
    record = sub.add_parser("record", help=RECORD_HELP, description=RECORD_HELP)
    record.add_argument("file", metavar="FILE.mcap", help="the recording to write (or `info`)")
    record.add_argument(
        "keys",
        nargs="*",
        metavar="KEY",
        help="keys under team/<team>/ to record (Zenoh key expressions, e.g. cam/wide/rgbd "
        "'wide/**'); default: every key",
    )
    add_config_args(record)
    record.add_argument("--connect", action="append", metavar="E", help="endpoint to connect to")
    record.add_argument("--listen", action="append", metavar="E", help="endpoint to listen on")
    record.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    record.add_argument(
        "--compress-frames",
        action="store_true",
        help="store frames as JPEG colour and 16-bit depth (smaller; a replay is then lossy)",
    )
    record.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    record.add_argument("--json", action="store_true", help="`record info`: one JSON object")

    replay = sub.add_parser("replay", help="put a recording's samples back on the live keys")
    replay.add_argument("file", metavar="FILE.mcap")
    add_config_args(replay)
    replay.add_argument("--rate", type=float, default=1.0, metavar="R", help="R times the pace")
    replay.add_argument(
        "--keys", nargs="+", default=[], metavar="K", help="replay only these keys (expressions)"
    )
    replay.add_argument("--loop", action="store_true", help="start again at the end")
    replay.add_argument(
        "--lockstep",
        metavar="KEY",
        help="after each frame, wait for the live agent's answer on KEY (wide/objects)",
    )
    replay.add_argument(
        "--lockstep-timeout", type=float, default=10.0, metavar="S", help="wait at most S s"
    )
    replay.add_argument(
        "--wait-for",
        nargs="+",
        default=[],
        metavar="AGENT",
        help="start once these agents have announced themselves (e.g. wide_view)",
    )
    replay.add_argument("--connect", action="append", metavar="E", help="endpoint to connect to")
    replay.add_argument(
        "--listen",
        action="append",
        metavar="E",
        help="listen here instead (for lone agents: `team run wide_view` connects to it)",
    )


def dispatch(args: argparse.Namespace, team: TeamConfig) -> int:
    if args.command == "record" and args.file == "info":
        if len(args.keys) != 1:
            print(
                "team record info: name one recording, e.g. team record info run.mcap",
                file=sys.stderr,
            )
            return 2
        return record_info(args.keys[0], as_json=args.json)
    if args.command == "record":
        return record(args, team)
    return replay(args, team)


def record(args: argparse.Namespace, team: TeamConfig) -> int:
    from team.agent import run_agent
    from team.recording.recorder import RECORDER_KIND, RecorderConfig

    path = Path(args.file).expanduser()
    if path.exists():
        if not args.force:
            print(f"team record: {path} exists (choose another name, or --force)", file=sys.stderr)
            return 2
        path.unlink()
    try:
        settings = RecorderConfig(
            path=str(path), keys=tuple(args.keys), compress_frames=args.compress_frames
        )
    except ValueError as exc:
        raise ConfigError(f"team record: {exc}") from None
    connect = endpoints_from_cli(args.connect)
    listen = endpoints_from_cli(args.listen)
    if listen is not None and connect is None:
        connect = ()
    spec = AgentSpec("recorder", RECORDER_KIND, settings=settings)
    return run_agent(spec, team, listen=listen, connect=connect, duration_s=args.duration)


def record_info(file: str, *, as_json: bool) -> int:
    from team.recording.info import recording_info
    from team.recording.mcap_file import RecordingError, open_recording

    try:
        info = recording_info(open_recording(file))
    except RecordingError as exc:
        print(f"team record info: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(info.as_dict()) if as_json else info.text())
    return 0


def replay(args: argparse.Namespace, team: TeamConfig) -> int:
    from team.bus import Bus
    from team.recording.mcap_file import RecordingError, open_recording
    from team.recording.replay import Replayer, ReplayOptions

    def say(line: str) -> None:
        print(f"team replay: {line}", file=sys.stderr, flush=True)

    try:
        options = ReplayOptions(
            rate=args.rate,
            keys=tuple(args.keys),
            loop=args.loop,
            lockstep=args.lockstep,
            lockstep_timeout_s=args.lockstep_timeout,
            wait_for=tuple(args.wait_for),
        )
    except ValueError as exc:
        say(str(exc))
        return 2
    try:
        recording = open_recording(args.file)
    except RecordingError as exc:
        say(str(exc))
        return 1
    connect = endpoints_from_cli(args.connect)
    listen = endpoints_from_cli(args.listen)
    if listen is not None and connect is None:
        connect = ()
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        with Bus(
            team.team,
            team.zenoh,
            listen=team.zenoh.agent_listen if listen is None else listen,
            connect=team.zenoh.agent_connect if connect is None else connect,
        ) as bus:
            try:
                replayer = Replayer(recording, bus, options, say=say, stop=stop)
            except ValueError as exc:
                say(str(exc))
                return 2
            try:
                result = replayer.run()
            except RecordingError as exc:
                say(str(exc))
                return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(result.summary(), flush=True)
    return 0 if sum(result.published.values()) else 1


def bus_recording_overrides(path: str) -> list[str]:
    """`team up --record-bus FILE.mcap`: the recorder agent added to the team, or a ConfigError."""
    from team.recording.recorder import recorder_overrides

    if Path(path).expanduser().exists():
        raise ConfigError(f"--record-bus {path}: the file exists (choose another name)")
    return recorder_overrides(path)
