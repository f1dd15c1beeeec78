"""`team eval roi`: agreement of the wide view's ROI with the reference ROI (DESIGN §9).

P = over all frames, (objects both call in + objects both call out) / all objects seen.
The reference ROI comes from ground truth (agents.worker_sim.reference_roi); the wide
view's from its pipeline, its tracks tied to ground-truth objects by `associate`.
"Seen" in a frame: every object the wide camera shows, every object a track stands for,
and every track that stands for no object (spurious: the reference leaves it out, so it
agrees only when the ROI does too). A frame in which the wide view found no robot has
an empty ROI: its objects count as called out.

`P_truth_inputs` scores the same relations and ROI rule fed the ground truth (true
objects, names, velocities and robot) instead of perception: the method's own ceiling
against this reference, which no perception work can lift.

The ablation (DESIGN §9, the paper's factor study) scores the same frames with each of the
15 non-empty subsets of the four factors: perception and the common-fate latch run once
per frame, the relations and the Otsu split once per subset (`WideViewPipeline.relate`).
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from agents.relations import FACTORS, UNKNOWN, Factor
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewPipeline
from agents.worker_sim.scenario import SCENARIOS
from lab import seeds
from lab.episodes import EpisodeRun, EpisodeStats, TeamSetup, pipeline_factory, team_setup
from lab.match import WIDE, associate_tracks, visible_objects
from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr
from team.messages import NameProbability, RgbdFrame, RobotTrack, SimTruth, TrackedObject

#: Every non-empty subset of the four factors, in FACTORS order within and by size.
FACTOR_SUBSETS: tuple[tuple[Factor, ...], ...] = tuple(
    subset
    for size in range(1, len(FACTORS) + 1)
    for subset in itertools.combinations(FACTORS, size)
)
EPISODES_PER_SCENARIO = 4
QUICK_EPISODES = 1
QUICK_TIME_LIMIT_S = 6.0


def subset_key(factors: Iterable[Factor]) -> str:
    """ "proximity+continuity": the factors in FACTORS order, joined by "+"."""
    kept = set(factors)
    return "+".join(f for f in FACTORS if f in kept)


def roi_agreement(
    members: Iterable[int],
    tracks: Iterable[int],
    association: Mapping[int, int],
    reference: Iterable[int],
    visible: Iterable[int],
) -> tuple[int, int]:
    """(agreeing, seen) objects of one frame; P sums both over frames.

    members: track ids in the wide view's ROI; tracks: all its track ids this frame;
    association: track id -> object id; reference: object ids in the reference ROI;
    visible: object ids the wide camera shows.
    """
    track_ids = set(tracks)
    roi = set(members)
    if not roi <= track_ids:
        raise ValueError(f"ROI members {sorted(roi - track_ids)} are not tracks of the frame")
    in_reference = set(reference)
    called_in = {association[t] for t in roi if t in association}
    objects = set(visible) | {association[t] for t in track_ids if t in association}
    agree = sum(1 for o in objects if (o in in_reference) == (o in called_in))
    spurious = [t for t in track_ids if t not in association]
    agree += sum(1 for t in spurious if t not in roi)
    return agree, len(objects) + len(spurious)


def roi_disagreements(
    members: Iterable[int],
    tracks: Iterable[int],
    association: Mapping[int, int],
    truth: SimTruth,
    visible: Iterable[int],
) -> Counter[str]:
    """Why a frame's ROI differs from the reference, object by object (for the report):
    missed_<role> (the reference has it, the wide view not; role target, carried, other),
    extra (the wide view has an object the reference does not), spurious_in (a track of
    nothing in the ROI), untracked_<role> (the reference has it, no track stands for it)."""
    roi = set(members)
    tracked = {association[t] for t in tracks if t in association}
    called_in = {association[t] for t in roi if t in association}
    reference = set(truth.reference_roi)
    targets, grasped = set(truth.target_ids), set(truth.grasped)
    out: Counter[str] = Counter()
    for o in (set(visible) | tracked) & reference - called_in:
        role = "carried" if o in grasped else "target" if o in targets else "other"
        out[f"{'missed' if o in tracked else 'untracked'}_{role}"] += 1
    out["extra"] += len(called_in - reference)
    out["spurious_in"] += sum(1 for t in roi if t not in association)
    return out


@dataclass(slots=True)
class Agreement:
    agree: int = 0
    seen: int = 0

    def add(self, counts: tuple[int, int]) -> None:
        self.agree += counts[0]
        self.seen += counts[1]

    def merge(self, other: Agreement) -> None:
        self.agree += other.agree
        self.seen += other.seen

    @property
    def P(self) -> float | None:  # noqa: N802 - DESIGN §9's symbol
        return self.agree / self.seen if self.seen else None


@dataclass(frozen=True, slots=True)
class RoiJob:
    scenario: str
    episode: int
    config: WideViewConfig
    time_limit_s: float | None = None
    ablation: bool = True
    setup: TeamSetup | None = None  # None: the default team file


@dataclass(slots=True)
class RoiEpisode:
    scenario: str
    episode: int
    full: Agreement = field(default_factory=Agreement)
    subsets: dict[str, Agreement] = field(default_factory=dict)
    frames: int = 0
    frames_without_roi: int = 0
    disagreements: Counter[str] = field(default_factory=Counter)
    # The same relations and ROI rule fed the ground truth instead of perception.
    truth_inputs: Agreement = field(default_factory=Agreement)
    stats: EpisodeStats | None = None


def roi_episode(job: RoiJob) -> RoiEpisode:
    """Score one episode: P of the pipeline's ROI and of every factor subset's."""
    from agents.situation import SituationConfig

    # The ROI needs no situation model; the sentences are built all the same.
    pipeline = pipeline_factory(job.config, situation=SituationConfig())()
    run = EpisodeRun(
        job.scenario, job.episode, pipeline, setup=job.setup, time_limit_s=job.time_limit_s
    )
    result = RoiEpisode(job.scenario, job.episode)
    subsets = FACTOR_SUBSETS if job.ablation else ()
    for key in map(subset_key, subsets):
        result.subsets[key] = Agreement()
    # its own latch, following the true objects
    on_truth = pipeline_factory(job.config, situation=SituationConfig())()
    for record in run.frames():
        result.frames += 1
        truth = record.truth
        visible = visible_objects(truth)
        reference = truth.reference_roi
        result.truth_inputs.add(_truth_inputs_agreement(on_truth, record.frame, truth, visible))
        if record.output is None:  # rejected frame: the wide view publishes nothing
            result.frames_without_roi += 1
            counts = roi_agreement((), (), {}, reference, visible)
            result.full.add(counts)
            for agreement in result.subsets.values():
                agreement.add(counts)
            continue
        out = record.output
        tracks = [o for o in out.objects.objects if o.source != "local"]
        track_ids = [o.id for o in tracks]
        association = associate_tracks(tracks, truth)
        robot = out.objects.robot
        if out.roi is None or robot is None:
            result.frames_without_roi += 1
            counts = roi_agreement((), track_ids, association, reference, visible)
            result.full.add(counts)
            for agreement in result.subsets.values():
                agreement.add(counts)
            continue
        members = [m.id for m in out.roi.members]
        result.full.add(roi_agreement(members, track_ids, association, reference, visible))
        result.disagreements.update(
            roi_disagreements(members, track_ids, association, truth, visible)
        )
        for subset in subsets:
            _, roi = pipeline.relate(record.frame, tracks, robot, subset)
            result.subsets[subset_key(subset)].add(
                roi_agreement(
                    [m.id for m in roi.members], track_ids, association, reference, visible
                )
            )
    result.stats = run.stats
    return result


def _truth_inputs_agreement(
    pipeline: WideViewPipeline, frame: RgbdFrame, truth: SimTruth, visible: set[int]
) -> tuple[int, int]:
    """Agreement of the ROI the relations pick from the true objects the camera shows
    (their true class, `unknown` for unlearned ones; true positions and velocities) and
    the true robot: what perfect perception would give, the method's own ceiling."""
    objects = [
        TrackedObject(
            id=o.id,
            names=[NameProbability(o.cls if o.learned else UNKNOWN, 1.0)],
            position=o.position,
            velocity=o.velocity,
            size=o.size,
            box=o.boxes.get(WIDE, (0.0, 0.0, 0.0, 0.0)),
        )
        for o in truth.objects
        if o.id in visible
    ]
    x, y, _yaw = truth.robot_pose
    robot = RobotTrack(
        (x, y, 0.0), truth.robot_velocity, truth.robot_boxes.get(WIDE, (0.0, 0.0, 0.0, 0.0)), 1.0
    )
    ids = [o.id for o in objects]
    if not ids:
        return roi_agreement((), (), {}, truth.reference_roi, visible)
    _, roi = pipeline.relate_given(frame, objects, robot)
    members = [m.id for m in roi.members]
    return roi_agreement(members, ids, {i: i for i in ids}, truth.reference_roi, visible)


def plan_eval(
    args: argparse.Namespace, purpose: seeds.SeedRange = seeds.EVAL
) -> dict[str, list[int]]:
    """Scenario -> the episodes `team eval roi` plays (eval range; `team tune` the tune range)."""
    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(SCENARIOS)
    count = getattr(args, "episodes", None) or (
        QUICK_EPISODES if getattr(args, "quick", False) else EPISODES_PER_SCENARIO
    )
    purpose = seeds.evaluation_range(args)
    return {name: purpose.episodes(count, getattr(args, "seed", None)) for name in names}


def eval_roi(args: argparse.Namespace) -> dict[str, Any]:
    """`team eval roi`: P overall, per scenario, and per factor subset, on fresh episodes."""
    quick = bool(getattr(args, "quick", False))
    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(SCENARIOS)
    setup = team_setup(args)
    config = setup.wide
    if getattr(args, "out", None):
        from dataclasses import replace

        config = replace(config, model_dir=str(args.out))
    jobs = [
        RoiJob(name, e, config, QUICK_TIME_LIMIT_S if quick else None, setup=setup)
        for name, episodes in plan_eval(args).items()
        for e in episodes
    ]
    started = time.perf_counter()
    per_scenario: dict[str, Agreement] = {name: Agreement() for name in names}
    overall = Agreement()
    truth_inputs = {name: Agreement() for name in names}
    ablation = {subset_key(s): Agreement() for s in FACTOR_SUBSETS}
    frames = frames_without_roi = 0
    disagreements: Counter[str] = Counter()
    runs: list[EpisodeStats] = []
    with stdout_to_stderr():
        for result in run_jobs(roi_episode, jobs, workers=DEFAULT_WORKERS, desc="eval roi"):
            per_scenario[result.scenario].merge(result.full)
            overall.merge(result.full)
            truth_inputs[result.scenario].merge(result.truth_inputs)
            for key, agreement in result.subsets.items():
                ablation[key].merge(agreement)
            frames += result.frames
            frames_without_roi += result.frames_without_roi
            disagreements.update(result.disagreements)
            if result.stats is not None:
                runs.append(result.stats)
    return {
        "P": overall.P,
        "per_scenario": {name: a.P for name, a in per_scenario.items()},
        "ablation": {key: a.P for key, a in ablation.items()},
        # The relations and ROI rule fed ground truth instead of perception: the part
        # of 1 - P that better perception cannot remove.
        "P_truth_inputs": _total(truth_inputs.values()).P,
        "per_scenario_truth_inputs": {name: a.P for name, a in truth_inputs.items()},
        "frames": frames,
        "frames_without_roi": frames_without_roi,
        "objects_seen": overall.seen,
        # Object-frames behind 1 - P (see roi_disagreements); spurious tracks left out of
        # the ROI agree with the reference and are not listed.
        "disagreements": dict(sorted(disagreements.items())),
        "episodes": {name: sorted(r.episode for r in runs if r.scenario == name) for name in names},
        "episode_wall_s_median": _median([r.wall_s for r in runs]),
        "wall_s": round(time.perf_counter() - started, 1),
    }


def _total(parts: Iterable[Agreement]) -> Agreement:
    total = Agreement()
    for part in parts:
        total.merge(part)
    return total


def _median(values: list[float]) -> float | None:
    import statistics

    return round(statistics.median(values), 2) if values else None
