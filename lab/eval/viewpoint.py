"""`team eval viewpoint`: the local view on fresh episodes, against baselines and a bound.

Each episode runs through the one loop (lab.episodes) as the team runs: the team file's site
(cameras, rates, depth noise), the wide view's pipeline with its settings and models, and
the local view's `LocalViewCore` at its configured rate on its own frames and odometry, its
commands driving the simulated base. Judges observe the ticks:

- `ViewJudge`: local camera frames in which every member of the `task` annotator's ROI
  (DESIGN §8) is seen whole (lab.judge, link-level masks: only the fingers spared as
  occluders of what they hold). The same instant is judged from two fixed cameras at
  opposite corners of the site (the better of the two) and from a camera 1.5 m behind the
  working robot. An episode's first 3 s are reported apart (the base is on its way from
  wherever the scenario put it); the headline is the rest.
- `PublishedRoiJudge`: the ROI the local view published itself, each member tied to the true
  object it stands for (lab.match); a member that stands for none (a phantom) is a miss.
- `MotionJudge`: jerk RMS, target switches per minute, least clearance.
- `UpperBoundJudge` (lab.eval.upper_bound): the best any base of the configured speed and
  acceleration could see, knowing the episode in advance.

The proposal comes from the wide view (`roi_source` "wide"). Without its models the
evaluation stops with one line; `--roi reference` (asked for by name, reported in the JSON)
drives the local view with the simulator's reference ROI instead, to measure it alone.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.local_view.config import LocalViewConfig
from lab import seeds
from lab.episodes import EpisodeRun, ProposalSource, TeamSetup, Tick, team_setup
from lab.judge import (
    ClearanceMeter,
    VisibilityParams,
    centred,
    jerk_rms,
    miss_cause,
    nearest_obstacle,
    roi_misses,
)
from lab.match import DEFAULT_GATE_M, associate
from team.messages import SimTruth

#: The follow-behind baseline's distance behind the working robot (m).
FOLLOW_DISTANCE_M = 1.5
#: How far beyond the site's corners the fixed cameras stand (m): off the working floor.
CORNER_MARGIN_M = 0.3
#: An episode's first seconds, reported apart: the base starts wherever the scenario puts it.
FIRST_S = 3.0
#: Every n-th local camera frame is judged (5 Hz at 15 frames/s; each costs three renders).
JUDGE_EVERY = 3
EPISODES_PER_SCENARIO = 2
QUICK_SECONDS = 8.0

Pose = tuple[float, float, float]


def corner_poses(half_x: float, half_y: float) -> list[Pose]:
    """Two base poses at opposite corners of the site, just outside, facing its centre."""
    poses = []
    for sx, sy in ((1.0, 1.0), (-1.0, -1.0)):
        x = sx * (half_x + CORNER_MARGIN_M)
        y = sy * (half_y + CORNER_MARGIN_M)
        poses.append((x, y, math.atan2(-y, -x)))
    return poses


def follow_pose(robot_pose: Sequence[float]) -> Pose:
    """A base pose 1.5 m behind the working robot, facing the way it faces."""
    x, y, yaw = robot_pose
    return (
        x - FOLLOW_DISTANCE_M * math.cos(yaw),
        y - FOLLOW_DISTANCE_M * math.sin(yaw),
        yaw,
    )


@dataclass(frozen=True, slots=True)
class JudgedFrame:
    """A local camera frame with a `task` ROI to judge: the members as segmentation values."""

    members: tuple[int, ...]
    held: frozenset[int]
    fingers: tuple[int, ...]
    first_s: bool  # within the episode's first FIRST_S seconds
    truth: SimTruth


def judged_frame(tick: Tick) -> JudgedFrame | None:
    """The frame judges score at this tick, if any: every JUDGE_EVERY-th local camera frame
    whose `task` annotator has a ROI (the same frames for every judge)."""
    if tick.local_image is None or tick.truth is None:
        return None
    rate = tick.site.config.cameras["local"].rate_hz
    if int(round(tick.local_image.stamp * rate)) % JUDGE_EVERY:
        return None
    truth = tick.truth
    uid_of = {o.id: o.uid for o in tick.site.objects}
    members = tuple(uid_of[i] for i in truth.reference_panel.get("task", ()) if i in uid_of)
    if not members:
        return None
    return JudgedFrame(
        members,
        frozenset(uid_of[i] for i in truth.grasped if i in uid_of),
        tick.site.finger_segments(),
        tick.time < FIRST_S,
        truth,
    )


@dataclass(slots=True)
class Share:
    """Frames judged and frames seen whole, the first seconds apart from the rest."""

    frames: int = 0
    seen: int = 0
    first_frames: int = 0
    first_seen: int = 0

    def add(self, first: bool, seen: bool) -> None:
        if first:
            self.first_frames += 1
            self.first_seen += int(seen)
        else:
            self.frames += 1
            self.seen += int(seen)

    def merge(self, other: Share) -> None:
        self.frames += other.frames
        self.seen += other.seen
        self.first_frames += other.first_frames
        self.first_seen += other.first_seen

    def result(self) -> dict[str, Any]:
        return {
            "visible_all_frac": self.seen / self.frames if self.frames else None,
            "first_3s_visible_all_frac": (
                self.first_seen / self.first_frames if self.first_frames else None
            ),
            "frames": self.frames,
            "first_3s_frames": self.first_frames,
        }


class ViewJudge:
    """Judged frames in which one viewer sees every `task` member whole.

    viewer "local": the local camera's own frame; "fixed_corners": the better of two fixed
    cameras at opposite corners; "follow_behind": a camera 1.5 m behind the working robot.
    The baselines are rendered at the same instant (`Site.render_from`, the local robot out
    of their way)."""

    def __init__(self, viewer: str, visibility: VisibilityParams | None = None) -> None:
        self.viewer = viewer
        self.visibility = visibility or VisibilityParams()
        self.share = Share()
        self.centred = Share()  # the ROI's centroid in the middle third (local only)
        self.misses: Counter[str] = Counter()  # member misses by reason

    def observe(self, tick: Tick) -> None:
        frame = judged_frame(tick)
        if frame is None:
            return
        from agents.worker_sim.camera import SITE_HALF_X, SITE_HALF_Y

        if self.viewer == "local":
            assert tick.local_image is not None
            images = [tick.local_image]
        elif self.viewer == "fixed_corners":
            images = [tick.site.render_from(p) for p in corner_poses(SITE_HALF_X, SITE_HALF_Y)]
        else:
            images = [tick.site.render_from(follow_pose(frame.truth.robot_pose))]
        seen = False
        for image in images:
            why = roi_misses(
                image.seg, image.depth, frame.members, frame.held, frame.fingers, self.visibility
            )
            if self.viewer == "local":
                self.misses.update(why.values())
            seen = seen or not why
        self.share.add(frame.first_s, seen)
        if self.viewer == "local":
            image = images[0]
            positions = [
                o.position for o in frame.truth.objects if o.id in frame.truth.reference_roi
            ]
            h, w = image.seg.shape
            mid = np.mean(positions, axis=0)
            self.centred.add(frame.first_s, centred(mid, image.K, image.world_T_camera, w, h))


class PublishedRoiJudge:
    """Judged frames in which the local camera sees the ROI the local view published whole:
    each member as the true object it stands for (one-to-one, lab.match); a member that
    stands for none is something perception made up, which no camera can show: a miss."""

    def __init__(self, visibility: VisibilityParams | None = None) -> None:
        self.visibility = visibility or VisibilityParams()
        self.share = Share()
        self.phantoms = 0
        self.members = 0

    def observe(self, tick: Tick) -> None:
        frame = judged_frame(tick)
        core = tick.local
        if frame is None or core is None or core.last_merge is None:
            return
        published = core.last_merge.members
        if not published:
            return
        assert tick.local_image is not None
        truth = frame.truth
        uid_of = {o.id: o.uid for o in tick.site.objects}
        match = associate(
            {i: (m.position[0], m.position[1]) for i, m in enumerate(published)},
            {o.id: (o.position[0], o.position[1]) for o in truth.objects if o.id in uid_of},
            DEFAULT_GATE_M,
        )
        phantoms = len(published) - len(match)
        self.phantoms += phantoms
        self.members += len(published)
        bodies = [uid_of[o] for o in match.values()]
        image = tick.local_image
        why = roi_misses(image.seg, image.depth, bodies, frame.held, frame.fingers, self.visibility)
        self.share.add(frame.first_s, not why and phantoms == 0)


class MotionJudge:
    """Jerk RMS (planar, from the odometry at the local view's own ticks: the velocity its
    last command set), target switches per minute, and the least clearance to any object or
    the working robot (footprints, every control step)."""

    def __init__(self, config: LocalViewConfig) -> None:
        self.config = config
        self.control_dt = 1.0 / config.rate_hz
        self.velocities: list[tuple[float, float, float]] = []
        self.clearance = ClearanceMeter(config.safety.distance_m)
        self.closest = ""
        self.switches_at_start: int | None = None
        self.switches = 0
        self.seconds = 0.0

    def observe(self, tick: Tick) -> None:
        from agents.worker_sim import robots as rb

        if tick.local_tick is not None:
            self.velocities.append(tick.odometry.velocity)
        gap, what = nearest_obstacle(tick.site, rb.LOCAL_RADIUS)
        self.clearance.add(gap)
        if self.clearance.cleared and gap <= self.clearance.since_clear:
            self.closest = (
                f"{tick.scenario}/{tick.episode} at {tick.time:.1f} s, {gap:.3f} m to {what}"
            )
        if tick.local is not None:
            if self.switches_at_start is None:
                self.switches_at_start = tick.local.selector.switches
            self.switches = tick.local.selector.switches - self.switches_at_start
        self.seconds = tick.time


class MissCauseJudge:
    """Why the local camera missed a `task` member, per class and cause (stderr only)."""

    def __init__(self, visibility: VisibilityParams | None = None) -> None:
        self.visibility = visibility or VisibilityParams()
        self.causes: Counter[str] = Counter()

    def observe(self, tick: Tick) -> None:
        frame = judged_frame(tick)
        if frame is None:
            return
        image = tick.local_image
        assert image is not None
        body_of = {o.uid: o for o in tick.site.objects}
        position = {o.id: o.position for o in frame.truth.objects}
        depth_range = (
            tick.site.renderers["local"].model.min_range,
            tick.site.renderers["local"].model.max_range,
        )
        for body in frame.members:
            cause = miss_cause(
                image.seg,
                image.depth,
                body,
                position[body_of[body].id],
                image.K,
                image.world_T_camera,
                depth_range,
                tick.site.robot_uid,
                self.visibility,
                spare=frame.fingers if body in frame.held else (),
            )
            if cause is not None:
                self.causes[f"{body_of[body].cls}:{cause}"] += 1


# --- one episode -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ViewpointJob:
    scenario: str
    episode: int
    setup: TeamSetup
    roi_source: ProposalSource
    max_seconds: float | None = None
    upper_bound: bool = True


@dataclass(slots=True)
class ViewpointEpisode:
    scenario: str
    episode: int
    local: Share = field(default_factory=Share)
    centred: Share = field(default_factory=Share)
    corners: Share = field(default_factory=Share)
    follow: Share = field(default_factory=Share)
    published: Share = field(default_factory=Share)
    phantoms: int = 0
    published_members: int = 0
    jerk_sq: float = 0.0
    jerk_n: int = 0
    switches: int = 0
    seconds: float = 0.0
    min_clearance: float = math.inf
    closest: str = ""
    start_inside: str = ""
    misses: Counter[str] = field(default_factory=Counter)
    causes: Counter[str] = field(default_factory=Counter)
    bound: Share = field(default_factory=Share)
    bound_renders: int = 0
    bound_exact: bool = True
    wall_s: float = 0.0


def load_models(setup: TeamSetup, roi_source: ProposalSource) -> tuple[Any, Any]:
    """The wide view's pipeline (None on the reference proposal) and the local view's own
    perception (None when its settings turn it off), as their agents load them; a missing
    model raises (WeightsError, SituationModelError) naming the file."""
    import torch

    from agents.local_view.own_view import local_perception
    from agents.wide_view.pipeline import build_pipeline
    from team.config import REPO_ROOT

    pipeline = build_pipeline(setup.wide) if roi_source == "wide" else None
    perception = None
    local = setup.local
    if local.own_perception:
        from pathlib import Path

        model_dir = Path(local.model_dir)
        perception = local_perception(
            model_dir if model_dir.is_absolute() else REPO_ROOT / model_dir
        )
    torch.set_num_threads(local.torch_threads)
    return pipeline, perception


def check_models(setup: TeamSetup, roi_source: ProposalSource) -> None:
    """The files the agents would load, there before any episode starts (cheap: the loads
    themselves happen in the workers)."""
    from pathlib import Path

    from agents.perception.weights import WeightsError
    from agents.situation.model import SituationModelError
    from agents.wide_view.pipeline import resolve_model_dir

    needed: list[tuple[Path, type[Exception]]] = []
    if roi_source == "wide":
        wide = resolve_model_dir(setup.wide.model_dir)
        needed += [(wide / "classifier.pt", WeightsError), (wide / "detector.pt", WeightsError)]
        needed.append((wide / "situation" / "situation_model.json", SituationModelError))
    if setup.local.own_perception:
        local = resolve_model_dir(setup.local.model_dir)
        needed.append((local / "classifier_local.pt", WeightsError))
    for path, error in needed:
        if not path.is_file():
            raise error(f"{path} is missing (team train makes it)")


def viewpoint_episode(job: ViewpointJob) -> ViewpointEpisode:
    """One episode through the loop, every judge observing its ticks."""
    from agents.local_view.core import LocalViewCore
    from lab.eval.upper_bound import UpperBoundJudge

    started = time.perf_counter()
    pipeline, perception = load_models(job.setup, job.roi_source)
    config = job.setup.local
    core = LocalViewCore(config, perception)
    run = EpisodeRun(
        job.scenario,
        job.episode,
        pipeline,
        setup=job.setup,
        local=core,
        proposal=job.roi_source,
        time_limit_s=job.max_seconds,
    )
    local, corners, follow = (
        ViewJudge("local"),
        ViewJudge("fixed_corners"),
        ViewJudge("follow_behind"),
    )
    published = PublishedRoiJudge()
    motion = MotionJudge(config)
    causes = MissCauseJudge()
    bound = UpperBoundJudge(config) if job.upper_bound else None
    judges: list[Any] = [local, corners, follow, published, motion, causes]
    if bound is not None:
        judges.append(bound)
    if bound is not None:
        run.at_end(bound.finish)
    for tick in run:
        for judge in judges:
            judge.observe(tick)
    out = ViewpointEpisode(job.scenario, job.episode)
    out.local, out.centred, out.misses = local.share, local.centred, local.misses
    out.corners, out.follow = corners.share, follow.share
    out.published, out.phantoms, out.published_members = (
        published.share,
        published.phantoms,
        published.members,
    )
    v = np.array(motion.velocities)
    if len(v) >= 3:
        out.jerk_sq = jerk_rms(v, motion.control_dt) ** 2 * (len(v) - 2)
        out.jerk_n = len(v) - 2
    out.switches, out.seconds = motion.switches, motion.seconds
    out.min_clearance, out.closest = motion.clearance.minimum, motion.closest
    if motion.clearance.start_inside and motion.clearance.start is not None:
        out.start_inside = f"{job.scenario}/{job.episode}: {motion.clearance.start:.3f} m"
    out.causes = causes.causes
    if bound is not None:
        out.bound, out.bound_renders, out.bound_exact = bound.result(), bound.renders, bound.exact
    out.wall_s = time.perf_counter() - started
    return out


# --- the entry point ---------------------------------------------------------------------


def plan_eval(args: argparse.Namespace) -> dict[str, list[int]]:
    """Scenario -> the episodes `team eval viewpoint` plays (eval range; `team tune` tune)."""
    from agents.worker_sim.scenario import SCENARIOS

    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(SCENARIOS)
    count = getattr(args, "episodes", None) or (
        1 if getattr(args, "quick", False) else EPISODES_PER_SCENARIO
    )
    purpose = seeds.evaluation_range(args)
    return {name: purpose.episodes(count, getattr(args, "seed", None)) for name in names}


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def eval_viewpoint(args: argparse.Namespace) -> dict[str, Any]:
    """`team eval viewpoint [--scenario NAME] [--seed N] [--episodes N] [--quick]
    [--roi wide|reference] [--no-bound]`."""
    from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr

    setup = team_setup(args)
    roi_source: ProposalSource = getattr(args, "roi", None) or "wide"
    if getattr(args, "out", None):
        from dataclasses import replace

        setup = replace(
            setup,
            wide=replace(setup.wide, model_dir=str(args.out)),
            local=replace(setup.local, model_dir=str(args.out)),
        )
    check_models(setup, roi_source)  # a missing model stops here, with its name
    quick = bool(getattr(args, "quick", False))
    jobs = [
        ViewpointJob(
            name,
            e,
            setup,
            roi_source,
            QUICK_SECONDS if quick else getattr(args, "seconds", None),
            upper_bound=not getattr(args, "no_bound", False),
        )
        for name, episodes in plan_eval(args).items()
        for e in episodes
    ]
    started = time.perf_counter()
    total = ViewpointEpisode("", 0)
    per_episode: dict[str, dict[str, Any]] = {}
    start_inside: list[str] = []
    inexact = 0
    with stdout_to_stderr():
        for ep in run_jobs(viewpoint_episode, jobs, workers=DEFAULT_WORKERS, desc="eval viewpoint"):
            for name in ("local", "centred", "corners", "follow", "published", "bound"):
                getattr(total, name).merge(getattr(ep, name))
            total.phantoms += ep.phantoms
            total.published_members += ep.published_members
            total.jerk_sq += ep.jerk_sq
            total.jerk_n += ep.jerk_n
            total.switches += ep.switches
            total.seconds += ep.seconds
            total.misses.update(ep.misses)
            total.causes.update(ep.causes)
            total.bound_renders += ep.bound_renders
            inexact += int(not ep.bound_exact)
            if ep.min_clearance < total.min_clearance:
                total.min_clearance, total.closest = ep.min_clearance, ep.closest
            if ep.start_inside:
                start_inside.append(ep.start_inside)
            per_episode[f"{ep.scenario}/{ep.episode}"] = {
                "local": ep.local.result()["visible_all_frac"],
                "upper_bound": ep.bound.result()["visible_all_frac"],
                "wall_s": round(ep.wall_s, 1),
            }
            name = f"{ep.scenario}/{ep.episode}"
            _log(f"eval viewpoint: {name}: {per_episode[name]}")
    minutes = total.seconds / 60.0
    local = total.local.result()
    bound = total.bound.result()
    ratio = (
        local["visible_all_frac"] / bound["visible_all_frac"]
        if local["visible_all_frac"] is not None and bound["visible_all_frac"]
        else None
    )
    if start_inside:
        _log(
            "eval viewpoint: the local robot starts within the safety distance of an object in "
            f"{', '.join(start_inside)}; min_clearance_m counts those from when it stands clear"
        )
    _log(f"eval viewpoint: least clearance {total.closest or 'none'}")
    _log(f"eval viewpoint: local misses by reason {dict(total.misses)}")
    _log(f"eval viewpoint: by class and cause {dict(total.causes.most_common())}")
    return {
        "roi_source": roi_source,
        "annotator": "task",
        "local": {
            "visible_all_frac": local["visible_all_frac"],
            "first_3s_visible_all_frac": local["first_3s_visible_all_frac"],
            "centred_frac": total.centred.result()["visible_all_frac"],
            "jerk_rms": math.sqrt(total.jerk_sq / total.jerk_n) if total.jerk_n else None,
            "switches_per_min": total.switches / minutes if minutes else None,
            "min_clearance_m": total.min_clearance if math.isfinite(total.min_clearance) else None,
            "frames": local["frames"],
            "first_3s_frames": local["first_3s_frames"],
        },
        "fixed_corners": _short(total.corners),
        "follow_behind": _short(total.follow),
        "published_roi": {
            **_short(total.published),
            "phantom_members_per_frame": (
                total.phantoms / max(total.published.frames + total.published.first_frames, 1)
            ),
            "phantom_member_share": total.phantoms / total.published_members
            if total.published_members
            else None,
        },
        # A bound whose render budget ran out counts unrendered cells as seeing: still a
        # bound, looser (lab.eval.upper_bound).
        "upper_bound": {
            **_short(total.bound),
            "renders": total.bound_renders,
            "episodes_not_exact": inexact,
        },
        "local_over_upper_bound": ratio,
        "episodes": {name: eps for name, eps in plan_eval(args).items()},
        "per_episode": dict(sorted(per_episode.items())),
        "wall_s": round(time.perf_counter() - started, 1),
    }


def _short(share: Share) -> dict[str, Any]:
    r = share.result()
    return {
        "visible_all_frac": r["visible_all_frac"],
        "first_3s_visible_all_frac": r["first_3s_visible_all_frac"],
        "frames": r["frames"],
    }
