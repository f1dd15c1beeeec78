"""Entity paths of the console's recording; they follow the team's key space.

Each path is a key's suffix (team/<team>/ dropped) or lies under one, so what an
operator sees in rerun names the key it came from. The site map mirrors the
same keys under `map/`.
"""

from __future__ import annotations

from team import keys

# --- the wide view (cam/wide/rgbd, wide/objects, wide/roi, warning) ----------------
WIDE_IMAGE = keys.CAM_WIDE.suffix  # the camera image
WIDE_DEPTH = f"{WIDE_IMAGE}/depth"
WIDE_OBJECT_BOXES = f"{WIDE_IMAGE}/objects"  # from wide/objects
WIDE_ROBOT_BOX = f"{WIDE_IMAGE}/robot"  # the working robot's detection
WIDE_ROI_BOXES = f"{WIDE_IMAGE}/roi"  # ROI members, highlighted
WIDE_SIGNAL = f"{WIDE_IMAGE}/warning"  # the colour signal: a frame around the image

# --- relations and ROI --------------------------------------------------------
RELATIONS = keys.WIDE_RELATIONS.suffix
E_CHART = f"{RELATIONS}/E"  # bar chart of E per object with the threshold T
E_BARS = f"{E_CHART}/bars"
E_THRESHOLD = f"{E_CHART}/T"
E_GRID = f"{E_CHART}/grid"
T_SERIES = f"{RELATIONS}/T"  # T over time
E_SERIES = f"{RELATIONS}/objects"  # E of each object over time: .../<id>/E
ROI = keys.WIDE_ROI.suffix  # the proposal as a table
SITUATION = keys.WIDE_SITUATION.suffix
TASK = keys.WIDE_TASK.suffix  # the working robot's task mode and what it works on

# --- warning ----------------------------------------------------------------------
WARNING = keys.WARNING.suffix  # level, sentence, dangerous objects
WARNING_LOG = f"{WARNING}/log"  # one line per level change, coloured
THETA_DANGER = f"{WARNING}/theta_danger"

# --- the local view ---------------------------------------------------------------
LOCAL_IMAGE = keys.CAM_LOCAL.suffix
LOCAL_DEPTH = f"{LOCAL_IMAGE}/depth"
LOCAL_ROI_BOXES = f"{LOCAL_IMAGE}/roi"  # the merged ROI projected into the local camera
LOCAL_ROI = keys.LOCAL_ROI.suffix  # the merged ROI as a table
VIEWPOINT = keys.LOCAL_VIEWPOINT.suffix

# --- the working robot and the agents ---------------------------------------------------
WORKER = keys.WORKER_STATE.suffix
AGENTS = "agents"  # team/<team>/agents/<name>/status of every agent, as one table
CONSOLE_LOG = "console/log"  # the console's own notes (sinks, agents coming and going)

# --- the top-down site map ----------------------------------------------------------
MAP = "map"


def on_map(suffix: str) -> str:
    return f"{MAP}/{suffix}"


MAP_WIDE_CAMERA = on_map("cam/wide")
MAP_LOCAL_CAMERA = on_map("cam/local")
MAP_OBJECTS = on_map(keys.WIDE_OBJECTS.suffix)
MAP_WIDE_ROBOT = on_map(f"{keys.WIDE_OBJECTS.suffix}/robot")
MAP_ROI = on_map(keys.WIDE_ROI.suffix)
MAP_LOCAL_ROI = on_map(keys.LOCAL_ROI.suffix)
MAP_WORKER = on_map(keys.WORKER_STATE.suffix)
MAP_WORKER_HEADING = f"{MAP_WORKER}/heading"
MAP_LOCAL_ROBOT = on_map(keys.LOCAL_ODOM.suffix)
MAP_LOCAL_HEADING = f"{MAP_LOCAL_ROBOT}/heading"
MAP_LOCAL_TRAIL = f"{MAP_LOCAL_ROBOT}/trail"
MAP_VIEWPOINT = on_map(f"{keys.LOCAL_VIEWPOINT.suffix}/target")
MAP_CANDIDATES = on_map(f"{keys.LOCAL_VIEWPOINT.suffix}/candidates")
# Several local monitors: who covers what (every monitor's P/<m>/coverage), and as a table.
MAP_COVERAGE = on_map("coverage")
COVERAGE = "coverage"
# Ground truth is drawn apart and named so: it is what the simulator knows, not the team.
MAP_TRUTH = on_map(keys.SIM_TRUTH.suffix)
MAP_TRUTH_OBJECTS = f"{MAP_TRUTH}/objects"
MAP_TRUTH_ROBOT = f"{MAP_TRUTH}/robot"
MAP_TRUTH_REFERENCE_ROI = f"{MAP_TRUTH}/reference_roi"
