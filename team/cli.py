"""The `team` command: up, run, status, echo, record, replay, certs, bench, train, tune, eval.

Argument parsing lives here and nowhere else; each subcommand calls an
importable function. Faults a person can fix (a bad config, an endpoint that
cannot be used, a missing model) print one paragraph and exit non-zero,
without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from team import codec, keys
from team.config import ConfigError, TeamConfig, endpoints_from_cli, load_team_config

log = logging.getLogger("team")


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="team file (default config/team.toml)")
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a config key, e.g. --set zenoh.shared_memory=false (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="team", description="gestalt-team: adaptive visual support by a robot team"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="run the whole team on this machine")
    _add_config_args(up)
    up.add_argument("--scenario", help="scenario to play (config/scenarios/NAME.toml)")
    up.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    from agents.console.options import add_arguments as add_console_arguments

    add_console_arguments(up)
    up.add_argument("--record-bus", metavar="FILE.mcap", help="record every key to FILE.mcap")

    run = sub.add_parser("run", help="run one agent alone (e.g. on another host)")
    run.add_argument("agent", help="agent name from the team file")
    _add_config_args(run)
    run.add_argument("--connect", action="append", metavar="E", help="endpoint to connect to")
    run.add_argument("--listen", action="append", metavar="E", help="endpoint to listen on")
    run.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    run.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    run.add_argument("--standby", action="store_true", help=argparse.SUPPRESS)

    status = sub.add_parser("status", help="the live agents and their status")
    _add_config_args(status)
    status.add_argument("--connect", action="append", metavar="E")
    status.add_argument("--json", action="store_true", help="one JSON object")

    echo = sub.add_parser("echo", help="print decoded samples on a key, one line each")
    echo.add_argument("key", help="key under team/<team>/ (e.g. warning, wide/roi) or full key")
    _add_config_args(echo)
    echo.add_argument("--connect", action="append", metavar="E")
    echo.add_argument("--count", type=int, help="exit after N samples")
    echo.add_argument("--timeout", type=float, help="exit after S seconds")
    echo.add_argument("--full", action="store_true", help="do not shorten long lines")

    teleop = sub.add_parser("teleop", help="drive the working robot from the keyboard")
    _add_config_args(teleop)
    from agents.teleop.cli import add_arguments as add_teleop_arguments

    add_teleop_arguments(teleop, config_args=False)

    from team.recording.commands import add_parsers as add_recording_parsers

    add_recording_parsers(sub, _add_config_args)

    sub.add_parser("prepare", help="prepare what runs need once per machine (WordNet for nltk)")

    certs = sub.add_parser(
        "certs", help="a team CA and one certificate per agent and tool, for zenoh.security=mtls"
    )
    certs.add_argument("dir", nargs="?", help="where to write them (default: zenoh.certs_dir)")
    _add_config_args(certs)
    certs.add_argument(
        "--new-ca", action="store_true", help="replace the CA (re-issues every certificate)"
    )

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    bus = bench_sub.add_parser("bus", help="typed bus against raw zenoh, between two processes")
    bus.add_argument("--json", action="store_true")
    bus.add_argument("--samples", type=int, default=300)
    bus.add_argument("--no-shm", action="store_true", help="measure without shared memory")
    bus.add_argument(
        "--security",
        choices=("off", "mtls"),
        default="off",
        help="mtls: the same cases again under mutual TLS and access rules, beside the plain",
    )
    bus.add_argument("--repeat", type=int, default=3, help="fresh process pairs per case")
    e2e = bench_sub.add_parser(
        "e2e", help="camera stamp -> warning received, whole team on this machine"
    )
    e2e.add_argument("--json", action="store_true")
    e2e.add_argument("--duration", type=float, default=30.0, metavar="S")
    e2e.add_argument("--warmup", type=float, default=20.0, metavar="S")
    e2e.add_argument("--config", metavar="FILE")
    wide = bench_sub.add_parser(
        "wide", help="wide-view perception per frame on one core, by object count"
    )
    wide.add_argument("--json", action="store_true")
    wide.add_argument("--width", type=int, default=640)
    wide.add_argument("--frames", type=int, default=20)
    wide.add_argument("--objects", type=int, nargs="+", default=[5, 20, 50])
    local = bench_sub.add_parser(
        "local", help="local view: a viewpoint choice and a motion step on scenario scenes"
    )
    local.add_argument("--json", action="store_true")
    local.add_argument("--repeat", type=int, default=20)
    sim = bench_sub.add_parser("sim", help="simulator render and control-tick times")
    sim.add_argument("--json", action="store_true")
    sim.add_argument("--repeat", type=int, default=30)
    whole = bench_sub.add_parser(
        "team", help="the whole team: CPU, memory, rates, dropped frames, latency, start-up"
    )
    whole.add_argument("--json", action="store_true")
    whole.add_argument("--duration", type=float, default=20.0, metavar="S")
    whole.add_argument("--warmup", type=float, default=5.0, metavar="S")
    _add_config_args(whole)
    chaos = sub.add_parser(
        "chaos", help="the team under kills, stopped streams and cut links: its recoveries"
    )
    chaos.add_argument("--duration", type=float, default=120.0, metavar="S")
    chaos.add_argument("--every", type=float, default=20.0, metavar="S", help="mean fault gap")
    chaos.add_argument("--seed", type=int, default=0)
    chaos.add_argument(
        "--fault", action="append", default=[], metavar="KIND:AGENT", help="these, in order"
    )
    chaos.add_argument("--no-netns", action="store_true", help="no second host, no link cut")
    chaos.add_argument("--json", action="store_true")
    _add_config_args(chaos)
    soak = sub.add_parser("soak", help="the team for S seconds: memory growth, CPU, rates")
    soak.add_argument("--duration", type=float, default=3600.0, metavar="S")
    soak.add_argument("--every", type=float, default=10.0, metavar="S", help="sample period")
    soak.add_argument("--json", action="store_true")
    _add_config_args(soak)
    for name, (help_text, choices) in _extension_commands().items():
        if not choices:
            continue
        cmd = sub.add_parser(name, help=help_text)
        cmd.add_argument("what", choices=choices)
        _add_config_args(cmd)
        cmd.add_argument("--json", action="store_true", help="print one JSON object")
        cmd.add_argument("--out", help="output directory (train) or model directory (eval)")
        cmd.add_argument("--seed", type=int, help="start this many episodes into the range")
        cmd.add_argument("--episodes", type=int, help="episodes per scenario")
        cmd.add_argument("--scenario")
        cmd.add_argument("--quick", action="store_true", help="a small run, for smoke tests")
        cmd.add_argument(
            "--roi",
            choices=("wide", "reference"),
            help="viewpoint: the local view's proposal (reference: the simulator's, by name)",
        )
        cmd.add_argument("--no-bound", action="store_true", help="viewpoint: skip the bound")
        cmd.add_argument(
            "--monitors",
            type=int,
            metavar="N",
            help="viewpoint: also 2..N local monitors sharing the ROI, on the same episodes",
        )
        cmd.add_argument(
            "--seconds", type=float, metavar="S", help="viewpoint: cut each episode at S sim s"
        )
        cmd.add_argument(
            "--monitors-only",
            action="store_true",
            help="viewpoint: with --monitors, only the monitors' figures (no baselines, no bound)",
        )
        cmd.add_argument("--report", metavar="FILE.md", help="all: write the README's table")
        if name == "tune":
            cmd.add_argument(
                "--grid",
                action="append",
                metavar="KEY=V1,V2",
                help="roi: score every combination of relation settings on one perception pass",
            )
            cmd.add_argument("--cache", metavar="DIR", help="roi --grid: keep perceived episodes")
            cmd.add_argument(
                "--write", action="store_true", help="classifier: write the chosen rule to its card"
            )
    return parser


def _extension_commands() -> dict[str, tuple[str, list[str]]]:
    from lab import entries

    return {
        "train": ("train a model from simulator renders", sorted(entries.TRAINERS)),
        "tune": ("an evaluation on the tune range, for parameter searches", sorted(entries.TUNERS)),
        "eval": ("evaluate on fresh simulator episodes", sorted(entries.EVALUATIONS)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    from team.bus import UnreachableError

    try:
        return _dispatch(args)
    except ConfigError as exc:
        print(f"team: configuration error: {exc}", file=sys.stderr)
        return 2
    except UnreachableError as exc:
        print(f"team {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _load(args: argparse.Namespace, extra: Sequence[str] = ()) -> TeamConfig:
    return load_team_config(args.config, [*args.set, *extra])


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "up":
        from agents.console.options import overrides_from_args
        from team.launcher import launch, new_run_dir

        extra = [f'scenario="{args.scenario}"'] if args.scenario else []
        team = _load(args, extra)
        run_dir = new_run_dir(team)
        extra += overrides_from_args(args, team, run_dir)
        if args.record_bus:
            from team.recording.commands import bus_recording_overrides

            extra += bus_recording_overrides(args.record_bus)
        team = _load(args, extra)  # again: --viewer may have added a console
        return launch(
            team,
            config_path=args.config,
            overrides=[*args.set, *extra],
            duration_s=args.duration,
            run_dir=run_dir,
        )
    if args.command == "run":
        from team.agent import run_agent

        team = _load(args)
        spec = team.agents.get(args.agent)
        if spec is None:
            known = ", ".join(team.agents) or "none"
            raise ConfigError(f"{team.source}: no agent named {args.agent!r} (agents: {known})")
        connect = endpoints_from_cli(args.connect)
        listen = endpoints_from_cli(args.listen)
        peer = team.zenoh.agent_mode == "peer"
        if connect is not None and listen is None and not args.child and peer:
            # Alone on another host: be reachable by the peers the team gossips about.
            listen = ("tcp/0.0.0.0:0",)
        if listen is not None and connect is None:
            connect = ()  # told where to listen only: others connect to it

        return run_agent(
            spec,
            team,
            listen=listen,
            connect=connect,
            duration_s=args.duration,
            standby=args.standby,
        )
    if args.command == "status":
        return cmd_status(_load(args), endpoints_from_cli(args.connect), as_json=args.json)
    if args.command == "echo":
        return cmd_echo(
            _load(args),
            args.key,
            endpoints_from_cli(args.connect),
            count=args.count,
            timeout_s=args.timeout,
            full=args.full,
        )
    if args.command in ("record", "replay"):
        from team.recording.commands import dispatch as recording_dispatch

        return recording_dispatch(args, _load(args))
    if args.command == "teleop":
        from agents.teleop.cli import run as run_teleop

        return run_teleop(args)
    if args.command == "prepare":
        return cmd_prepare()
    if args.command == "certs":
        return cmd_certs(_load(args), args.dir, new_ca=args.new_ca)
    if args.command in ("chaos", "soak"):
        from lab import entries

        try:
            report, code = entries.endurance(args.command, args)
        except entries.EntryError as exc:
            print(exc, file=sys.stderr)
            return 2
        print(json.dumps(report, indent=None if args.json else 2, default=float))
        return code
    if args.command in ("train", "tune", "eval", "bench"):
        from lab import entries

        what = args.bench if args.command == "bench" else args.what
        try:
            result = entries.run(args.command, what, args)
        except entries.EntryError as exc:
            print(exc, file=sys.stderr)
            return 2
        if result is not None:
            print(json.dumps(result, indent=None if args.json else 2, default=float))
        return 0
    raise AssertionError(args.command)


def cmd_prepare() -> int:
    from agents.relations import WordNetUnavailable, load_wordnet

    try:
        wordnet = load_wordnet()
    except WordNetUnavailable as exc:
        print(f"team prepare: {exc}", file=sys.stderr)
        return 1
    print(
        f"WordNet 3.0 ready for nltk ({wordnet.origin} at {wordnet.root}; "
        f"prepared in {wordnet.prepare_seconds:.2f} s, loaded in {wordnet.load_seconds:.1f} s)"
    )
    return 0


# How long a tool waits for the team's endpoint to let it in before it says so.
TOOL_CONNECT_TIMEOUT_S = 5.0


def cmd_certs(team: TeamConfig, directory: str | None, *, new_ca: bool) -> int:
    from pathlib import Path

    from team.security import make_certificates, member_names

    target = Path(directory or team.zenoh.certs_dir)
    report = make_certificates(target, member_names(team), team=team.team, new_ca=new_ca)
    ca = "a new team CA" if report.ca_created else "the team CA kept"
    print(f"{target}: {ca}; issued {', '.join(report.issued) or 'none'}", end="")
    print(f"; kept {', '.join(report.kept)}" if report.kept else "")
    print(
        "keys are owner-only; copy ca.pem and a member's NAME.pem and NAME.key to its host, "
        'then run with --set zenoh.security="mtls"'
    )
    return 0


def _client_bus(team: TeamConfig, connect: tuple[str, ...] | None) -> Any:
    """The tools' session (status, echo): the `cli` certificate under mtls."""
    from team.access import CLI
    from team.bus import Bus
    from team.security import session_security

    return Bus(
        team.team,
        team.zenoh,
        connect=connect or team.zenoh.agent_connect,
        security=session_security(team, CLI),
        connect_timeout_s=TOOL_CONNECT_TIMEOUT_S,
        mode="client",  # the team's router answers it for every agent at once
    )


def cmd_status(team: TeamConfig, connect: tuple[str, ...] | None, *, as_json: bool) -> int:
    from team.launcher import Launcher

    with _client_bus(team, connect) as bus:
        time.sleep(0.3)  # let the session meet its peers before asking
        launcher = Launcher(team, config_path=None)
        alive = launcher._alive(bus)
        statuses = launcher.statuses(bus)
    if as_json:
        rows = {n: dataclasses.asdict(s) for n, s in statuses.items()}
        print(json.dumps({"alive": sorted(alive), "status": rows}))
        return 0
    if not alive:
        print(f"no agents of team '{team.team}' are alive")
        return 1
    header = f"{'agent':<18} {'kind':<18} {'host':<14} {'pid':>7} {'state':<9} {'uptime':>8}  rates"
    print(header)
    for name in sorted(alive):
        s = statuses.get(name)
        if s is None:
            print(f"{name:<18} (no status reply)")
            continue
        rates = ", ".join(f"{k} {v:g}/s" for k, v in sorted(s.rates_hz.items()))
        print(
            f"{name:<18} {s.kind[:18]:<18} {s.host[:14]:<14} {s.pid:>7} {s.state:<9} "
            f"{s.uptime_s:>7.1f}s  {rates}"
        )
        drops = {k: v for k, v in s.counters.items() if k.startswith("dropped")}
        if drops or s.info:
            print(f"{'':<18} {drops or ''} {s.info or ''}")
    return 0


def summarize(value: Any, *, depth: int = 0) -> Any:
    """A printable view of a decoded message: arrays as dtype and shape."""
    if isinstance(value, np.ndarray):
        return f"<{value.dtype} {'x'.join(map(str, value.shape))}>"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: summarize(getattr(value, f.name), depth=depth + 1)
            for f in dataclasses.fields(value)
        }
    if isinstance(value, list | tuple):
        return [summarize(v, depth=depth + 1) for v in value]
    if isinstance(value, dict):
        return {k: summarize(v, depth=depth + 1) for k, v in value.items()}
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, bytes):
        return f"<{len(value)} bytes>"
    if hasattr(value, "value") and isinstance(getattr(value, "value", None), str):
        return value.value
    return value


def cmd_echo(
    team: TeamConfig,
    key: str,
    connect: tuple[str, ...] | None,
    *,
    count: int | None,
    timeout_s: float | None,
    full: bool,
) -> int:
    import threading

    key_expr = key if key.startswith("team/") else f"{keys.prefix(team.team)}/{key}"
    seen = 0
    done = threading.Event()
    lock = threading.Lock()

    def on_sample(sample: Any) -> None:
        nonlocal seen
        try:
            msg = codec.decode(sample.payload.to_bytes())
            text = json.dumps(
                {"key": str(sample.key_expr), type(msg).SCHEMA: summarize(msg)}, default=str
            )
        except codec.DecodeError as exc:
            text = json.dumps({"key": str(sample.key_expr), "malformed": str(exc)})
        if not full and len(text) > 400:
            text = text[:397] + "..."
        with lock:
            if done.is_set():
                return
            print(text, flush=True)
            seen += 1
            if count is not None and seen >= count:
                done.set()

    with _client_bus(team, connect) as bus:
        bus.subscribe_raw(key_expr, on_sample)
        with contextlib.suppress(KeyboardInterrupt):
            done.wait(timeout_s)
    return 0 if count is None or seen >= count else 1


if __name__ == "__main__":
    sys.exit(main())
