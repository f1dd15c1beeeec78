"""Agent kinds the launcher can start, by name.

Each kind names its config dataclass and its agent class separately, so the
launcher validates settings without importing torch or pybullet. A kind may
also be given as "package.module:Class" (the class carries a `Config`
attribute), which is how the test team's small agents are started.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from team.config import import_object


@dataclass(frozen=True, slots=True)
class AgentKind:
    config: str  # "module:ConfigClass"
    agent: str  # "module:AgentClass"


KINDS: dict[str, AgentKind] = {
    "worker_sim": AgentKind(
        "agents.worker_sim.config:WorkerSimConfig", "agents.worker_sim.agent:WorkerSim"
    ),
    "scripted_operator": AgentKind(
        "agents.worker_sim.config:ScriptedOperatorConfig",
        "agents.worker_sim.scripted_operator:ScriptedOperator",
    ),
    "wide_view": AgentKind(
        "agents.wide_view.config:WideViewConfig", "agents.wide_view.agent:WideView"
    ),
    "local_view": AgentKind(
        "agents.local_view.config:LocalViewConfig", "agents.local_view.agent:LocalView"
    ),
    "console": AgentKind("agents.console.config:ConsoleConfig", "agents.console.agent:Console"),
    "recorder": AgentKind(
        "team.recording.recorder:RecorderConfig", "team.recording.recorder:BusRecorder"
    ),
}


def config_class_for(kind: str) -> type[Any]:
    if kind in KINDS:
        cls: type[Any] = import_object(KINDS[kind].config)
        return cls
    if ":" in kind:
        agent_cls = import_object(kind)
        config_cls: type[Any] = agent_cls.Config
        return config_cls
    raise LookupError(f"unknown agent kind {kind!r} (known: {', '.join(sorted(KINDS))})")


def agent_class_for(kind: str) -> type[Any]:
    cls: type[Any] = import_object(KINDS[kind].agent if kind in KINDS else kind)
    return cls
