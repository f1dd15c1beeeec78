"""Typed configuration, read once at start-up (STYLE: configuration is typed).

`config/team.toml` (or `--config FILE`) is loaded into frozen dataclasses;
`--set dotted.key=value` overrides apply to the raw table first. Every fault —
an unknown key, a wrong type, a value out of range — raises `ConfigError`
naming the file, the key and what was expected. Nothing else in the project
reads TOML for the team or looks at environment variables for settings.
"""

from __future__ import annotations

import dataclasses
import importlib
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import (
    Any,
    Literal,
    Protocol,
    TypeVar,
    get_args,
    get_origin,
    get_type_hints,
    runtime_checkable,
)

__all__ = [
    "AgentSpec",
    "ConfigError",
    "LauncherConfig",
    "TeamConfig",
    "ZenohConfig",
    "StartCheck",
    "start_problems",
    "load_dataclass",
    "load_team_config",
    "parse_overrides",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = REPO_ROOT / "config" / "team.toml"

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration fault; the message is one paragraph for a person to act on.

    Also what an agent raises when it refuses to start for a reason a restart
    cannot fix (a scenario or a model file that is not there): the launcher then
    stops the team at once instead of restarting it.
    """


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    # What the launcher (the host that starts a team) listens on; agents connect here.
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    # Where agents connect; empty means "the launcher's listen endpoints".
    connect: tuple[str, ...] = ()
    # How an agent that connects to the team joins it. "client": through the launcher's
    # router, which then answers every tool that connects to the team's endpoint for the
    # whole team at once (a Zenoh router tells a new peer nothing of the peers behind it);
    # frames still pass by shared memory. "peer": directly meshed with the other agents,
    # which a tool only meets as gossip connects it to them. An agent given endpoints to
    # listen on, or none to connect to, is a peer either way.
    agent_mode: Literal["client", "peer"] = "client"
    # Where each agent listens, as a peer, so peers gossiped to it can connect directly.
    agent_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    # Off by default: a team on one machine must not join strangers on the LAN.
    multicast_scouting: bool = False
    # Frames between processes on one host go through shared memory (DESIGN §2).
    shared_memory: bool = True
    # Each process's shared-memory pool: 7 frames of 640x480 in flight. Larger pools
    # measured slower here (more pages to keep warm).
    shm_pool_mb: int = 16
    # Camera frames on one host with one copy (team.frame_ring): the pixels go once into a
    # ring in /dev/shm and the camera key carries where. Only for a team on one host (or
    # hosts sharing /dev/shm): a subscriber elsewhere cannot read the ring.
    frame_ring: bool = False
    # "mtls": every session on tls/ links, both ends show a certificate of the team's CA,
    # and access rules from the key-space table apply (DESIGN §10). Off for `make up`.
    security: Literal["off", "mtls"] = "off"
    # Where `team certs` writes the CA and the members' certificates (relative: to the
    # working directory), and where sessions look for them under mtls.
    certs_dir: str = "certs"

    def __post_init__(self) -> None:
        for endpoint in (*self.listen, *self.connect, *self.agent_listen):
            check_endpoint(endpoint)
            if self.security == "mtls" and endpoint.partition("/")[0] not in ("tcp", "tls"):
                raise ValueError(
                    f'endpoint {endpoint!r}: under security = "mtls" every link is TLS '
                    "over TCP: use tls/host:port (tcp/ is taken as tls/)"
                )
        if not 1 <= self.shm_pool_mb <= 4096:
            raise ValueError("shm_pool_mb must be within 1..4096")

    @property
    def agent_connect(self) -> tuple[str, ...]:
        return self.connect or tuple(e for e in self.listen if not e.endswith(":0"))


def endpoints_from_cli(values: Sequence[str] | None) -> tuple[str, ...] | None:
    """`--connect` / `--listen` values checked as endpoints; None when none were given."""
    if not values:
        return None
    for value in values:
        try:
            check_endpoint(value)
        except ValueError as exc:
            raise ConfigError(f"endpoint: {exc}") from None
    return tuple(values)


def check_endpoint(endpoint: str) -> None:
    """A Zenoh locator `proto/host:port` with a port in range; raises ValueError."""
    proto, sep, address = endpoint.partition("/")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws"):
        raise ValueError(f"endpoint {endpoint!r} must look like tcp/127.0.0.1:7447")
    if proto == "unixsock-stream":
        return
    host, colon, port = address.rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"endpoint {endpoint!r} needs host:port with a port in 0..65535")


@dataclass(frozen=True, slots=True)
class LauncherConfig:
    # Restarts of one agent before the launcher gives up on it and stops the team.
    max_restarts: int = 5
    # First restart delay; doubles on each failure up to backoff_max_s.
    backoff_s: float = 0.5
    backoff_max_s: float = 10.0
    # After SIGINT, how long an agent has to exit before SIGKILL.
    stop_timeout_s: float = 3.0
    # How long every agent has to announce itself after start.
    ready_timeout_s: float = 60.0
    # How often the live status refreshes.
    status_period_s: float = 1.0
    # Where runs/<time>/ (logs, recordings) go, relative to the working directory.
    runs_dir: str = "runs"
    # An agent that ran this long (s) before it died counts as healthy: its backoff and
    # restart count start again, so a team up for hours is not retired by rare faults.
    healthy_after_s: float = 30.0
    # Keep one process per agent started and imported ahead (`team run --standby`), to take
    # over at once when the agent dies; costs its memory, and CPU only while it imports.
    standby: bool = False

    def __post_init__(self) -> None:
        if self.max_restarts < 0:
            raise ValueError("max_restarts must be >= 0")
        for name in (
            "backoff_s",
            "backoff_max_s",
            "stop_timeout_s",
            "ready_timeout_s",
            "healthy_after_s",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")


@runtime_checkable
class StartCheck(Protocol):
    """Settings that can say, before any agent starts, that their agent could not.

    `check_start` looks at what lies outside the settings (a scenario file, model
    files) without importing what the agent itself loads (torch, pybullet), and
    raises ConfigError naming the fault.
    """

    def check_start(self, team: TeamConfig) -> None: ...


def start_problems(team: TeamConfig) -> list[str]:
    """Every fault the team's enabled agents would refuse to start for, one per agent."""
    problems: list[str] = []
    for spec in team.agents.values():
        if spec.enabled and isinstance(spec.settings, StartCheck):
            try:
                spec.settings.check_start(team)
            except ConfigError as exc:
                problems.append(f"{spec.name}: {exc}")
    return problems


RestartPolicy = Literal["never", "on-failure", "always"]


@dataclass(frozen=True, slots=True)
class AgentSpec:
    name: str
    # A kind from team.registry, or "package.module:Class" for agents outside agents/.
    kind: str
    enabled: bool = True
    restart: RestartPolicy = "on-failure"
    # The kind's own settings, validated into its config dataclass at load.
    settings: Any = None


@dataclass(frozen=True, slots=True)
class TeamConfig:
    team: str = "default"
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    agents: dict[str, AgentSpec] = field(default_factory=dict)
    # The scenario the simulator plays; `team up --scenario NAME` sets it.
    scenario: str = "transportation"
    source: str = "<defaults>"

    def __post_init__(self) -> None:
        if not self.team.replace("_", "").replace("-", "").isalnum():
            raise ValueError("team must be letters, digits, '-' or '_' (it is a key segment)")


# --- loading -------------------------------------------------------------------


def load_team_config(path: Path | str | None = None, overrides: Sequence[str] = ()) -> TeamConfig:
    """Read the team file, apply `key=value` overrides, validate everything."""
    source = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        raw = tomllib.loads(source.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    for dotted, value in parse_overrides(overrides, source=str(source)):
        _set_dotted(raw, dotted, value)
    return team_config_from_table(raw, str(source))


def team_config_from_table(raw: Mapping[str, Any], source: str) -> TeamConfig:
    raw = dict(raw)
    agents_raw = raw.pop("agents", {})
    if not isinstance(agents_raw, dict):
        raise ConfigError(f"{source}: key 'agents' must be a table of agents")
    base = load_dataclass(_TeamTable, raw, source=source, where="")
    agents: dict[str, AgentSpec] = {}
    for name, table in agents_raw.items():
        where = f"agents.{name}"
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: key '{where}' must be a table")
        table = dict(table)
        settings_raw = table.pop("settings", {})
        spec = load_dataclass(_AgentTable, table, source=source, where=where)
        from team.registry import config_class_for

        try:
            config_cls = config_class_for(spec.kind)
        except LookupError as exc:
            raise ConfigError(f"{source}: key '{where}.kind': {exc}") from None
        settings = load_dataclass(
            config_cls, settings_raw, source=source, where=f"{where}.settings"
        )
        agents[name] = AgentSpec(name, spec.kind, spec.enabled, spec.restart, settings)
    from team.monitors import check_monitor_names

    check_monitor_names(agents, source)  # each local monitor's name is its own key segment
    return TeamConfig(
        team=base.team,
        zenoh=base.zenoh,
        launcher=base.launcher,
        agents=agents,
        scenario=base.scenario,
        source=source,
    )


@dataclass(frozen=True, slots=True)
class _TeamTable:
    team: str = "default"
    scenario: str = "transportation"
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)

    def __post_init__(self) -> None:
        TeamConfig(team=self.team)


@dataclass(frozen=True, slots=True)
class _AgentTable:
    kind: str
    enabled: bool = True
    restart: RestartPolicy = "on-failure"


def parse_overrides(items: Sequence[str], *, source: str = "--set") -> list[tuple[str, Any]]:
    """`a.b.c=value` pairs; the value is read as TOML (so 3, true, "x", [1,2]) or else a string."""
    parsed: list[tuple[str, Any]] = []
    for item in items:
        dotted, eq, text = item.partition("=")
        if not eq or not dotted.strip():
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. zenoh.shared_memory=false")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        parsed.append((dotted.strip(), value))
    return parsed


def _set_dotted(table: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = table
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: '{part}' is a value, not a table")
        node = child
    node[parts[-1]] = value


def load_dataclass(cls: type[T], table: Any, *, source: str, where: str) -> T:
    """Build dataclass `cls` from a TOML table, checking keys and types on the way."""
    if table is None:
        table = {}
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: key '{where}' must be a table, got {_kind(table)}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(fields) - {"source"})
    if unknown:
        known = ", ".join(sorted(fields))
        raise ConfigError(
            f"{source}: unknown key '{_join(where, unknown[0])}' (known keys here: {known})"
        )
    kwargs: dict[str, Any] = {}
    for name, fdef in fields.items():
        if name not in table:
            if fdef.default is dataclasses.MISSING and fdef.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{source}: missing key '{_join(where, name)}'")
            continue
        kwargs[name] = _coerce(hints[name], table[name], source, _join(where, name))
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{source}: key '{where or cls.__name__}': {exc}") from None


def _coerce(tp: Any, value: Any, source: str, where: str) -> Any:  # noqa: C901
    origin = get_origin(tp)
    args = get_args(tp)
    bad = f"{source}: key '{where}'"
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        if value is None or (isinstance(value, str) and value == "" and type(None) in args):
            return None
        return _coerce(non_none[0], value, source, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{bad} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{bad} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{bad} must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{bad} must be a string, got {value!r}")
        return value
    if origin is Literal:
        if value not in args:
            allowed = ", ".join(repr(a) for a in args)
            raise ConfigError(f"{bad} must be one of {allowed}, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list):
            raise ConfigError(f"{bad} must be a list, got {value!r}")
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(f"{bad} must be a list of {len(args)} items, got {value!r}")
            return tuple(
                _coerce(a, v, source, f"{where}[{i}]")
                for i, (a, v) in enumerate(zip(args, value, strict=True))
            )
        items = [_coerce(args[0], v, source, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{bad} must be a table, got {value!r}")
        return {k: _coerce(args[1], v, source, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return load_dataclass(tp, value, source=source, where=where)
    raise TypeError(f"config field {where}: unsupported type {tp!r}")


def _join(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _kind(value: Any) -> str:
    return type(value).__name__


def import_object(path: str) -> Any:
    """Import `package.module:Name`."""
    module_name, colon, attr = path.partition(":")
    if not colon:
        raise LookupError(f"{path!r} is not of the form package.module:Name")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise LookupError(f"cannot import {module_name!r}: {exc}") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        raise LookupError(f"{module_name!r} has no {attr!r}") from None
