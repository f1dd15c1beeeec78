"""The team's Zenoh key space (DESIGN §2), in one place.

`P` is `team/<team>`. Every key an agent uses comes from here, so the key
space in the design and in the code cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass

from team import messages as m


@dataclass(frozen=True, slots=True)
class Topic:
    """A key relative to the team prefix and the message type it carries."""

    suffix: str
    type: type


SIM_CLOCK = Topic("sim/clock", m.SimClock)
SIM_TRUTH = Topic("sim/truth", m.SimTruth)
CAM_WIDE = Topic("cam/wide/rgbd", m.RgbdFrame)
CAM_LOCAL = Topic("cam/local/rgbd", m.RgbdFrame)
WORKER_CMD = Topic("worker/cmd", m.WorkerCommand)
WORKER_STATE = Topic("worker/state", m.WorkerState)
LOCAL_BASE_CMD = Topic("local/base/cmd", m.LocalBaseCommand)
LOCAL_ODOM = Topic("local/base/odom", m.LocalOdometry)
WIDE_OBJECTS = Topic("wide/objects", m.WideObjects)
WIDE_RELATIONS = Topic("wide/relations", m.Relations)
WIDE_ROI = Topic("wide/roi", m.RoiProposal)
LOCAL_ROI = Topic("local/roi", m.MergedRoi)
WIDE_SITUATION = Topic("wide/situation", m.SituationReport)
WIDE_TASK = Topic("wide/task", m.TaskEstimate)
WARNING = Topic("warning", m.DangerWarning)
LOCAL_VIEWPOINT = Topic("local/viewpoint", m.Viewpoint)
LOCAL_OVERRIDE = Topic("local/override", m.LocalOverride)
LOCAL_COVERAGE = Topic("local/coverage", m.Coverage)

ALL_TOPICS = (
    SIM_CLOCK,
    SIM_TRUTH,
    CAM_WIDE,
    CAM_LOCAL,
    WORKER_CMD,
    WORKER_STATE,
    LOCAL_BASE_CMD,
    LOCAL_ODOM,
    WIDE_OBJECTS,
    WIDE_RELATIONS,
    WIDE_ROI,
    LOCAL_ROI,
    WIDE_SITUATION,
    WIDE_TASK,
    WARNING,
    LOCAL_VIEWPOINT,
    LOCAL_OVERRIDE,
    LOCAL_COVERAGE,
)

#: The first local monitor's topics, which `for_monitor` renames for monitor m.
MONITOR_TOPICS = (
    CAM_LOCAL,
    LOCAL_BASE_CMD,
    LOCAL_ODOM,
    LOCAL_ROI,
    LOCAL_VIEWPOINT,
    LOCAL_OVERRIDE,
    LOCAL_COVERAGE,
)


def for_monitor(topic: Topic, monitor: str) -> Topic:
    """Local monitor m's own version of one of the first monitor's topics (DESIGN §2:
    `P/<m>/...` and `P/cam/<m>/rgbd`); the first monitor, `local`, keeps them as they are."""
    if topic not in MONITOR_TOPICS:
        raise ValueError(f"{topic.suffix} is not a local monitor's key")
    if topic.suffix.startswith("cam/local/"):
        return Topic(topic.suffix.replace("cam/local/", f"cam/{monitor}/", 1), topic.type)
    return Topic(f"{monitor}/{topic.suffix.partition('/')[2]}", topic.type)


def prefix(team: str) -> str:
    return f"team/{team}"


def key(team: str, topic: Topic) -> str:
    return f"{prefix(team)}/{topic.suffix}"


def agent_token(team: str, agent: str) -> str:
    return f"{prefix(team)}/agents/{agent}"


def agent_status(team: str, agent: str) -> str:
    return f"{prefix(team)}/agents/{agent}/status"


def topic_for_key(team: str, key_expr: str) -> Topic | None:
    """The topic whose key is `key_expr`, or None (agents' keys included elsewhere). A key
    of another local monitor (`P/local2/roi`) is that monitor's version of the topic."""
    for topic in ALL_TOPICS:
        if key(team, topic) == key_expr:
            return topic
    rest = key_expr.removeprefix(f"{prefix(team)}/")
    if rest == key_expr:
        return None
    parts = rest.split("/")
    monitor = parts[1] if parts[0] == "cam" and len(parts) == 3 else parts[0]
    for topic in MONITOR_TOPICS:
        if for_monitor(topic, monitor).suffix == rest:
            return for_monitor(topic, monitor)
    return None
