"""`team train situation` and `team eval situation` (DESIGN §6, §9).

Training: scripted episodes of the single-situation scenarios, each run through the wide
view's own pipeline (built without a situation model, so only its SituationTracker writes
documents). Every `DOCUMENT_STRIDE`-th frame, each track within `NEAR_ROBOT_M` of the robot
(the pipeline's own distance) that stands for a ground-truth object gives one labelled
document: what the robot does relative to that object.

- Transportation and avoidance episodes label every such object with their situation.
- Collision episodes: the object the robot hits (first contact in the ground truth) is
  "collision" in every frame whose newest sentence has the robot moving: from its set-off
  (DESIGN §6 scores a collision episode's frames from the first motion) through the contact
  and the push after it. Documents of a standing robot are left out: they read as every
  standing robot's, and labelled collision they turned a standing robot red in transport
  (since a document holds only the sentences since the robot last set off or stopped, a
  moving one holds no standing words). The objects it passes are avoidance; after the
  first contact they are left out.
- Tracks that stand for no object are left out (no identity, no label).
- Balance, then a seeded shuffle: collision documents are few and short-worded (a few
  seconds per episode against tens of seconds of transport), so each situation's documents
  are repeated to about the token count of the largest. Without it LDA's collision topic
  drifted to whatever frequent words co-occur (standing, approaching a pick) and the tie to
  the labels named the wrong thing collision. The shuffle: see train_situation.

Then `train_situation_model` (K = 3, α 0.5, η 0.1), a held-out score on fresh episodes, and
the model with its card in models/situation/. The held-out score re-assesses the held-out
episodes' documents with the trained model through `assess_frame`, the very call the
pipeline makes: the documents do not depend on the model, so this gives the numbers the
pipeline would, without a second simulation.

Evaluation: fresh episodes (the eval range of lab.seeds) through the pipeline with the model
loaded as the wide view loads it. A frame's situation is that of its ROI: the mean θ of the
ROI members (the per-object θ of P/wide/situation, the members of P/wide/roi; assess_frame's ROI
weighting). The E-weighted mean over every object (FrameAssessment.theta) is reported
beside it: there the bystanders of a collision outvote the obstacle. CR and AP per
situation over the situation frames (DESIGN §6: from the robot's first motion; a frame with
no θ is a miss with θ = 0); the standing frames before it as the share that is green; the
warning's lead before the first contact in collision episodes, on the learned and the
unlearned site; the share of red frames in transportation.
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from agents.situation import (
    RED_THRESHOLD,
    SITUATIONS,
    CollisionWarning,
    FrameAssessment,
    Level,
    ObjectDocument,
    Situation,
    SituationConfig,
    SituationModel,
    collision_warning,
    frame_theta,
    red_fraction,
    situation_scores,
    train_situation_model,
    warned_fraction,
)
from agents.situation.sentence import APPROACH_SLOW
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import resolve_model_dir
from agents.worker_sim.scenario import load_scenario
from lab import seeds
from lab.episodes import EpisodeRun, EpisodeStats, TeamSetup, pipeline_factory, team_setup
from lab.eval.situation_replay import (
    EpisodeRecording,
    RecordJob,
    recordings,
    replay,
    scenario_objects,
)
from lab.match import associate_tracks
from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr

#: The single-situation scenarios; each one's label is its own `scenario.situation`
#: (peg_in_hole is a transportation when its file says so).
SITUATION_SCENARIOS = ("transportation", "avoidance", "collision", "peg_in_hole")
#: The evaluation adds the site of unlearned obstacles (a collision): DESIGN §9 asks for the
#: warning on learned and unlearned sites.
EVAL_SCENARIOS = (*SITUATION_SCENARIOS, "unlearned")
LEARNED_COLLISION_SITES = ("collision",)
NEAR_ROBOT_M = 2.0  # the situation package's guidance: objects near the robot
DOCUMENT_STRIDE = 2  # adjacent frames give near-identical documents
TRAIN_EPISODES_PER_SITUATION = 20  # DESIGN §6: at least 20 per situation
HELD_OUT_EPISODES_PER_SCENARIO = 5
EVAL_EPISODES_PER_SCENARIO = 10
QUICK_TIME_LIMIT_S = 12.0
LDA_ALPHA = 0.5  # DESIGN §6
LDA_ETA = 0.1
# η per topic from the labelled documents' word frequencies (see train_situation_model):
# held, the topics stay the situations' word distributions instead of drifting in EM
LDA_ETA_FROM_LABELS = 1e6
LDA_PASSES = 3
MIN_LEAD_S = 1.0  # DESIGN §9: red at least 1 s before contact
DEFAULT_OUT = "models/situation"
DEFAULT_RECORDINGS = "runs/situation-recordings"


# --- what an episode gives -----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ObjectDoc:
    track_id: int
    truth_id: int | None  # the ground-truth object the track stands for, if any
    distance: float  # the pipeline's robot-object distance (m), its sentence's median
    document: ObjectDocument


@dataclass(frozen=True, slots=True)
class FrameDocs:
    index: int
    stamp: float
    objects: tuple[ObjectDoc, ...]
    roi: frozenset[int] = frozenset()  # track ids of the frame's ROI members


@dataclass(slots=True)
class EpisodeDocuments:
    scenario: str
    episode: int
    situation: Situation
    target_id: int | None  # the task's target (the obstacle of a collision scenario)
    first_contact: dict[int, float]
    frames: list[FrameDocs] = field(default_factory=list)
    frames_total: int = 0  # every frame of the episode, described or not


def _target_id(scenario: str) -> int | None:
    return scenario_objects(scenario)[1]


def episode_documents(
    recording: EpisodeRecording,
    config: SituationConfig,
    *,
    stride: int = DOCUMENT_STRIDE,
    max_distance_m: float | None = NEAR_ROBOT_M,
) -> EpisodeDocuments:
    """A recorded episode's documents as the pipeline built them with `config`: every
    `stride`-th frame, the objects within `max_distance_m` of the robot (None: all)."""
    result = EpisodeDocuments(
        scenario=recording.scenario,
        episode=recording.episode,
        situation=recording.situation,
        target_id=recording.target_id,
        first_contact=dict(recording.first_contact),
        frames_total=len(recording.frames),
    )
    for frame in replay(recording, config):
        if frame.index % stride or not frame.objects:
            continue
        kept = tuple(
            ObjectDoc(o.track_id, o.truth_id, o.document.sentence.distance, o.document)
            for o in frame.objects
            if max_distance_m is None or o.document.sentence.distance <= max_distance_m
        )
        if kept:
            result.frames.append(FrameDocs(frame.index, frame.stamp, kept, frame.roi))
    return result


def replayed_situation(recording: EpisodeRecording, model: SituationModel) -> EpisodeSituation:
    """A recorded episode as the pipeline with `model` assessed it (see situation_replay)."""
    result = EpisodeSituation(
        recording.scenario,
        recording.episode,
        recording.situation,
        recording.target_id,
        dict(recording.first_contact),
        motion_started=recording.motion_started,
        object_names=dict(recording.object_names),
    )
    for frame in replay(recording, model.config, model):
        result.frames.append(
            FrameSituation(
                frame.stamp,
                frame.theta,
                frame.level,
                frame.theta_all,
                frame.red,
                frame.theta_roi_mean,
            )
        )
    return result


def hit_object(first_contact: Mapping[int, float], target_id: int | None) -> int | None:
    """The object a collision episode hits: its target if touched, else the first touched."""
    if target_id is not None and target_id in first_contact:
        return target_id
    if not first_contact:
        return None
    return min(first_contact, key=lambda i: (first_contact[i], i))


#: Label the hit object collision only on a collision course (below) before the contact.
COLLISION_COURSE_ONLY = True


def on_collision_course(tokens: Sequence[str]) -> bool:
    """Every approach in the document has a short time to contact (no `approach_slow_*`):
    the robot drives at the object too fast to stop, not as it comes to what it handles."""
    return not any(t.startswith(APPROACH_SLOW) for t in tokens)


def labelled_documents(
    episode: EpisodeDocuments, *, max_distance_m: float = NEAR_ROBOT_M
) -> list[tuple[tuple[str, ...], Situation]]:
    """The episode's training documents, labelled by what the robot does to each object.

    See the module docstring. A collision episode without any contact gives nothing: the
    scripted collision did not happen, and its obstacle would be labelled wrongly.
    """
    label = episode.situation
    hit: int | None = None
    contact = math.inf
    if label is Situation.COLLISION:
        hit = hit_object(episode.first_contact, episode.target_id)
        if hit is None:
            return []
        contact = episode.first_contact[hit]
    out: list[tuple[tuple[str, ...], Situation]] = []
    for frame in episode.frames:
        after_contact = frame.stamp > contact
        for obj in frame.objects:
            tokens = obj.document.tokens
            if obj.truth_id is None or obj.distance > max_distance_m or not tokens:
                continue
            own = label
            if label is Situation.COLLISION and obj.truth_id != hit:
                if after_contact:
                    continue
                own = Situation.AVOIDANCE
            elif label is Situation.COLLISION and not (
                obj.document.sentence.robot_moving
                and (not COLLISION_COURSE_ONLY or on_collision_course(tokens))
            ):
                continue
            out.append((tokens, own))
    return out


def balance_documents(
    docs: Sequence[tuple[tuple[str, ...], Situation]],
) -> tuple[list[tuple[tuple[str, ...], Situation]], dict[str, int]]:
    """Repeat each situation's documents so its token count comes near the largest one's;
    returns the documents and the repeat factor of each situation (see the docstring)."""
    tokens = {s: sum(len(t) for t, label in docs if label is s) for s in SITUATIONS}
    largest = max(tokens.values())
    factors = {s: max(1, round(largest / tokens[s])) if tokens[s] else 1 for s in SITUATIONS}
    out = [doc for doc in docs for _ in range(factors[doc[1]])]
    return out, {s.value: factors[s] for s in SITUATIONS}


# --- scores ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class FrameSituation:
    stamp: float
    theta: dict[Situation, float] | None  # the frame's θ: the mean over its ROI members
    level: Level  # the frame's warning level; stale when the wide view gave no warning
    theta_all: dict[Situation, float] | None = None  # E-weighted over every object
    # ground-truth ids of the objects red in the frame's warning, most dangerous first
    red: tuple[int, ...] = ()
    theta_roi_mean: dict[Situation, float] | None = None  # the mean over the ROI members


def lead_theta(
    assessment: FrameAssessment, members: Iterable[int]
) -> dict[Situation, float] | None:
    """The frame's situation: that of the ROI member the robot relates to most (largest E,
    DESIGN §5; ties to the lower id). What the robot does to the obstacle it drives at is the
    frame's situation, whatever it does to the bystanders beside it, which a mean over the
    ROI let outvote the obstacle. Without a member with a document, every object competes.
    None for a frame without objects."""
    roi = set(members)
    candidates = [o for i, o in assessment.objects.items() if i in roi] or list(
        assessment.objects.values()
    )
    if not candidates:
        return None
    lead = max(candidates, key=lambda o: (o.relation_value, -o.object_id))
    return dict(lead.theta)


def roi_theta(assessment: FrameAssessment, members: Iterable[int]) -> dict[Situation, float] | None:
    """The frame's situation as that of its ROI: the mean θ of the members (assess_frame's
    ROI weighting, DESIGN §5's ROI being the objects that take part in what the robot does).
    A frame whose ROI has no document falls back to the plain mean over its objects."""
    roi = set(members)
    return frame_theta(
        (o.theta, 1.0 if object_id in roi else 0.0) for object_id, o in assessment.objects.items()
    )


@dataclass(slots=True)
class EpisodeSituation:
    scenario: str
    episode: int
    situation: Situation
    target_id: int | None
    first_contact: dict[int, float]
    frames: list[FrameSituation] = field(default_factory=list)
    stats: EpisodeStats | None = None
    motion_started: float | None = None  # sim time of the working robot's first motion
    object_names: dict[int, str] = field(default_factory=dict)  # ground-truth id -> name

    def situation_frames(self) -> list[FrameSituation]:
        """DESIGN §6: the frames from the robot's first motion to the episode's end."""
        start = self.motion_started
        return [] if start is None else [f for f in self.frames if f.stamp >= start]

    def standing_frames(self) -> list[FrameSituation]:
        """The frames before the robot first moved: no situation is shown yet."""
        start = self.motion_started
        return list(self.frames) if start is None else [f for f in self.frames if f.stamp < start]

    @property
    def contact_stamp(self) -> float | None:
        hit = hit_object(self.first_contact, self.target_id)
        return None if hit is None else self.first_contact[hit]


def _scores(frames: Iterable[tuple[Situation, Mapping[Situation, float]]]) -> dict[str, Any]:
    scores = situation_scores(frames)
    return {
        s.value: {"CR": scores[s]["CR"], "AP": scores[s]["AP"]} if s in scores else None
        for s in SITUATIONS
    }


#: A frame the system gave no θ is a miss with θ = 0 (DESIGN §6).
NO_THETA: Mapping[Situation, float] = dict.fromkeys(SITUATIONS, 0.0)


def summarise(episodes: Sequence[EpisodeSituation]) -> dict[str, Any]:
    """CR/AP per situation over the situation frames (a frame without θ a miss), the share
    of standing frames that are green, and the warning numbers of DESIGN §9."""
    frames = [
        (e.situation, f.theta if f.theta is not None else NO_THETA)
        for e in episodes
        for f in e.situation_frames()
    ]
    out: dict[str, Any] = _scores(frames)
    standing = [f.level for e in episodes for f in e.standing_frames()]
    out["standing_green"] = (
        sum(1 for level in standing if level is Level.GREEN) / len(standing) if standing else None
    )
    out["standing_frames"] = len(standing)
    collisions = [e for e in episodes if e.situation is Situation.COLLISION]
    touched = [e for e in collisions if e.contact_stamp is not None]
    warnings = [_collision_warning(e) for e in touched]
    leads: list[float | None] = [w.lead_s for w in warnings]
    transport_levels = [
        f.level for e in episodes if e.situation is Situation.TRANSPORTATION for f in e.frames
    ]
    out["warning"] = {
        # An unwarned collision counts as 0 s of lead: the median says how early a typical
        # collision episode turned red, not how early the warned ones did.
        "lead_time_s_median": statistics.median(lead or 0.0 for lead in leads) if leads else None,
        "collision_episodes_warned_1s": warned_fraction(leads, min_lead_s=MIN_LEAD_S)
        if leads
        else None,
        "red_frames_in_transport": red_fraction(transport_levels) if transport_levels else None,
        "collision_episodes": len(collisions),
        "collision_episodes_without_contact": len(collisions) - len(touched),
        "lead_times_s": [None if lead is None else round(lead, 3) for lead in leads],
        # per collision episode: the object hit, the object the red before contact named,
        # and the lead of the red that named the hit object and held until contact
        "episodes": [
            {
                "scenario": e.scenario,
                "episode": e.episode,
                "object_hit": _name(e, hit_object(e.first_contact, e.target_id)),
                "object_warned": _name(e, w.warned),
                "lead_s": None if w.lead_s is None else round(w.lead_s, 3),
            }
            for e, w in zip(touched, warnings, strict=True)
        ],
    }
    # the frame's θ as other aggregations of the same objects' θ would give it, beside
    out["e_weighted"] = _scores(
        (e.situation, f.theta_all if f.theta_all is not None else NO_THETA)
        for e in episodes
        for f in e.situation_frames()
    )
    out["roi_mean"] = _scores(
        (e.situation, f.theta_roi_mean if f.theta_roi_mean is not None else NO_THETA)
        for e in episodes
        for f in e.situation_frames()
    )
    out["frames"] = {s.value: sum(1 for label, _ in frames if label is s) for s in SITUATIONS}
    out["frames_without_theta"] = sum(
        1 for e in episodes for f in e.situation_frames() if f.theta is None
    )
    by_site: dict[str, float | None] = {}
    for site, names in (("learned", LEARNED_COLLISION_SITES), ("unlearned", ("unlearned",))):
        site_leads = [lead for e, lead in zip(touched, leads, strict=True) if e.scenario in names]
        by_site[site] = warned_fraction(site_leads, min_lead_s=MIN_LEAD_S) if site_leads else None
    out["warning"]["collision_episodes_warned_1s_by_site"] = by_site
    return out


def _collision_warning(episode: EpisodeSituation) -> CollisionWarning:
    hit = hit_object(episode.first_contact, episode.target_id)
    assert hit is not None
    return collision_warning(
        ((f.stamp, f.red) for f in episode.frames), episode.first_contact[hit], hit
    )


def _name(episode: EpisodeSituation, object_id: int | None) -> str | None:
    if object_id is None:
        return None
    return episode.object_names.get(object_id, f"object {object_id}")


# --- team train situation --------------------------------------------------------------


def _scenario_situations(names: Iterable[str]) -> dict[str, Situation]:
    return {name: load_scenario(name).situation for name in names}


def _train_episode_counts(
    situations: Mapping[str, Situation], per_situation: int
) -> dict[str, int]:
    """Episodes per scenario so that every situation gets at least `per_situation`."""
    by_situation: dict[Situation, list[str]] = {}
    for name, situation in situations.items():
        by_situation.setdefault(situation, []).append(name)
    counts: dict[str, int] = {}
    for names in by_situation.values():
        share = math.ceil(per_situation / len(names))
        for name in names:
            counts[name] = share
    return counts


def _train_jobs(args: argparse.Namespace) -> tuple[list[RecordJob], list[RecordJob]]:
    """The training episodes (train range) and the held-out check's (tune range)."""
    quick = bool(getattr(args, "quick", False))
    seed = int(getattr(args, "seed", None) or 0)
    names = [args.scenario] if getattr(args, "scenario", None) else list(SITUATION_SCENARIOS)
    situations = _scenario_situations(names)
    missing = [s.value for s in SITUATIONS if s not in situations.values()]
    if missing:
        from lab.entries import EntryError

        raise EntryError(f"team train situation: no scenario for {', '.join(missing)}")
    setup = team_setup(args)
    limit = QUICK_TIME_LIMIT_S if quick else None
    train_counts = (
        dict.fromkeys(situations, 1)
        if quick
        else _train_episode_counts(situations, TRAIN_EPISODES_PER_SITUATION)
    )
    # episodes per scenario asked for by name (lab.eval.situation_replay train --count)
    train_counts.update(
        {k: v for k, v in (getattr(args, "train_counts", None) or {}).items() if k in situations}
    )
    held_out_count = getattr(args, "held_out", None) or (
        1 if quick else HELD_OUT_EPISODES_PER_SCENARIO
    )
    jobs = [
        RecordJob(name, e, setup, limit)
        for name, count in train_counts.items()
        for e in seeds.TRAIN.episodes(count, seed)
    ]
    held_out_jobs = [
        RecordJob(name, e, setup, limit)
        for name in situations
        for e in seeds.TUNE.episodes(held_out_count, seed)
    ]
    return jobs, held_out_jobs


def plan_train(args: argparse.Namespace) -> dict[str, list[int]]:
    jobs, held_out_jobs = _train_jobs(args)
    return {"train": [j.episode for j in jobs], "tune": [j.episode for j in held_out_jobs]}


def recordings_dir(args: argparse.Namespace) -> Path:
    """Where the episodes are recorded (`--cache`, else runs/situation-recordings; a quick
    run's short episodes apart from full ones)."""
    base = Path(getattr(args, "cache", None) or DEFAULT_RECORDINGS)
    return base / "quick" if getattr(args, "quick", False) else base


def train_situation(args: argparse.Namespace) -> dict[str, Any]:
    """`team train situation`: documents from recorded scripted episodes, LDA, held-out
    score, save. Episodes already recorded (same fingerprint) are not simulated again."""
    quick = bool(getattr(args, "quick", False))
    seed = int(getattr(args, "seed", None) or 0)
    out_dir = resolve_model_dir(getattr(args, "out", None) or DEFAULT_OUT)
    setup = team_setup(args)
    config = setup.wide
    situation_config = SituationConfig()
    jobs, held_out_jobs = _train_jobs(args)
    started = time.perf_counter()
    recorded = recordings([*jobs, *held_out_jobs], recordings_dir(args))
    simulated_s = time.perf_counter() - started
    held_out_recordings = [r for r in recorded if r.episode in seeds.TUNE]
    train_runs = [
        episode_documents(r, situation_config) for r in recorded if r.episode not in seeds.TUNE
    ]
    labelled = [doc for run in train_runs for doc in labelled_documents(run)]
    docs, repeats = balance_documents(labelled)
    # gensim's LDA learns online, chunk by chunk: in episode order (and with each repeat
    # beside its original) the topics depend on that order. Shuffled with the seed they do
    # not (held-out CR within 0.01 over shuffle seeds; unshuffled, avoidance lost 0.13).
    random.Random(seed).shuffle(docs)
    model = train_situation_model(
        docs,
        seed=seed,
        config=situation_config,
        alpha=LDA_ALPHA,
        eta=LDA_ETA,
        eta_from_labels=LDA_ETA_FROM_LABELS,
        passes=LDA_PASSES,
    )
    held_out = summarise([replayed_situation(r, model) for r in held_out_recordings])
    held_out_docs = [
        doc
        for r in held_out_recordings
        for doc in labelled_documents(episode_documents(r, situation_config))
    ]
    document_scores = situation_scores(
        zip(
            [label for _, label in held_out_docs],
            model.theta_many([tokens for tokens, _ in held_out_docs]),
            strict=True,
        )
    )
    card_data = model.card.setdefault("data", {})
    card_data.update(
        {
            "source": "scripted simulator episodes through the wide view's pipeline, "
            "recorded and replayed (lab.eval.situation_replay)",
            "near_robot_m": NEAR_ROBOT_M,
            "labelled_documents": len(labelled),
            "labelled_documents_per_situation": {
                s.value: sum(1 for _, label in labelled if label is s) for s in SITUATIONS
            },
            "balance_repeats": repeats,
            "shuffled_with_seed": seed,
            "labelling": "see lab/eval/situation.py (module docstring)",
            "document_stride": DOCUMENT_STRIDE,
            "train_episodes": _episode_table([r for r in recorded if r.episode not in seeds.TUNE]),
            "held_out_episodes": _episode_table(held_out_recordings),
            "collision_episodes_without_contact": sum(
                1
                for r in train_runs
                if r.situation is Situation.COLLISION
                and hit_object(r.first_contact, r.target_id) is None
            ),
            "quick": quick,
        }
    )
    model.card.setdefault("scores", {})["held_out"] = held_out
    model.card["scores"]["held_out_documents"] = {s.value: v for s, v in document_scores.items()}
    model.card["wide_view_config"] = _plain(config)
    model.save(out_dir)
    return {
        "model": str(out_dir),
        "documents": len(labelled),
        "balance_repeats": repeats,
        "documents_per_situation": card_data.get("documents_per_situation"),
        "train_episodes": len(train_runs),
        "held_out_episodes": len(held_out_recordings),
        "held_out": held_out,
        "held_out_documents": model.card["scores"]["held_out_documents"],
        "wall_s": round(time.perf_counter() - started, 1),
        "simulation_wall_s": round(simulated_s, 1),
    }


def _episode_table(runs: Sequence[EpisodeRecording]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for run in runs:
        row = table.setdefault(
            run.scenario, {"situation": run.situation.value, "episodes": [], "frames": 0}
        )
        row["episodes"].append(run.episode)
        row["frames"] += len(run.frames)
    return table


def _plain(config: WideViewConfig) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(config)  # nested settings (relations) as plain tables too


# --- team eval situation ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SituationJob:
    scenario: str
    episode: int
    config: WideViewConfig
    situation_dir: str | None = None  # None: <model_dir>/situation, as the wide view loads it
    time_limit_s: float | None = None
    setup: TeamSetup | None = None  # None: the default team file


def situation_episode(job: SituationJob) -> EpisodeSituation:
    """One fresh episode through the wide view's pipeline with its situation model."""
    situation = SituationModel.load(job.situation_dir) if job.situation_dir else None
    pipeline = pipeline_factory(job.config, situation=situation)()
    run = EpisodeRun(
        job.scenario, job.episode, pipeline, setup=job.setup, time_limit_s=job.time_limit_s
    )
    names, target = scenario_objects(job.scenario)
    result = EpisodeSituation(
        run.spec.name, job.episode, run.spec.situation, target, {}, object_names=names
    )
    for record in run.frames():
        out = record.output
        warning = out.warning if out is not None else None
        level = warning.level if warning is not None else Level.STALE
        assessment = record.assessment
        if out is None or out.roi is None or assessment is None or warning is None:
            result.frames.append(FrameSituation(record.frame.stamp, None, level))
            continue
        members = [m.id for m in out.roi.members]
        truth_of_track = associate_tracks(out.objects.objects, record.truth)
        red = tuple(
            truth_of_track[o.id]
            for o in warning.dangerous
            if o.theta_collision >= RED_THRESHOLD and o.id in truth_of_track
        )
        result.frames.append(
            FrameSituation(
                record.frame.stamp,
                lead_theta(assessment, members),
                level,
                assessment.theta,
                red,
                roi_theta(assessment, members),
            )
        )
    result.first_contact = dict(run.stats.first_contact)
    result.stats = run.stats
    result.motion_started = run.stats.motion_started
    return result


def plan_eval(
    args: argparse.Namespace, purpose: seeds.SeedRange = seeds.EVAL
) -> dict[str, list[int]]:
    """Scenario -> the episodes `team eval situation` plays (eval range; `team tune` the
    tune range)."""
    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(EVAL_SCENARIOS)
    count = getattr(args, "episodes", None) or (
        1 if getattr(args, "quick", False) else EVAL_EPISODES_PER_SCENARIO
    )
    purpose = seeds.evaluation_range(args)
    return {name: purpose.episodes(count, getattr(args, "seed", None)) for name in names}


def eval_situation(args: argparse.Namespace) -> dict[str, Any]:
    """`team eval situation`: CR/AP per situation and the warning on fresh episodes."""
    quick = bool(getattr(args, "quick", False))
    scenario = getattr(args, "scenario", None)
    names = [scenario] if scenario else list(EVAL_SCENARIOS)
    setup = team_setup(args)
    config = setup.wide
    situation_dir: str | None = None
    out = getattr(args, "out", None)
    if out:
        path = resolve_model_dir(str(out))
        # A directory holding a situation model is that model; else a model_dir like models/.
        if (path / "situation_model.json").is_file():
            situation_dir = str(path)
        else:
            config = replace(config, model_dir=str(path))
    jobs = [
        SituationJob(name, e, config, situation_dir, QUICK_TIME_LIMIT_S if quick else None, setup)
        for name, episodes in plan_eval(args).items()
        for e in episodes
    ]
    started = time.perf_counter()
    with stdout_to_stderr():
        episodes = sorted(
            run_jobs(situation_episode, jobs, workers=DEFAULT_WORKERS, desc="eval situation"),
            key=lambda e: (e.scenario, e.episode),
        )
    result = summarise(episodes)
    result["episodes"] = {
        name: [e.episode for e in episodes if e.scenario == name] for name in names
    }
    result["model"] = situation_dir or str(resolve_model_dir(config.model_dir) / "situation")
    result["wall_s"] = round(time.perf_counter() - started, 1)
    if getattr(args, "purpose", "eval") == "eval" and not quick:
        from lab import cards

        cards.record_situation(result, Path(result["model"]), _command(args), scenario)
    return result


def _command(args: argparse.Namespace) -> str:
    """The command line that gave an evaluation, as its card records it."""
    parts = ["team eval situation --json"]
    for flag in ("episodes", "seed", "scenario", "config", "out"):
        value = getattr(args, flag, None)
        if value is not None:
            parts.append(f"--{flag} {value}")
    parts.extend(f"--set {item}" for item in getattr(args, "set", None) or ())
    return " ".join(parts)
