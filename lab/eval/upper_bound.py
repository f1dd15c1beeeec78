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

Which poses see the whole ROI is found lazily. A pose (cell, heading) is a *candidate* when
it passes cheap tests that a pose the judge accepts always passes: every member's centre
projects into the image (with `PROJECTION_SLACK_PX` to spare) at a depth within the camera's
range widened by the member's half-diagonal, and, for every member, at least one of the rays
from the camera to `RAY_POINTS` points inside it (collision shapes, `Site.first_hits`)
reaches it first (a member hidden at all of them is not seen whole; the floor hides
nothing). A candidate counts as
seeing the ROI until it is rendered (`Site.render_from` on the restored snapshot, the judge
of lab.judge). The best path through the grid by dynamic programming (ties go to rendered
views) then renders only the samples it relies on, until it relies on none unrendered: the
best share over the grid's poses, with the motion relaxed — an upper bound for any base of
that speed and acceleration on those poses, however it is controlled and knowing the future.

The cheap tests are checked against the judge in every episode: up to `validate` poses they
turned down (free cells, at random) are rendered too, and one the judge accepts is counted
(`prefilter_wrong`) and makes the result not `exact`. If the render budget runs out first,
the unrendered candidates keep counting as seen: the bound stays a bound, only looser
(`exact` false). The budget is `renders_per_sample` (40) per sample: on a 12 s tune episode
of avoidance the search needed 162 renders for 21 samples; `team eval viewpoint --quick`
(five eval episodes of 8 s) 985 renders, one episode of five still out of budget (at 15 per
sample: 575 renders, two); the cheap tests were checked on 60 turned-down poses, none seen.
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
#: Slack on the cheap tests: a member's centre may project this far outside the image (px).
PROJECTION_SLACK_PX = 12.0
#: What an unrendered candidate is worth below 1 (< 1 / samples: totals keep their order).
UNRENDERED_TIE = 1e-4
#: Points a ray aims at inside a member, as shares of its size along its own axes.
RAY_POINTS = ((0, 0, 0), (0.3, 0, 0), (-0.3, 0, 0), (0, 0.3, 0), (0, -0.3, 0), (0, 0, 0.3))


@dataclass(slots=True)
class BoundSample:
    time: float
    state: int  # Site.save_state
    members: tuple[int, ...]
    held: frozenset[int]
    fingers: tuple[int, ...]
    first_s: bool
    free: NDArray[np.bool_]  # (N,)
    yaws: NDArray[np.float64]  # (N, H) headings to try
    passes: NDArray[np.bool_]  # (N, H) the pose passes the cheap tests
    known: dict[int, bool] = field(default_factory=dict)  # cell -> rendered verdict

    @property
    def candidate(self) -> NDArray[np.bool_]:
        """(N,) cells that may see the whole ROI (free, and a heading passes)."""
        out: NDArray[np.bool_] = self.free & self.passes.any(axis=1)
        return out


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
        renders_per_sample: int = 40,
        max_renders: int | None = None,
        validate: int = 12,
        visibility: VisibilityParams | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config
        self.period_s = period_s
        self.cell_m = cell_m
        # The search's render budget: so many per sample (a long episode gets more), or a
        # fixed cap when given.
        self.renders_per_sample = renders_per_sample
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
        self.validate = validate
        self.prefilter_checked = 0
        self.prefilter_wrong = 0
        self.candidates = 0  # candidate poses over all samples
        self._rng = np.random.default_rng(seed)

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
        by_uid = {o.uid: o for o in site.objects}
        truth_of = {o.id: o for o in frame.truth.objects}
        members = [truth_of[by_uid[b].id] for b in frame.members]
        centres = np.array([m.position for m in members], dtype=np.float64)  # (M, 3)
        free = self._free(site)
        centroid = centres[:, :2].mean(axis=0)
        towards = np.arctan2(centroid[1] - self.cells[:, 1], centroid[0] - self.cells[:, 0])
        yaws = towards[:, None] + np.asarray(HEADING_OFFSETS)[None, :]
        passes = np.zeros(yaws.shape, dtype=np.bool_)
        for cell in np.flatnonzero(free):
            for h, yaw in enumerate(yaws[cell]):
                passes[cell, h] = self._projects(site, int(cell), float(yaw), members)
        passes &= self._unhidden(site, yaws, passes, members, frame.members, frame.held)
        sample = BoundSample(
            tick.time,
            site.save_state(),
            frame.members,
            frame.held,
            frame.fingers,
            frame.first_s,
            free,
            yaws,
            passes,
        )
        self.candidates += int(passes[free].sum())
        self.samples.append(sample)

    def _projects(self, site: Site, cell: int, yaw: float, members: list[Any]) -> bool:
        """Every member's centre in the image (with slack) and within the depth range
        widened by its half-diagonal, from the local camera at (cell, yaw)."""
        from agents.worker_sim import robots as rb

        camera = site.renderers["local"].model
        K = camera.intrinsics()
        x, y = (float(v) for v in self.cells[cell])
        T = rb.local_camera_pose((x, y, yaw))
        slack = PROJECTION_SLACK_PX
        for m in members:
            local = T[:3, :3].T @ (np.asarray(m.position, dtype=np.float64) - T[:3, 3])
            reach = 0.5 * math.hypot(*m.size)
            z = float(local[2])
            if not camera.min_range - reach <= z <= camera.max_range + reach or z <= 1e-3:
                return False
            u = K[0, 0] * local[0] / z + K[0, 2]
            v = K[1, 1] * local[1] / z + K[1, 2]
            if not (-slack <= u <= camera.width - 1 + slack):
                return False
            if not (-slack <= v <= camera.height - 1 + slack):
                return False
        return True

    def _unhidden(
        self,
        site: Site,
        yaws: NDArray[np.float64],
        passes: NDArray[np.bool_],
        members: list[Any],
        bodies: tuple[int, ...],
        held: frozenset[int],
    ) -> NDArray[np.bool_]:
        """(N, H): no member is hidden at every one of its RAY_POINTS from the camera (what
        blocks a ray is anything but the member itself, and a finger holding it)."""
        from agents.worker_sim import robots as rb

        out = passes.copy()
        poses = np.argwhere(passes)
        if not len(poses):
            return out
        targets = []
        for m in members:
            c, s = math.cos(m.yaw), math.sin(m.yaw)
            for fx, fy, fz in RAY_POINTS:
                dx, dy, dz = fx * m.size[0], fy * m.size[1], fz * m.size[2]
                targets.append(
                    (m.position[0] + c * dx - s * dy, m.position[1] + s * dx + c * dy,
                     m.position[2] + dz)
                )  # fmt: skip
        starts: list[tuple[float, ...]] = []
        ends: list[tuple[float, ...]] = []
        for cell, h in poses:
            x, y = (float(v) for v in self.cells[cell])
            eye = rb.local_camera_pose((x, y, float(yaws[cell, h])))[:3, 3]
            starts += [tuple(float(v) for v in eye)] * len(targets)
            ends += targets
        hits = np.array(site.first_hits(starts, ends), dtype=np.int64)
        hits = hits.reshape(len(poses), len(members), len(RAY_POINTS))
        body_of = np.where(hits >= 0, hits & ((1 << 24) - 1), -1)
        floor = site.floor_uid
        fingers = np.isin(hits, np.asarray(site.finger_segments(), dtype=np.int64))
        reached = np.zeros(hits.shape, dtype=np.bool_)
        for j, body in enumerate(bodies):
            # the floor under a member's lower points does not hide it
            reached[:, j] = (body_of[:, j] == body) | (hits[:, j] < 0) | (body_of[:, j] == floor)
            if body in held:
                reached[:, j] |= fingers[:, j]
        visible = np.all(np.any(reached, axis=2), axis=1)
        out[poses[:, 0], poses[:, 1]] = visible
        return out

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
        """The judge's verdict at `cell`: some heading that passed the cheap tests sees all."""
        return any(
            self._seen_from(site, sample, cell, int(h)) for h in np.flatnonzero(sample.passes[cell])
        )

    def _seen_from(self, site: Site, sample: BoundSample, cell: int, heading: int) -> bool:
        site.restore_state(sample.state)
        x, y = (float(v) for v in self.cells[cell])
        self.renders += 1
        image = site.render_from((x, y, float(sample.yaws[cell, heading])))
        misses = roi_misses(
            image.seg, image.depth, sample.members, sample.held, sample.fingers, self.visibility
        )
        return not misses

    def _budget(self) -> int:
        if self.max_renders is not None:
            return self.max_renders
        return self.renders_per_sample * len(self.samples)

    def _check_prefilter(self, site: Site) -> None:
        """Render up to `validate` free poses the cheap tests turned down: the judge must
        turn them down too, else the bound may be low there (not `exact`)."""
        turned_down = [
            (k, int(cell), int(h))
            for k, s in enumerate(self.samples)
            for cell, h in np.argwhere(s.free[:, None] & ~s.passes)
        ]
        if not turned_down or self.validate <= 0:
            return
        picks = self._rng.choice(len(turned_down), min(self.validate, len(turned_down)), False)
        for i in picks:
            k, cell, h = turned_down[int(i)]
            self.prefilter_checked += 1
            if self._seen_from(site, self.samples[k], cell, h):
                self.prefilter_wrong += 1
                self.exact = False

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
                # An unrendered candidate counts as seeing, a hair below a rendered one: among
                # paths of the same total the search takes the one it need not render.
                v = s.candidate.astype(np.float64) * (1.0 - UNRENDERED_TIE)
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
            if self.renders >= self._budget():
                self.exact = False
                break
            for s, cell in unknown:
                s.known[cell] = self._render(site, s, cell)
        self.seen = [bool(values[k][cell] > 0.5) for k, cell in enumerate(path)]
        self._check_prefilter(site)

    def result(self) -> Any:
        from lab.eval.viewpoint import Share

        share = Share()
        for sample, seen in zip(self.samples, self.seen, strict=False):
            share.add(sample.first_s, seen)
        return share
