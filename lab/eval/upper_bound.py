"""A true upper bound on what a base of the local view's speed and acceleration could see.

Every `period_s` of an episode the judge samples the instant: the `task` annotator's ROI,
the free floor, and a snapshot of the site (`Site.save_state`). The base may stand on any
cell of a floor grid over the local view's site (config.site) and face any of several
headings. Its motion is *relaxed*, never tightened, so that no path a real base could drive
is left out:

- between two samples dt apart it moves at most `max_speed * dt` plus the grid's rounding
  at both ends (a cell's diagonal), in any direction (omni base, turning at once);
- from rest at the start pose it is, at time t, no farther than a base accelerating at
  `max_acceleration` up to `max_speed` gets (plus the rounding);
- a cell is free when a base standing within half a diagonal of it could clear every
  object's and the working robot's footprint (real footprints, no safety distance).

Which cells see the whole ROI is found lazily: a cell that passes the necessary conditions
(every member's centre within the camera's depth range and all of them within one field
of view) counts as seeing it until it is rendered (`Site.render_from` on the restored
snapshot, the judge of lab.judge). The best path through the grid by dynamic programming
then renders only the samples it relies on, until it relies on none unrendered: the best
share over the grid's poses, with the motion relaxed — an upper bound for any base of that
speed and acceleration on those poses, however it is controlled and knowing the future.
If the render budget runs out first the unrendered cells keep counting as seen: the bound
stays a bound, only looser (`exact` false).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from lab.judge import VisibilityParams, roi_misses

if TYPE_CHECKING:
    from agents.local_view.config import LocalViewConfig
    from agents.worker_sim.site import Site
    from lab.episodes import Tick

#: Headings tried at a cell, relative to the bearing of the ROI's centroid (rad).
HEADING_OFFSETS = (0.0, -0.3, 0.3)
#: Slack on the necessary conditions: depth range (m) and field of view (rad).
RANGE_SLACK_M = 0.5
FOV_SLACK_RAD = 0.1


@dataclass(slots=True)
class BoundSample:
    time: float
    state: int  # Site.save_state
    members: tuple[int, ...]
    held: frozenset[int]
    fingers: tuple[int, ...]
    first_s: bool
    free: NDArray[np.bool_]  # (N,)
    candidate: NDArray[np.bool_]  # (N,) may see the whole ROI
    yaws: NDArray[np.float64]  # (N, H) headings to try
    known: dict[int, bool] = field(default_factory=dict)  # cell -> rendered verdict


def accelerating_reach(t: float, speed: float, acceleration: float) -> float:
    """How far a base starting at rest gets in t seconds at most (trapezoidal profile)."""
    if acceleration <= 0:
        return speed * t
    t_full = speed / acceleration
    if t <= t_full:
        return 0.5 * acceleration * t * t
    return speed * t - 0.5 * speed * t_full


def best_path(
    cells: NDArray[np.float64],
    start: tuple[float, float],
    times: list[float],
    values: list[NDArray[np.float64]],
    free: list[NDArray[np.bool_]],
    speed: float,
    acceleration: float,
    slack_m: float,
) -> tuple[float, list[int]]:
    """The most samples seen along any path through the cells (sum of `values` along it)
    and the path itself (a cell per sample), under the relaxed motion of the module doc."""
    if not times:
        return 0.0, []
    distance = np.linalg.norm(cells[:, None, :] - cells[None, :, :], axis=2)
    from_start = np.linalg.norm(cells - np.asarray(start), axis=1)
    best = np.full(len(cells), -np.inf)
    came: list[NDArray[np.int64]] = []
    previous_t = 0.0
    for k, t in enumerate(times):
        allowed = from_start <= accelerating_reach(t, speed, acceleration) + slack_m + 1e-6
        if free[k][allowed].any():
            allowed &= free[k]
        if k == 0:
            score = np.where(allowed, values[k], -np.inf)
            came.append(np.full(len(cells), -1, dtype=np.int64))
        else:
            step = speed * (t - previous_t) + 2 * slack_m + 1e-6
            options = np.where(distance <= step, best[None, :], -np.inf)  # (to, from)
            origin = np.argmax(options, axis=1)
            reached = options[np.arange(len(cells)), origin]
            score = np.where(allowed & np.isfinite(reached), reached + values[k], -np.inf)
            came.append(origin.astype(np.int64))
        best = score
        previous_t = t
    end = int(np.argmax(best))
    total = float(best[end])
    path = [end]
    for k in range(len(times) - 1, 0, -1):
        path.append(int(came[k][path[-1]]))
    path.reverse()
    return total, path


class UpperBoundJudge:
    """Observes an episode's ticks, then (`finish`, before the site closes) finds the bound."""

    def __init__(
        self,
        config: LocalViewConfig,
        *,
        period_s: float = 0.5,
        cell_m: float = 0.2,
        max_renders: int = 600,
        visibility: VisibilityParams | None = None,
    ) -> None:
        self.config = config
        self.period_s = period_s
        self.cell_m = cell_m
        self.max_renders = max_renders
        self.visibility = visibility or VisibilityParams()
        x0, y0, x1, y1 = config.viewpoint.site
        inset = config.safety.footprint_radius_m
        xs = np.arange(x0 + inset, x1 - inset + 1e-9, cell_m)
        ys = np.arange(y0 + inset, y1 - inset + 1e-9, cell_m)
        self.cells = np.array([(x, y) for x in xs for y in ys], dtype=np.float64)
        self.slack_m = cell_m * math.sqrt(2) / 2  # from any point to its nearest cell
        self.samples: list[BoundSample] = []
        self.start: tuple[float, float] | None = None
        self.next_sample = 0.0
        self.renders = 0
        self.exact = True
        self.seen: list[bool] = []

    def observe(self, tick: Tick) -> None:
        from lab.eval.viewpoint import judged_frame

        if self.start is None:
            self.start = (tick.odometry.pose[0], tick.odometry.pose[1])
        if tick.time + 1e-9 < self.next_sample:
            return
        frame = judged_frame(tick)
        if frame is None:
            return
        self.next_sample = tick.time + self.period_s
        site = tick.site
        camera = site.renderers["local"].model
        by_uid = {o.uid: o for o in site.objects}
        position = {o.id: o.position for o in frame.truth.objects}
        centres = np.array([position[by_uid[b].id][:2] for b in frame.members])
        free = self._free(site)
        offsets = centres[None, :, :] - self.cells[:, None, :]  # (N, M, 2)
        ranges = np.linalg.norm(offsets, axis=2)
        in_range = (ranges >= camera.min_range - RANGE_SLACK_M) & (
            ranges <= camera.max_range + RANGE_SLACK_M
        )
        bearings = np.arctan2(offsets[..., 1], offsets[..., 0])
        centroid = centres.mean(axis=0)
        towards = np.arctan2(centroid[1] - self.cells[:, 1], centroid[0] - self.cells[:, 0])
        spread = np.abs(np.angle(np.exp(1j * (bearings - towards[:, None])))).max(axis=1)
        fits = (
            2 * spread
            <= math.radians(camera.hfov_deg) + 2 * max(map(abs, HEADING_OFFSETS)) + FOV_SLACK_RAD
        )
        candidate = free & in_range.all(axis=1) & fits
        yaws = towards[:, None] + np.asarray(HEADING_OFFSETS)[None, :]
        self.samples.append(
            BoundSample(
                tick.time,
                site.save_state(),
                frame.members,
                frame.held,
                frame.fingers,
                frame.first_s,
                free,
                candidate,
                yaws,
            )
        )

    def _free(self, site: Site) -> NDArray[np.bool_]:
        """Cells a base could stand within half a diagonal of without touching anything."""
        from agents.worker_sim.geometry import footprint
        from lab.judge import points_polygon_distance, robot_polygon

        polygons = [robot_polygon(site.worker.pose, site.grasp_point())]
        for obj in site.objects:
            T = site.object_pose(obj)
            yaw = math.atan2(T[1, 0], T[0, 0])
            centre = (float(T[0, 3]), float(T[1, 3]))
            polygons.append(footprint(centre, yaw, obj.size[0], obj.size[1]))
        radius = self.config.safety.footprint_radius_m
        gaps = np.min([points_polygon_distance(self.cells, poly) for poly in polygons], axis=0)
        return gaps - radius >= -self.slack_m

    def _render(self, site: Site, sample: BoundSample, cell: int) -> bool:
        site.restore_state(sample.state)
        x, y = (float(v) for v in self.cells[cell])
        for yaw in sample.yaws[cell]:
            self.renders += 1
            image = site.render_from((x, y, float(yaw)))
            misses = roi_misses(
                image.seg, image.depth, sample.members, sample.held, sample.fingers, self.visibility
            )
            if not misses:
                return True
        return False

    def finish(self, site: Site) -> None:
        """The lazy search of the module doc, on the snapshots taken while observing."""
        if not self.samples or self.start is None:
            return
        speed, acceleration = self.config.motion.max_speed, self.config.motion.max_acceleration
        times = [s.time for s in self.samples]
        free = [s.free for s in self.samples]
        while True:
            values = []
            for s in self.samples:
                v = s.candidate.astype(np.float64)
                for cell, verdict in s.known.items():
                    v[cell] = float(verdict)
                values.append(v)
            _, path = best_path(
                self.cells, self.start, times, values, free, speed, acceleration, self.slack_m
            )
            unknown = [
                (s, cell)
                for s, cell in zip(self.samples, path, strict=True)
                if s.candidate[cell] and cell not in s.known
            ]
            if not unknown:
                break
            if self.renders >= self.max_renders:
                self.exact = False
                break
            for s, cell in unknown:
                s.known[cell] = self._render(site, s, cell)
        self.seen = [bool(values[k][cell] > 0.5) for k, cell in enumerate(path)]

    def result(self) -> Any:
        from lab.eval.viewpoint import Share

        share = Share()
        for sample, seen in zip(self.samples, self.seen, strict=False):
            share.add(sample.first_s, seen)
        return share
