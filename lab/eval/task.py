"""`team eval task`: the task mode and the close view on fresh episodes (DESIGN §7, §9).

Each episode runs through the one loop (lab.episodes) as the team runs: the wide view's
pipeline estimates the task mode from its own perception (agents.wide_view.task_mode), the
local view's `LocalViewCore` takes the close view from it. Judges observe the ticks:

- `ModeJudge`: every wide frame's estimated mode against the scripted operator's own phase
  (`Tick.operator_phase`, the ground truth the monitors never see). A frame is right when
  the estimate equals the phase at some instant within `TOLERANCE_S` of it (a transition
  within 0.5 s is allowed); the strict share (the phase at the frame itself) is reported
  beside. No estimate (the robot not in view) counts as navigation.
- `ManipulationJudge`: every JUDGE_EVERY-th local camera frame in which the operator
  manipulates (manipulation, grasp, release): whether the main monitor sees the end
  effector (the palm and fingers as one body), what it holds and its target (the object
  it picks, or, holding, where it takes it: the task's destination) all whole (lab.judge,
  link-level masks). The fingers and palm do not count as hiding what they hold; the
  gripper and what it holds do not count as hiding the target (a peg in its hole covers
  the rim: that is the gap to be seen). The same instants are judged from two fixed
  corner cameras (the better of the two) and from a camera 1.5 m behind the robot.
- `CloseMotionJudge`: jerk RMS of the local base while the close view holds (from the
  odometry at the local view's ticks, over each stretch), and the close view's target
  switches while the mode held.

The headline `manipulation_seen_frac` is over peg_in_hole's manipulation frames and
transportation's grasp and release frames (DESIGN §9's manipulation view); every
scenario's own figures are reported beside.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lab.episodes import TeamSetup, Tick, team_setup
from lab.eval.viewpoint import (
    VIEWERS,
    judged_instant,
    log,
    observe_run,
    plan_episodes,
    viewer_images,
)
from lab.judge import VisibilityParams, jerk_rms, why_not_visible
from team.messages import TaskMode

#: s: an estimate matching the operator's phase this near in time counts as right.
TOLERANCE_S = 0.5
EPISODES_PER_SCENARIO = 2
#: The end effector's palm and fingers, judged as one body (no real body has this value).
END_EFFECTOR_BODY = 1 << 30
#: The scenarios and phases the headline manipulation view is judged over.
HEADLINE = {
    "peg_in_hole": (TaskMode.MANIPULATION, TaskMode.GRASP, TaskMode.RELEASE),
    "transportation": (TaskMode.GRASP, TaskMode.RELEASE),
}
#: The scripted operator's verbs that work with the arm (agents.worker_sim.operator).
MANIPULATING_VERBS = frozenset({"pick", "place", "peg"})


@dataclass(slots=True)
class Counts:
    frames: int = 0
    right: int = 0

    def add(self, right: bool) -> None:
        self.frames += 1
        self.right += int(right)

    def merge(self, other: Counts) -> None:
        self.frames += other.frames
        self.right += other.right

    @property
    def share(self) -> float | None:
        return self.right / self.frames if self.frames else None


class ModeJudge:
    """The estimated mode of each wide frame against the operator's phase within 0.5 s."""

    def __init__(self) -> None:
        self.phases: list[tuple[float, TaskMode]] = []  # every control step
        self.estimates: list[tuple[float, TaskMode]] = []  # every wide frame

    def observe(self, tick: Tick) -> None:
        self.phases.append((tick.time, tick.operator_phase))
        record = tick.wide
        if record is None or record.output is None:
            return
        task = record.output.task
        self.estimates.append((tick.time, task.mode if task is not None else TaskMode.NAVIGATION))

    def result(self) -> tuple[Counts, Counts, Counter[str]]:
        """(within the tolerance, strict, confusion "truth->estimate" counts)."""
        tolerant, strict = Counts(), Counts()
        confusion: Counter[str] = Counter()
        times = np.array([t for t, _ in self.phases])
        for t, mode in self.estimates:
            lo, hi = np.searchsorted(times, [t - TOLERANCE_S, t + TOLERANCE_S + 1e-9])
            near = {phase for _, phase in self.phases[lo:hi]}
            now = self.phases[max(int(np.searchsorted(times, t + 1e-9)) - 1, 0)][1]
            tolerant.add(mode in near)
            strict.add(mode is now)
            confusion[f"{now.value}->{mode.value}"] += 1
        return tolerant, strict, confusion


def end_effector_seg(seg: np.ndarray, gripper: tuple[int, ...]) -> np.ndarray:
    """The segmentation with the palm and fingers as the one body END_EFFECTOR_BODY."""
    out = seg.copy()
    out[np.isin(seg, gripper)] = END_EFFECTOR_BODY
    return out


def seen_whole(
    seg: np.ndarray,
    depth: np.ndarray,
    held: list[int],
    target: int | None,
    gripper: tuple[int, ...],
    params: VisibilityParams,
) -> bool:
    """End effector, what it holds and its target all visible and unoccluded in one image."""
    merged = end_effector_seg(seg, gripper)
    if why_not_visible(merged, depth, END_EFFECTOR_BODY, params, not_occluders=held) is not None:
        return False
    for body in held:
        if why_not_visible(seg, depth, body, params, not_occluders=gripper) is not None:
            return False
    if target is not None:
        spared = (*gripper, *held)
        if why_not_visible(seg, depth, target, params, not_occluders=spared) is not None:
            return False
    return True


class ManipulationJudge:
    """Judged local frames while the operator manipulates: everything worked on seen whole,
    by the main monitor and by the two baselines."""

    def __init__(self, visibility: VisibilityParams | None = None) -> None:
        self.visibility = visibility or VisibilityParams()
        self.seen: dict[str, dict[str, Counts]] = {v: {} for v in VIEWERS}  # viewer -> phase
        self.misses: Counter[str] = Counter()

    def observe(self, tick: Tick) -> None:
        phase = tick.operator_phase
        if not phase.manipulating or not judged_instant(tick):
            return
        site, truth = tick.site, tick.truth
        assert truth is not None
        uid_of = {o.id: o.uid for o in site.objects}
        held = [uid_of[i] for i in truth.grasped if i in uid_of]
        targets = site.target_ids()
        # picking: the object picked; holding: where it goes (the task's destination)
        wanted = targets[1] if held and len(targets) > 1 else (targets[0] if targets else None)
        target = uid_of.get(wanted) if wanted is not None and wanted not in truth.grasped else None
        gripper = site.gripper_segments()
        for viewer in VIEWERS:
            images = viewer_images(tick, viewer)
            seen = any(
                seen_whole(i.seg, i.depth, held, target, gripper, self.visibility) for i in images
            )
            self.seen[viewer].setdefault(phase.value, Counts()).add(seen)
            if viewer == "local" and not seen:
                self.misses[phase.value] += 1


class CloseMotionJudge:
    """Jerk of the base while the close view holds, per stretch; its target switches."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.stretches: list[list[tuple[float, float, float]]] = []
        self._current: list[tuple[float, float, float]] | None = None
        self.switches = 0
        self.active_ticks = 0
        self.manipulating_ticks = 0
        self.active_while_manipulating = 0

    def observe(self, tick: Tick) -> None:
        core = tick.local
        if tick.local_tick is None or core is None:
            return
        active = core.close_view.active
        manipulating = tick.operator_phase.manipulating
        self.manipulating_ticks += int(manipulating)
        self.active_while_manipulating += int(manipulating and active)
        if active:
            self.active_ticks += 1
            if self._current is None:
                self._current = []
                self.stretches.append(self._current)
            self._current.append(tick.odometry.velocity)
        else:
            self._current = None
        self.switches = core.close_view.switches

    def jerk(self) -> tuple[float, int]:
        """(sum of squared jerks, their count) over the stretches."""
        total, n = 0.0, 0
        for stretch in self.stretches:
            if len(stretch) >= 3:
                rms = jerk_rms(np.array(stretch), self.dt)
                total += rms * rms * (len(stretch) - 2)
                n += len(stretch) - 2
        return total, n


# --- one episode -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TaskJob:
    scenario: str
    episode: int
    setup: TeamSetup
    max_seconds: float | None = None


@dataclass(slots=True)
class TaskEpisode:
    scenario: str
    episode: int
    mode: Counts = field(default_factory=Counts)
    mode_strict: Counts = field(default_factory=Counts)
    confusion: Counter[str] = field(default_factory=Counter)
    seen: dict[str, dict[str, Counts]] = field(default_factory=dict)
    jerk_sq: float = 0.0
    jerk_n: int = 0
    switches: int = 0
    manipulating_ticks: int = 0
    close_while_manipulating: int = 0
    wall_s: float = 0.0


def task_episode(job: TaskJob) -> TaskEpisode:
    """One episode through the loop, every judge observing its ticks."""
    from agents.local_view.core import LocalViewCore
    from agents.worker_sim.scenario import load_scenario
    from lab.episodes import EpisodeRun
    from lab.eval.viewpoint import load_models

    started = time.perf_counter()
    pipeline, perception = load_models(job.setup, "wide")
    # A plan that never manipulates has no close view to judge: the wide view alone
    # (its mode is still judged), which spares the local camera's renders.
    spec = load_scenario(job.scenario)
    manipulates = any(step.do in MANIPULATING_VERBS for step in spec.operator)
    core = LocalViewCore(job.setup.local, perception) if manipulates else None
    run = EpisodeRun(
        job.scenario,
        job.episode,
        pipeline,
        setup=job.setup,
        local=core,
        time_limit_s=job.max_seconds,
    )
    modes, seen, motion = ModeJudge(), ManipulationJudge(), CloseMotionJudge(job.setup.local.dt)
    observe_run(run, [modes, seen, motion])
    out = TaskEpisode(job.scenario, job.episode)
    out.mode, out.mode_strict, out.confusion = modes.result()
    out.seen = seen.seen
    out.jerk_sq, out.jerk_n = motion.jerk()
    out.switches = motion.switches
    out.manipulating_ticks = motion.manipulating_ticks
    out.close_while_manipulating = motion.active_while_manipulating
    out.wall_s = time.perf_counter() - started
    return out


# --- the entry point ---------------------------------------------------------------------


def plan_eval(args: argparse.Namespace) -> dict[str, list[int]]:
    """Scenario -> the episodes `team eval task` plays (the eval range)."""
    return plan_episodes(args, EPISODES_PER_SCENARIO)


def _seen_share(
    seen: dict[str, dict[str, Counts]], viewer: str, phases: tuple[TaskMode, ...]
) -> Counts:
    counts = Counts()
    for phase in phases:
        counts.merge(seen.get(viewer, {}).get(phase.value, Counts()))
    return counts


def eval_task(args: argparse.Namespace) -> dict[str, Any]:
    """`team eval task [--scenario NAME] [--seed N] [--episodes N] [--quick]`."""
    from lab.eval.viewpoint import check_models
    from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr

    setup = team_setup(args)
    check_models(setup, "wide")
    quick = bool(getattr(args, "quick", False))
    jobs = [
        TaskJob(name, e, setup, 20.0 if quick else None)
        for name, episodes in plan_eval(args).items()
        for e in episodes
    ]
    started = time.perf_counter()
    mode: dict[str, Counts] = {}
    strict: dict[str, Counts] = {}
    confusion: Counter[str] = Counter()
    seen: dict[str, dict[str, dict[str, Counts]]] = {}  # scenario -> viewer -> phase
    jerk_sq, jerk_n, switches, manipulating, close = 0.0, 0, 0, 0, 0
    per_episode: dict[str, dict[str, Any]] = {}
    with stdout_to_stderr():
        for ep in run_jobs(task_episode, jobs, workers=DEFAULT_WORKERS, desc="eval task"):
            mode.setdefault(ep.scenario, Counts()).merge(ep.mode)
            strict.setdefault(ep.scenario, Counts()).merge(ep.mode_strict)
            confusion.update(ep.confusion)
            by_viewer = seen.setdefault(ep.scenario, {v: {} for v in VIEWERS})
            for viewer, phases in ep.seen.items():
                for phase, counts in phases.items():
                    by_viewer[viewer].setdefault(phase, Counts()).merge(counts)
            jerk_sq += ep.jerk_sq
            jerk_n += ep.jerk_n
            switches += ep.switches
            manipulating += ep.manipulating_ticks
            close += ep.close_while_manipulating
            name = f"{ep.scenario}/{ep.episode}"
            per_episode[name] = {
                "mode_accuracy": ep.mode.share,
                "manipulation_seen_frac": _seen_share(
                    ep.seen, "local", HEADLINE.get(ep.scenario, tuple(TaskMode))
                ).share,
                "close_view_switches": ep.switches,
                "wall_s": round(ep.wall_s, 1),
            }
            log(f"eval task: {name}: {per_episode[name]}")
    all_modes, all_strict = Counts(), Counts()
    for counts in mode.values():
        all_modes.merge(counts)
    for counts in strict.values():
        all_strict.merge(counts)

    def manipulation(viewer: str) -> dict[str, Any]:
        headline = Counts()
        out: dict[str, Any] = {}
        manipulating_modes = (TaskMode.MANIPULATION, TaskMode.GRASP, TaskMode.RELEASE)
        for scenario, by_viewer in sorted(seen.items()):
            counts = _seen_share(by_viewer, viewer, manipulating_modes)
            out[scenario] = counts.share
            out[f"{scenario}_frames"] = counts.frames
            for phase in manipulating_modes:
                c = by_viewer.get(viewer, {}).get(phase.value)
                if c is not None and c.frames:
                    out[f"{scenario}_{phase.value}"] = c.share
            if scenario in HEADLINE:
                headline.merge(_seen_share(by_viewer, viewer, HEADLINE[scenario]))
        return {"manipulation_seen_frac": headline.share, "frames": headline.frames, **out}

    local = manipulation("local")
    return {
        "tolerance_s": TOLERANCE_S,
        "mode_accuracy": {"all": all_modes.share, **{s: c.share for s, c in sorted(mode.items())}},
        "mode_accuracy_strict": {
            "all": all_strict.share,
            **{s: c.share for s, c in sorted(strict.items())},
        },
        "mode_frames": all_modes.frames,
        "confusion": dict(sorted(confusion.items())),
        "manipulation_seen_frac": local.pop("manipulation_seen_frac"),
        "manipulation_seen": local,
        "fixed_corners": manipulation("fixed_corners"),
        "follow_behind": manipulation("follow_behind"),
        "close_view": {
            "jerk_rms": math.sqrt(jerk_sq / jerk_n) if jerk_n else None,
            "switches": switches,
            "active_share_of_manipulation": close / manipulating if manipulating else None,
        },
        "episodes": plan_eval(args),
        "per_episode": dict(sorted(per_episode.items())),
        "wall_s": round(time.perf_counter() - started, 1),
    }
