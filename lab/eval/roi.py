"""`team eval roi`: the wide view's ROI against the reference panel (DESIGN §8, §9).

P per annotator is the paper's Eq. 15 over the true objects the wide camera sees (>= 20
pixels) in each frame: (objects both call in + objects both call out) / objects seen, summed
over frames. The system calls an object in when a member of its ROI is the track that stands
for it (lab.match); a true object the system missed (no track) is out for the system. False
tracks are not objects of Eq. 15: a ROI member that stands for no true object is counted
apart, as false ROI members per frame. A frame in which the wide view found no robot (or
perception rejected it) has an empty ROI. The headline `P` is the mean of the panel's three
P values (`near`, `task`, `plan`); every annotator's comes from ground truth alone
(agents.worker_sim.reference_roi).

`P_truth_inputs` scores the same relations and ROI rule fed the ground truth (true
objects, names, velocities and robot) instead of perception: the method's own ceiling
against this reference, which no perception work can lift.

The ablation (DESIGN §9, the paper's factor study) scores the same frames with each of the
15 non-empty subsets of the default (team) model's four factors, and `paper.ablation` with
each subset of the paper's: perception, the common-fate latch and the robot's motion
estimate run once per frame, the relations and the ROI rule once per subset
(`WideViewPipeline.relate`); each subset's P is the panel's mean, as the headline.
`paper` scores the paper's model (DESIGN §5 exactly, Otsu) on the same frames, through
perception and fed ground truth. `member_changes_per_s`: ROI members in plus out per second
of sim time (flicker), of the default model and of `paper`.
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from agents.relations import FACTORS, UNKNOWN, Factor
from agents.relations.team import TEAM_FACTORS
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewOutput, WideViewPipeline
from agents.worker_sim.reference_roi import ANNOTATORS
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


def subset_key(factors: Iterable[str], order: Iterable[str] = FACTORS) -> str:
    """ "proximity+continuity": the factors in FACTORS (or `order`) order, joined by "+"."""
    kept = set(factors)
    return "+".join(f for f in order if f in kept)


@dataclass(slots=True)
class MemberChanges:
    """ROI members in plus out between consecutive frames, over sim time."""

    changes: int = 0
    seconds: float = 0.0
    _last: frozenset[int] | None = None
    _stamp: float | None = None

    def add(self, stamp: float, members: Iterable[int]) -> None:
        now = frozenset(members)
        if self._last is not None and self._stamp is not None:
            self.changes += len(now ^ self._last)
            self.seconds += max(0.0, stamp - self._stamp)
        self._last, self._stamp = now, stamp

    def merge(self, other: MemberChanges) -> None:
        self.changes += other.changes
        self.seconds += other.seconds

    @property
    def per_s(self) -> float | None:
        return round(self.changes / self.seconds, 3) if self.seconds > 0 else None


def roi_agreement(
    members: Iterable[int],
    association: Mapping[int, int],
    reference: Iterable[int],
    visible: Iterable[int],
) -> tuple[int, int, int]:
    """(agreeing objects, objects seen, false members) of one frame, Eq. 15; P sums the
    first two over frames.

    members: track ids in the wide view's ROI; association: track id -> the true object it
    stands for; reference: one annotator's object ids; visible: the true objects the wide
    camera shows. A member that stands for no object is a false member, outside Eq. 15.
    """
    roi = set(members)
    in_reference = set(reference)
    called_in = {association[t] for t in roi if t in association}
    objects = set(visible)
    agree = sum(1 for o in objects if (o in in_reference) == (o in called_in))
    false_members = sum(1 for t in roi if t not in association)
    return agree, len(objects), false_members


def roi_disagreements(
    members: Iterable[int],
    association: Mapping[int, int],
    truth: SimTruth,
    visible: Iterable[int],
) -> Counter[str]:
    """Why a frame's ROI differs from the `task` annotator's, object by object (stderr):
    missed_<role> (the reference has it, the wide view not; role target, carried, other),
    extra (the wide view has an object the reference does not), spurious_in (a track of
    nothing in the ROI), untracked_<role> (the reference has it, no track stands for it)."""
    roi = set(members)
    tracked = set(association.values())
    called_in = {association[t] for t in roi if t in association}
    reference = set(panel_of(truth)["task"])
    targets, grasped = set(truth.target_ids), set(truth.grasped)
    out: Counter[str] = Counter()
    for o in set(visible) & reference - called_in:
        role = "carried" if o in grasped else "target" if o in targets else "other"
        out[f"{'missed' if o in tracked else 'untracked'}_{role}"] += 1
    out["extra"] += len(called_in - reference)
    out["spurious_in"] += sum(1 for t in roi if t not in association)
    return out


@dataclass(slots=True)
class Agreement:
    agree: int = 0
    seen: int = 0

    def add(self, counts: tuple[int, int, int]) -> None:
        self.agree += counts[0]
        self.seen += counts[1]

    def merge(self, other: Agreement) -> None:
        self.agree += other.agree
        self.seen += other.seen

    @property
    def P(self) -> float | None:  # noqa: N802 - DESIGN §9's symbol
        return self.agree / self.seen if self.seen else None


@dataclass(slots=True)
class PanelAgreement:
    """Eq. 15 against each annotator of the panel, and the false ROI members."""

    by_annotator: dict[str, Agreement] = field(
        default_factory=lambda: {a: Agreement() for a in ANNOTATORS}
    )
    false_members: int = 0
    frames: int = 0

    def add(
        self,
        members: Iterable[int],
        association: Mapping[int, int],
        truth: SimTruth,
        visible: Iterable[int],
    ) -> None:
        members, visible = list(members), set(visible)
        false_members = 0
        for name, agreement in self.by_annotator.items():
            counts = roi_agreement(members, association, panel_of(truth)[name], visible)
            agreement.add(counts)
            false_members = counts[2]
        self.false_members += false_members
        self.frames += 1

    def merge(self, other: PanelAgreement) -> None:
        for name, agreement in self.by_annotator.items():
            agreement.merge(other.by_annotator[name])
        self.false_members += other.false_members
        self.frames += other.frames

    @property
    def P(self) -> float | None:  # noqa: N802 - DESIGN §8's headline: the panel's mean
        values = [a.P for a in self.by_annotator.values()]
        known = [v for v in values if v is not None]
        return sum(known) / len(known) if known and len(known) == len(values) else None

    def P_by_annotator(self) -> dict[str, float | None]:  # noqa: N802
        return {name: a.P for name, a in self.by_annotator.items()}


def panel_of(truth: SimTruth) -> dict[str, list[int]]:
    """The panel of a frame; a truth without one (an old recording) has `task` only."""
    if truth.reference_panel:
        return truth.reference_panel
    return dict.fromkeys(ANNOTATORS, list(truth.reference_roi))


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
    full: PanelAgreement = field(default_factory=PanelAgreement)
    subsets: dict[str, PanelAgreement] = field(default_factory=dict)
    frames: int = 0
    frames_without_roi: int = 0
    disagreements: Counter[str] = field(default_factory=Counter)
    # The same relations and ROI rule fed the ground truth instead of perception.
    truth_inputs: PanelAgreement = field(default_factory=PanelAgreement)
    # The paper's model on the same frames: through perception, fed ground truth, ablated.
    paper: PanelAgreement = field(default_factory=PanelAgreement)
    paper_truth_inputs: PanelAgreement = field(default_factory=PanelAgreement)
    paper_subsets: dict[str, PanelAgreement] = field(default_factory=dict)
    changes: MemberChanges = field(default_factory=MemberChanges)
    paper_changes: MemberChanges = field(default_factory=MemberChanges)
    stats: EpisodeStats | None = None


def roi_episode(job: RoiJob) -> RoiEpisode:
    """Score one episode: P of the pipeline's ROI and of every factor subset's."""
    from agents.situation import SituationConfig

    # The ROI needs no situation model; the sentences are built all the same.
    pipeline = pipeline_factory(job.config, situation=SituationConfig())()
    run = EpisodeRun(
        job.scenario, job.episode, pipeline, setup=job.setup, time_limit_s=job.time_limit_s
    )
    # its own latch, following the true objects
    on_truth = pipeline_factory(job.config, situation=SituationConfig())()
    result = score_frames(
        pipeline, run.frames(), job.scenario, job.episode, ablation=job.ablation, on_truth=on_truth
    )
    result.stats = run.stats
    return result


class ScoredRecord(Protocol):
    """What the scoring reads of a frame (lab.episodes.FrameRecord, or a replayed one)."""

    @property
    def frame(self) -> RgbdFrame: ...
    @property
    def truth(self) -> SimTruth: ...
    @property
    def output(self) -> WideViewOutput | None: ...


def score_frames(
    pipeline: WideViewPipeline,
    records: Iterable[ScoredRecord],
    scenario: str,
    episode: int,
    *,
    ablation: bool = False,
    on_truth: WideViewPipeline | None = None,
) -> RoiEpisode:
    """Eq. 15 of each frame of one episode, of `pipeline`'s ROI (the frames it processed),
    of the paper's model on the same tracks, and, when asked, of every factor subset of both
    (`ablation`) and of the relations fed ground truth (`on_truth`, a pipeline of its own)."""
    result = RoiEpisode(scenario, episode)
    team_order = pipeline.model_factors()
    subsets = _subsets(team_order) if ablation else []
    paper_subsets = FACTOR_SUBSETS if ablation else ()
    for subset in subsets:
        result.subsets[subset_key(subset, team_order)] = PanelAgreement()
    for key in map(subset_key, paper_subsets):
        result.paper_subsets[key] = PanelAgreement()
    for record in records:
        result.frames += 1
        truth = record.truth
        visible = visible_objects(truth)
        if on_truth is not None:
            _truth_inputs_agreement(
                on_truth,
                record.frame,
                truth,
                visible,
                result.truth_inputs,
                result.paper_truth_inputs,
            )
        out = record.output
        tracks = [o for o in out.objects.objects if o.source != "local"] if out else []
        association = associate_tracks(tracks, truth)
        robot = out.objects.robot if out else None
        if out is None or out.roi is None or robot is None:
            # rejected, or no robot in view: the wide view publishes no ROI
            result.frames_without_roi += 1
            for agreement in (
                result.full,
                result.paper,
                *result.subsets.values(),
                *result.paper_subsets.values(),
            ):
                agreement.add((), association, truth, visible)
            result.changes.add(truth.stamp, ())
            result.paper_changes.add(truth.stamp, ())
            continue
        members = [m.id for m in out.roi.members]
        result.full.add(members, association, truth, visible)
        result.changes.add(truth.stamp, members)
        result.disagreements.update(roi_disagreements(members, association, truth, visible))
        _, paper_roi = pipeline.relate(record.frame, tracks, robot, FACTORS, "paper")
        paper_members = [m.id for m in paper_roi.members]
        result.paper.add(paper_members, association, truth, visible)
        result.paper_changes.add(truth.stamp, paper_members)
        for subset in subsets:
            _, roi = pipeline.relate(record.frame, tracks, robot, subset)
            result.subsets[subset_key(subset, team_order)].add(
                [m.id for m in roi.members], association, truth, visible
            )
        for paper_subset in paper_subsets:
            _, roi = pipeline.relate(record.frame, tracks, robot, paper_subset, "paper")
            result.paper_subsets[subset_key(paper_subset)].add(
                [m.id for m in roi.members], association, truth, visible
            )
    return result


def _truth_inputs_agreement(
    pipeline: WideViewPipeline,
    frame: RgbdFrame,
    truth: SimTruth,
    visible: set[int],
    into: PanelAgreement,
    paper_into: PanelAgreement | None = None,
) -> None:
    """Agreement of the ROI the relations pick from the true objects the camera shows
    (their true class, `unknown` for unlearned ones; true positions and velocities) and
    the true robot: what perfect perception would give, the method's own ceiling.
    `paper_into`: the same for the paper's model (DESIGN §5) on the same inputs."""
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
        into.add((), {}, truth, visible)
        if paper_into is not None:
            paper_into.add((), {}, truth, visible)
        return
    _, roi = pipeline.relate_given(frame, objects, robot)
    into.add([m.id for m in roi.members], {i: i for i in ids}, truth, visible)
    if paper_into is not None:
        _, paper_roi = pipeline.relate(frame, objects, robot, FACTORS, "paper")
        paper_into.add([m.id for m in paper_roi.members], {i: i for i in ids}, truth, visible)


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
    """`team eval roi`: P overall, per scenario, and per factor subset, on fresh episodes
    (`team tune roi --grid`: a search over the relation settings, lab.eval.roi_tune)."""
    if getattr(args, "grid", None):
        from lab.eval.roi_tune import tune_roi_grid

        return tune_roi_grid(args)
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
    per_scenario = {name: PanelAgreement() for name in names}
    paper_per_scenario = {name: PanelAgreement() for name in names}
    changes_per_scenario = {name: MemberChanges() for name in names}
    overall = PanelAgreement()
    truth_inputs = PanelAgreement()
    paper, paper_truth_inputs = PanelAgreement(), PanelAgreement()
    changes, paper_changes = MemberChanges(), MemberChanges()
    team_order = TEAM_FACTORS if config.relations.model == "team" else FACTORS
    ablation = {subset_key(s, team_order): PanelAgreement() for s in _subsets(team_order)}
    paper_ablation = {subset_key(s): PanelAgreement() for s in FACTOR_SUBSETS}
    frames = frames_without_roi = 0
    disagreements: Counter[str] = Counter()
    runs: list[EpisodeStats] = []
    with stdout_to_stderr():
        for result in run_jobs(roi_episode, jobs, workers=DEFAULT_WORKERS, desc="eval roi"):
            per_scenario[result.scenario].merge(result.full)
            overall.merge(result.full)
            truth_inputs.merge(result.truth_inputs)
            for key, agreement in result.subsets.items():
                ablation[key].merge(agreement)
            for key, agreement in result.paper_subsets.items():
                paper_ablation[key].merge(agreement)
            paper.merge(result.paper)
            paper_per_scenario[result.scenario].merge(result.paper)
            paper_truth_inputs.merge(result.paper_truth_inputs)
            changes.merge(result.changes)
            paper_changes.merge(result.paper_changes)
            changes_per_scenario[result.scenario].merge(result.changes)
            frames += result.frames
            frames_without_roi += result.frames_without_roi
            disagreements.update(result.disagreements)
            if result.stats is not None:
                runs.append(result.stats)
    out: dict[str, Any] = {
        "P": overall.P,
        "P_by_annotator": overall.P_by_annotator(),
        "false_members_per_frame": overall.false_members / overall.frames
        if overall.frames
        else None,
        "per_scenario": {
            name: {
                "P": a.P,
                "P_by_annotator": a.P_by_annotator(),
                "paper_P": paper_per_scenario[name].P,
                "member_changes_per_s": changes_per_scenario[name].per_s,
            }
            for name, a in per_scenario.items()
        },
        "model": config.relations.model,
        "ablation": {key: a.P for key, a in ablation.items()},
        "member_changes_per_s": changes.per_s,
        # The paper's own model: its four factors and Otsu, nothing added (DESIGN §5).
        "paper": {
            "P": paper.P,
            "P_by_annotator": paper.P_by_annotator(),
            "P_truth_inputs": paper_truth_inputs.P,
            "P_truth_inputs_by_annotator": paper_truth_inputs.P_by_annotator(),
            "member_changes_per_s": paper_changes.per_s,
            "ablation": {key: a.P for key, a in paper_ablation.items()},
        },
        "P_paper_model": paper.P,
        # The relations and ROI rule fed ground truth instead of perception: the part
        # of 1 - P that better perception cannot remove.
        "P_truth_inputs": truth_inputs.P,
        "P_truth_inputs_by_annotator": truth_inputs.P_by_annotator(),
        "frames": frames,
        "frames_without_roi": frames_without_roi,
        "objects_seen": overall.by_annotator["task"].seen,
        # Object-frames behind 1 - P against the task annotator (see roi_disagreements).
        "disagreements": dict(sorted(disagreements.items())),
        "episodes": {name: sorted(r.episode for r in runs if r.scenario == name) for name in names},
        "episode_wall_s_median": _median([r.wall_s for r in runs]),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    if getattr(args, "report", None):
        import sys
        from pathlib import Path

        command = " ".join(["team", *sys.argv[1:]])  # as it was typed
        Path(args.report).write_text(report_roi(out, command))
    return out


def report_roi(result: Mapping[str, Any], command: str = "team eval roi --json") -> str:
    """The figures of one `team eval roi` result as Markdown (`--report FILE.md`): both
    models through perception and fed ground truth, per scenario, and both ablations."""

    def f(value: Any) -> str:
        return "—" if value is None else f"{value:.3f}"

    def row(name: str, r: Mapping[str, Any], truth: Any, changes: Any, false: Any) -> str:
        by = r["P_by_annotator"]
        cells = [f(r["P"]), f(by["near"]), f(by["task"]), f(by["plan"]), f(truth)]
        return f"| {name} | " + " | ".join([*cells, f(false), f(changes)]) + " |"

    paper = result["paper"]
    episodes = result["episodes"]
    count = sum(len(e) for e in episodes.values())
    first = next((e[0] for e in episodes.values() if e), None)
    where = seeds.range_of(first) if first is not None else None
    range_name = where.name if where is not None else "no"
    lines = [
        f"# ROI agreement P (`{command}`)",
        "",
        f"{count} {range_name} episodes ({', '.join(f'{k} {v}' for k, v in episodes.items())}), "
        f"{result['frames']} frames, through perception unless said. Written by "
        "lab.eval.roi.report_roi from the evaluation's own result.",
        "",
        "| model | P (mean) | near | task | plan | P fed ground truth | false members / frame "
        "| member changes / s |",
        "|---|---|---|---|---|---|---|---|",
        row(
            f"{result['model']} (default)",
            result,
            result["P_truth_inputs"],
            result["member_changes_per_s"],
            result["false_members_per_frame"],
        ),
        row("paper", paper, paper["P_truth_inputs"], paper["member_changes_per_s"], None),
        "",
        "| scenario | default P | near / task / plan | paper P | member changes / s |",
        "|---|---|---|---|---|",
    ]
    for name, r in result["per_scenario"].items():
        by = " / ".join(f(r["P_by_annotator"][a]) for a in ANNOTATORS)
        lines.append(
            f"| {name} | {f(r['P'])} | {by} | {f(r['paper_P'])} | {f(r['member_changes_per_s'])} |"
        )
    for title, table in (("default model", result["ablation"]), ("paper", paper["ablation"])):
        lines += ["", f"Ablation, {title} (P, the panel's mean, per factor subset):", ""]
        lines += ["| factors | P |", "|---|---|"]
        lines += [f"| {key} | {f(value)} |" for key, value in table.items()]
    return "\n".join(lines) + "\n"


def _subsets(order: tuple[str, ...]) -> list[tuple[str, ...]]:
    return [c for size in range(1, len(order) + 1) for c in itertools.combinations(order, size)]


def _median(values: list[float]) -> float | None:
    import statistics

    return round(statistics.median(values), 2) if values else None
