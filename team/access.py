"""Who may do what on the team's key space: DESIGN §2's table as data (§10).

One row per key says which roles put it, which receive it, which serve it as
a queryable and which may query it. `team.security` turns these rows and the
team file into Zenoh's `access_control` config; nothing else writes access
rules, so the key space in the design, the code and the rules cannot drift.

Roles, not names, appear in the rows: an agent's role comes from its kind
(`ROLE_OF_KIND`), the tools have fixed names (`teleop`, `cli`, `launcher`,
`evaluation`). A key with `<m>` exists once per local monitor m; the role
`MONITOR_SELF` in such a row means monitor m itself, `MONITORS` any monitor.
An agent kind from outside `agents/` (the tests' small agents) brings its own
rows: a `ROLE` name and `KEY_ACCESS` rows on its class.
"""

from __future__ import annotations

from dataclasses import dataclass

from team import keys

# Roles of the team (DESIGN §1) and of the tools that join its bus.
SIMULATOR = "simulator"
OPERATOR = "operator"  # the scripted operator and `team teleop`
WIDE_VIEW = "wide_view"
MONITORS = "monitors"  # every local monitor
MONITOR_SELF = "monitor:m"  # the local monitor m of a `<m>` key
CONSOLE = "console"
EVALUATION = "evaluation"
CLI = "cli"  # `team status`, `team echo`: read-only tools
# The `team up` process: the host agents connect to. Its session may relay
# between peers that have no direct link, and every session checks what each
# neighbour sends by that neighbour's role, so the launcher's own ingress is
# where a relayed sample was checked. It is trusted with the whole key space.
LAUNCHER = "launcher"

# The placeholder of a local monitor's name in a key (DESIGN §2).
MONITOR_PLACEHOLDER = "<m>"

ROLE_OF_KIND = {
    "worker_sim": SIMULATOR,
    "scripted_operator": OPERATOR,
    "wide_view": WIDE_VIEW,
    "local_view": MONITORS,
    "console": CONSOLE,
}

# The names of the tools' certificates (their common names) and their roles.
TOOL_ROLES = {
    "teleop": OPERATOR,
    "cli": CLI,
    "launcher": LAUNCHER,
    "evaluation": EVALUATION,
}


@dataclass(frozen=True, slots=True)
class KeyAccess:
    """One key (relative to `P`) and the roles allowed each use of it."""

    key: str
    put: tuple[str, ...] = ()
    receive: tuple[str, ...] = ()  # subscribe to it and be sent its samples
    serve: tuple[str, ...] = ()  # declare a queryable on it and reply
    query: tuple[str, ...] = ()


def _on_monitor(topic: keys.Topic) -> str:
    """The `<m>` form of a local monitor's key (`local/roi` -> `<m>/roi`)."""
    first, _, rest = topic.suffix.partition("/")
    if first == "local":
        return f"{MONITOR_PLACEHOLDER}/{rest}"
    if topic.suffix.startswith("cam/local/"):
        return topic.suffix.replace("cam/local/", f"cam/{MONITOR_PLACEHOLDER}/", 1)
    raise ValueError(f"{topic.suffix} is not a local monitor's key")


# DESIGN §2, key by key. The CLI tools read everything but the ground truth.
KEY_SPACE: tuple[KeyAccess, ...] = (
    KeyAccess(
        keys.SIM_CLOCK.suffix,
        put=(SIMULATOR,),
        receive=(OPERATOR, WIDE_VIEW, MONITORS, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(keys.SIM_TRUTH.suffix, put=(SIMULATOR,), receive=(CONSOLE, EVALUATION)),
    KeyAccess(
        keys.CAM_WIDE.suffix, put=(SIMULATOR,), receive=(WIDE_VIEW, CONSOLE, EVALUATION, CLI)
    ),
    KeyAccess(
        _on_monitor(keys.CAM_LOCAL),
        put=(SIMULATOR,),
        receive=(MONITOR_SELF, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(keys.WORKER_CMD.suffix, put=(OPERATOR,), receive=(SIMULATOR, CONSOLE, CLI)),
    KeyAccess(
        keys.WORKER_STATE.suffix,
        put=(SIMULATOR,),
        receive=(OPERATOR, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(
        _on_monitor(keys.LOCAL_BASE_CMD),
        put=(MONITOR_SELF, OPERATOR),
        receive=(SIMULATOR, CONSOLE, CLI),
    ),
    KeyAccess(
        _on_monitor(keys.LOCAL_ODOM),
        put=(SIMULATOR,),
        receive=(MONITORS, WIDE_VIEW, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(
        keys.WIDE_OBJECTS.suffix,
        put=(WIDE_VIEW,),
        # The simulator's lock-step mode waits for the wide view's answer to each frame.
        receive=(MONITORS, CONSOLE, SIMULATOR, EVALUATION, CLI),
    ),
    KeyAccess(keys.WIDE_RELATIONS.suffix, put=(WIDE_VIEW,), receive=(CONSOLE, EVALUATION, CLI)),
    KeyAccess(
        keys.WIDE_ROI.suffix,
        put=(WIDE_VIEW,),
        receive=(MONITORS, CONSOLE, LAUNCHER, EVALUATION, CLI),
        # A monitor that starts late asks for the latest proposal (DESIGN §7).
        serve=(WIDE_VIEW,),
        query=(MONITORS, CONSOLE, CLI),
    ),
    KeyAccess(
        _on_monitor(keys.LOCAL_ROI),
        put=(MONITOR_SELF,),
        receive=(WIDE_VIEW, MONITORS, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(keys.WIDE_SITUATION.suffix, put=(WIDE_VIEW,), receive=(CONSOLE, EVALUATION, CLI)),
    KeyAccess(
        keys.WARNING.suffix,
        put=(WIDE_VIEW,),
        receive=(OPERATOR, CONSOLE, LAUNCHER, EVALUATION, CLI),
    ),
    # DESIGN §7: what monitor m undertakes to show, and the working robot's task mode.
    KeyAccess(
        f"{MONITOR_PLACEHOLDER}/coverage",
        put=(MONITOR_SELF,),
        receive=(MONITORS, CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess("wide/task", put=(WIDE_VIEW,), receive=(MONITORS, CONSOLE, EVALUATION, CLI)),
    KeyAccess(
        _on_monitor(keys.LOCAL_VIEWPOINT),
        put=(MONITOR_SELF,),
        receive=(CONSOLE, EVALUATION, CLI),
    ),
    KeyAccess(
        _on_monitor(keys.LOCAL_OVERRIDE),
        put=(OPERATOR,),
        receive=(MONITOR_SELF, CONSOLE, CLI),
    ),
)

# Roles that receive every key except the ground truth: a subscription of theirs
# may be a wildcard (`team echo 'wide/**'`); what reaches them is still checked
# key by key on the way out of each sender.
WILDCARD_READERS = (CLI,)
