"""The operator's screen layout (a rerun blueprint), built once from the settings.

Left: the wide view (boxes, ROI, colour signal) over the E chart. Middle: the
local view (merged ROI) over the top-down site map. Right: the warning, the
tables (ROI, merged ROI, situation, viewpoint, working robot) and the agents.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from agents.console import paths
from agents.console.config import ConsoleConfig


def build_blueprint(config: ConsoleConfig, monitors: Sequence[str] = ("local",)) -> rrb.Blueprint:
    """The layout; with several local monitors (DESIGN §7) every one's view side by side
    over the map, and a table of who covers what."""
    cx, cy = config.map_centre
    site_map = rrb.Spatial3DView(
        origin=paths.MAP,
        name="site map (top down)",
        # Straight down on the site with world +x (into the site) pointing up the screen.
        eye_controls=rrb.EyeControls3D(
            position=[cx, cy, config.map_eye_height_m],
            look_target=[cx, cy, 0.0],
            eye_up=[1.0, 0.0, 0.0],
        ),
    )
    charts = rrb.Tabs(
        rrb.Spatial2DView(origin=paths.E_CHART, name="E per object, threshold T"),
        rrb.TimeSeriesView(
            origin=paths.RELATIONS,
            contents=[f"/{paths.T_SERIES}", f"/{paths.E_SERIES}/**"],
            name="E and T over time",
        ),
        rrb.TimeSeriesView(origin=paths.THETA_DANGER, name="θ danger over time"),
    )
    tables = rrb.Tabs(
        rrb.TextDocumentView(origin=paths.ROI, name="ROI"),
        rrb.TextDocumentView(origin=paths.LOCAL_ROI, name="merged ROI"),
        rrb.TextDocumentView(origin=paths.SITUATION, name="situation"),
        rrb.TextDocumentView(origin=paths.TASK, name="task mode"),
        rrb.TextDocumentView(origin=paths.VIEWPOINT, name="viewpoint"),
        rrb.TextDocumentView(origin=paths.WORKER, name="working robot"),
        *(
            [rrb.TextDocumentView(origin=paths.COVERAGE, name="coverage")]
            if len(monitors) > 1
            else []
        ),
    )
    views = [
        rrb.Spatial2DView(
            origin=paths.LOCAL_IMAGE if m == "local" else f"cam/{m}/rgbd",
            name="local view" if len(monitors) == 1 else f"{m} view",
        )
        for m in monitors
    ]
    local_views = views[0] if len(views) == 1 else rrb.Horizontal(*views)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin=paths.WIDE_IMAGE, name="wide view"),
                charts,
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                local_views,
                site_map,
                row_shares=[1, 1],
            ),
            rrb.Vertical(
                rrb.TextDocumentView(origin=paths.WARNING, contents="$origin", name="warning"),
                tables,
                rrb.TextDocumentView(origin=paths.AGENTS, contents="$origin", name="agents"),
                rrb.Tabs(
                    rrb.TextLogView(origin=paths.WARNING_LOG, name="warning log"),
                    rrb.TextLogView(origin=paths.CONSOLE_LOG, name="console log"),
                ),
                row_shares=[2, 3, 2, 1],
            ),
            column_shares=[5, 4, 3],
        ),
        # The operator needs the space; the time panel stays for scrubbing a recording.
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
