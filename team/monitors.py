"""The team's local monitors, as the team file lists them (DESIGN §1, §2, §7).

Every agent of kind `local_view` is one local monitor, in the order of the team file. Its
name `m` is a key segment (`P/<m>/...`, `P/cam/<m>/rgbd`): the first is `local`, so a
one-monitor team keeps today's keys, and every other one goes by its agent name (as
team.security names their certificates). The first is the main monitor, the operator's
main view, unless another says `main = true` in its coverage settings. A name that would
clash with another key of the key space, or with another monitor, refuses the team file.

What it must never do: import an agent (the launcher and the CLI read it to start one).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["FIRST_MONITOR", "MonitorEntry", "check_monitor_names", "local_monitors", "main_monitor"]

#: The first monitor's name: a one-monitor team keeps P/local/... and P/cam/local/rgbd.
FIRST_MONITOR = "local"
#: The kind whose agents are local monitors.
MONITOR_KIND = "local_view"
#: First key segments that other members own (DESIGN §2): a monitor named so would clash.
RESERVED_SEGMENTS = frozenset({"sim", "cam", "worker", "wide", "warning", "agents"})


@dataclass(frozen=True, slots=True)
class MonitorEntry:
    """One local monitor: its agent in the team file and its key segment."""

    agent: str
    monitor: str
    enabled: bool
    main: bool


def _is_main(settings: Any) -> bool:
    coverage = getattr(settings, "coverage", None)
    return bool(getattr(coverage, "main", False))


def local_monitors(agents: Mapping[str, Any]) -> list[MonitorEntry]:
    """The team file's local monitors in order, enabled or not (their names stay put when
    one is switched off, as their certificates do). `agents`: name -> AgentSpec."""
    specs = [s for s in agents.values() if s.kind == MONITOR_KIND]
    flagged = [s.name for s in specs if _is_main(s.settings)]
    main = flagged[0] if flagged else (specs[0].name if specs else "")
    return [
        MonitorEntry(
            agent=s.name,
            monitor=FIRST_MONITOR if i == 0 else s.name,
            enabled=s.enabled,
            main=s.name == main,
        )
        for i, s in enumerate(specs)
    ]


def main_monitor(agents: Mapping[str, Any]) -> str:
    """The main monitor's name ("" in a team without local monitors)."""
    return next((e.monitor for e in local_monitors(agents) if e.main), "")


def check_monitor_names(agents: Mapping[str, Any], source: str) -> None:
    """Raise ConfigError when a monitor's name cannot be its own key segment."""
    from team.config import ConfigError

    seen: dict[str, str] = {}
    flagged = [s.name for s in agents.values() if s.kind == MONITOR_KIND and _is_main(s.settings)]
    if len(flagged) > 1:
        raise ConfigError(
            f"{source}: more than one local monitor says coverage.main = true "
            f"({', '.join(flagged)}): one main monitor at most"
        )
    for entry in local_monitors(agents):
        m = entry.monitor
        where = f"agents.{entry.agent}"
        if not m.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(
                f"{source}: key '{where}': the monitor name {m!r} must be letters, digits, "
                "'-' or '_' (it is a key segment)"
            )
        if m in RESERVED_SEGMENTS:
            reserved = ", ".join(sorted(RESERVED_SEGMENTS))
            raise ConfigError(
                f"{source}: key '{where}': a local monitor named {m!r} would clash with the "
                f"keys P/{m}/... of another member (reserved: {reserved})"
            )
        if m in seen:
            raise ConfigError(
                f"{source}: key '{where}': the monitor name {m!r} is taken by "
                f"agents.{seen[m]} (the first local monitor is always {FIRST_MONITOR!r})"
            )
        seen[m] = entry.agent
