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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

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

if TYPE_CHECKING:
    from agents.worker_sim.camera import CameraImage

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


VIEWERS = ("local", "fixed_corners", "follow_behind")


def judged_instant(tick: Tick) -> bool:
    """Whether judges score this tick: every JUDGE_EVERY-th local camera frame, with the
    simulator's truth beside it (the same instants for every judge, of either evaluation)."""
    if tick.local_image is None or tick.truth is None:
        return False
    rate = tick.site.config.cameras["local"].rate_hz
    return int(round(tick.local_image.stamp * rate)) % JUDGE_EVERY == 0


def viewer_images(tick: Tick, viewer: str) -> list[CameraImage]:
    """What `viewer` sees at a judged instant: "local" the local camera's own frame;
    "fixed_corners" two fixed cameras at opposite corners (the better counts);
    "follow_behind" a camera 1.5 m behind the working robot. The baselines are rendered at
    the same instant (`Site.render_from`, the local robot out of their way)."""
    from agents.worker_sim.camera import SITE_HALF_X, SITE_HALF_Y

    assert tick.local_image is not None and tick.truth is not None
    if viewer == "local":
        return [tick.local_image]
    if viewer == "fixed_corners":
        return [tick.site.render_from(p) for p in corner_poses(SITE_HALF_X, SITE_HALF_Y)]
    if viewer == "follow_behind":
        return [tick.site.render_from(follow_pose(tick.truth.robot_pose))]
    raise ValueError(f"unknown viewer {viewer!r}, expected one of {VIEWERS}")


def observe_run(run: Iterable[Tick], judges: Sequence[Any]) -> None:
    """Play an episode through, every judge observing every tick in the order given."""
    for tick in run:
        for judge in judges:
            judge.observe(tick)


def plan_episodes(args: argparse.Namespace, per_scenario: int) -> dict[str, list[int]]:
    """Scenario -> the episodes an evaluation plays: `--scenario` or all, `--episodes` each
    (`--quick`: one; else `per_scenario`), from the eval range (`team tune`: the tune one)."""
    from agents.worker_sim.scenario import SCENARIOS

    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(SCENARIOS)
    count = getattr(args, "episodes", None) or (
        1 if getattr(args, "quick", False) else per_scenario
    )
    purpose = seeds.evaluation_range(args)
    return {name: purpose.episodes(count, getattr(args, "seed", None)) for name in names}


def log(text: str) -> None:
    """One line of an evaluation's progress, on stderr (stdout is the JSON)."""
    print(text, file=sys.stderr, flush=True)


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
    if not judged_instant(tick):
        return None
    truth = tick.truth
    assert truth is not None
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

    viewer: one of VIEWERS (`viewer_images`)."""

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
        images = viewer_images(tick, self.viewer)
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


class MonitorsJudge:
    """Several local monitors (DESIGN §9): judged frames in which every `task` member is seen
    whole by at least one monitor (each one's latest frame, at most one camera period old),
    and by the main monitor alone; the least free distance between two monitors' footprints
    and between any monitor's and an object's or the working robot's (every control step)."""

    def __init__(self, main: str, visibility: VisibilityParams | None = None) -> None:
        self.main = main
        self.visibility = visibility or VisibilityParams()
        self.covered = Share()
        self.main_share = Share()
        self.latest: dict[str, Any] = {}
        self.min_gap = math.inf  # between two monitors' footprints, m
        self.min_clearance = math.inf  # any monitor to an object or the robot, m

    def observe(self, tick: Tick) -> None:
        from agents.worker_sim import robots as rb

        self.latest.update(tick.monitor_images)
        poses = {m: o.pose for m, o in tick.monitor_odometry.items()}
        names = sorted(poses)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                gap = math.dist(poses[a][:2], poses[b][:2]) - 2.0 * rb.LOCAL_RADIUS
                self.min_gap = min(self.min_gap, gap)
        if tick.step % 3 == 0:  # every 0.1 s: the footprints' polygons cost
            for pose in poses.values():
                gap, _ = nearest_obstacle(tick.site, rb.LOCAL_RADIUS, pose)
                self.min_clearance = min(self.min_clearance, gap)
        frame = judged_frame(tick)
        if frame is None:
            return
        seen: dict[str, bool] = {}
        for name, image in self.latest.items():
            why = roi_misses(
                image.seg, image.depth, frame.members, frame.held, frame.fingers, self.visibility
            )
            seen[name] = not why
        self.covered.add(frame.first_s, any(seen.values()))
        self.main_share.add(frame.first_s, seen.get(self.main, False))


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
    # The bound's cheap tests checked against the judge: poses turned down and rendered,
    # and those the judge saw whole after all (lab.eval.upper_bound).
    bound_checked: int = 0
    bound_wrong: int = 0
    wall_s: float = 0.0
    # Several local monitors (MonitorsJudge); with one, the local view's own share.
    monitors: int = 1
    covered: Share = field(default_factory=Share)
    main_seen: Share = field(default_factory=Share)
    min_monitor_gap: float = math.inf
    monitors_clearance: float = math.inf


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
    monitors = MonitorsJudge(job.setup.site.monitors[0])
    judges: list[Any] = [local, corners, follow, published, motion, causes, monitors]
    if bound is not None:
        judges.append(bound)
    if bound is not None:
        run.at_end(bound.finish)
    observe_run(run, judges)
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
    out.covered, out.main_seen = monitors.covered, monitors.main_share
    out.monitors_clearance = monitors.min_clearance
    if bound is not None:
        out.bound, out.bound_renders, out.bound_exact = bound.result(), bound.renders, bound.exact
        out.bound_checked, out.bound_wrong = bound.prefilter_checked, bound.prefilter_wrong
    out.wall_s = time.perf_counter() - started
    return out


@dataclass(frozen=True, slots=True)
class MonitorsJob:
    """One episode with `monitors` local monitors sharing the ROI (DESIGN §7)."""

    scenario: str
    episode: int
    setup: TeamSetup  # with that many monitors (TeamSetup.with_monitors)
    roi_source: ProposalSource
    max_seconds: float | None = None


def monitors_episode(job: MonitorsJob) -> ViewpointEpisode:
    """One episode with several local monitors through the loop: each its own core (its own
    perception, as each agent loads it), sharing the ROI out by the coverage protocol."""
    from agents.local_view.core import LocalViewCore
    from agents.local_view.own_view import local_perception
    from team.config import REPO_ROOT

    started = time.perf_counter()
    setup = job.setup
    pipeline, _ = load_models(setup, job.roi_source)
    names = [name for name, _ in setup.monitors]
    cores: dict[str, LocalViewCore] = {}
    for name, config in setup.monitors:
        perception = None
        if config.own_perception:
            from pathlib import Path

            model_dir = Path(config.model_dir)
            perception = local_perception(
                model_dir if model_dir.is_absolute() else REPO_ROOT / model_dir
            )
        core = LocalViewCore(config, perception)
        if len(names) > 1:
            core.enable_coverage(name, names, setup.main, config.coverage)
        cores[name] = core
    first = names[0]
    run = EpisodeRun(
        job.scenario,
        job.episode,
        pipeline,
        setup=setup,
        local=cores[first],
        proposal=job.roi_source,
        time_limit_s=job.max_seconds,
        teammates={n: c for n, c in cores.items() if n != first},
    )
    judge = MonitorsJudge(setup.main)
    observe_run(run, [judge])
    out = ViewpointEpisode(job.scenario, job.episode, monitors=len(names))
    out.covered, out.main_seen = judge.covered, judge.main_share
    out.min_monitor_gap, out.monitors_clearance = judge.min_gap, judge.min_clearance
    out.wall_s = time.perf_counter() - started
    return out


def monitors_result(episodes: Sequence[ViewpointEpisode]) -> dict[str, Any]:
    """The `monitors` entry of one team size: DESIGN §9's three-monitor figures."""
    covered, main = Share(), Share()
    gap = clearance = math.inf
    for ep in episodes:
        covered.merge(ep.covered)
        main.merge(ep.main_seen)
        gap = min(gap, ep.min_monitor_gap)
        clearance = min(clearance, ep.monitors_clearance)
    c, m = covered.result(), main.result()
    return {
        "covered_frac": c["visible_all_frac"],
        "main_visible_all_frac": m["visible_all_frac"],
        # free distance between two monitors' footprints (None: one monitor)
        "min_monitor_distance_m": round(gap, 4) if math.isfinite(gap) else None,
        "min_clearance_m": round(clearance, 4) if math.isfinite(clearance) else None,
        "first_3s_covered_frac": c["first_3s_visible_all_frac"],
        "frames": c["frames"],
        "per_episode": {
            f"{ep.scenario}/{ep.episode}": ep.covered.result()["visible_all_frac"]
            for ep in sorted(episodes, key=lambda e: (e.scenario, e.episode))
        },
    }


# --- the entry point ---------------------------------------------------------------------


def plan_eval(args: argparse.Namespace) -> dict[str, list[int]]:
    """Scenario -> the episodes `team eval viewpoint` plays (eval range; `team tune` tune)."""
    return plan_episodes(args, EPISODES_PER_SCENARIO)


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
    monitors_asked = int(getattr(args, "monitors", None) or 0)
    if monitors_asked < 0 or monitors_asked > 5:
        raise ValueError("--monitors must be within 1..5 (the site has room for five)")
    if monitors_asked and getattr(args, "monitors_only", False):
        return eval_monitors(jobs, monitors_asked, plan_eval(args))
    started = time.perf_counter()
    by_size: dict[int, list[ViewpointEpisode]] = {1: []}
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
            total.bound_checked += ep.bound_checked
            total.bound_wrong += ep.bound_wrong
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
            log(f"eval viewpoint: {name}: {per_episode[name]}")
            by_size[1].append(ep)
        if monitors_asked > 1:
            team_jobs = [
                MonitorsJob(
                    job.scenario, job.episode, setup.with_monitors(n), roi_source, job.max_seconds
                )
                for n in range(2, monitors_asked + 1)
                for job in jobs
            ]
            for ep in run_jobs(
                monitors_episode, team_jobs, workers=DEFAULT_WORKERS, desc="eval monitors"
            ):
                by_size.setdefault(ep.monitors, []).append(ep)
                covered = ep.covered.result()["visible_all_frac"]
                log(
                    f"eval viewpoint: {ep.monitors} monitors, {ep.scenario}/{ep.episode}: {covered}"
                )
    minutes = total.seconds / 60.0
    local = total.local.result()
    bound = total.bound.result()
    ratio = (
        local["visible_all_frac"] / bound["visible_all_frac"]
        if local["visible_all_frac"] is not None and bound["visible_all_frac"]
        else None
    )
    if start_inside:
        log(
            "eval viewpoint: the local robot starts within the safety distance of an object in "
            f"{', '.join(start_inside)}; min_clearance_m counts those from when it stands clear"
        )
    log(f"eval viewpoint: least clearance {total.closest or 'none'}")
    log(f"eval viewpoint: local misses by reason {dict(total.misses)}")
    log(f"eval viewpoint: by class and cause {dict(total.causes.most_common())}")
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
            "prefilter_checked": total.bound_checked,
            "prefilter_wrong": total.bound_wrong,
        },
        "local_over_upper_bound": ratio,
        "episodes": {name: eps for name, eps in plan_eval(args).items()},
        "per_episode": dict(sorted(per_episode.items())),
        **(
            {"monitors": {str(n): monitors_result(eps) for n, eps in sorted(by_size.items())}}
            if monitors_asked
            else {}
        ),
        "wall_s": round(time.perf_counter() - started, 1),
    }


def eval_monitors(
    jobs: Sequence[ViewpointJob], count: int, episodes: dict[str, list[int]]
) -> dict[str, Any]:
    """`--monitors N --monitors-only`: the monitors' figures alone, 1..N monitors on the same
    episodes, each size through `monitors_episode` (no baselines, no bound: a smaller run)."""
    from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr

    started = time.perf_counter()
    team_jobs = [
        MonitorsJob(
            job.scenario, job.episode, job.setup.with_monitors(n), job.roi_source, job.max_seconds
        )
        for job in jobs  # episode by episode, every size of it together: a cut run compares
        for n in range(1, count + 1)
    ]
    by_size: dict[int, list[ViewpointEpisode]] = {}
    with stdout_to_stderr():
        for ep in run_jobs(
            monitors_episode, team_jobs, workers=DEFAULT_WORKERS, desc="eval monitors"
        ):
            by_size.setdefault(ep.monitors, []).append(ep)
            one = monitors_result([ep])
            one.pop("per_episode")
            log(f"eval viewpoint: {ep.monitors} monitors, {ep.scenario}/{ep.episode}: {one}")
    return {
        "roi_source": jobs[0].roi_source if jobs else None,
        "annotator": "task",
        "monitors": {str(n): monitors_result(eps) for n, eps in sorted(by_size.items())},
        "episodes": episodes,
        "wall_s": round(time.perf_counter() - started, 1),
    }


def _short(share: Share) -> dict[str, Any]:
    r = share.result()
    return {
        "visible_all_frac": r["visible_all_frac"],
        "first_3s_visible_all_frac": r["first_3s_visible_all_frac"],
        "frames": r["frames"],
    }
