"""Recorded situation episodes: simulate once, rebuild sentences, documents and θ offline.

What the situation tracker reads of a frame (the wide view's objects, robot and relations)
does not depend on the sentence builder or the model. So an episode is simulated once through
the wide view's pipeline and recorded (its published WideObjects and Relations, msgpack
through team.codec, never a pickle, with the ROI members and the ground-truth object each
track stands for), and any sentence config and any model are then scored on it by replaying
the frames through a fresh SituationTracker and `assess_frame`: the calls the pipeline makes,
on the samples it built (`gestalt_samples`). Training, its held-out check and tuning read
recordings; `team eval situation` runs the pipeline with the model itself.

A recording is kept beside a fingerprint of what made it (the team file's site and wide-view
settings, the perception weights): another fingerprint is recorded again, never reused.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack

from agents.situation import (
    Level,
    ObjectDocument,
    Situation,
    SituationConfig,
    SituationModel,
    SituationTracker,
    assess_frame,
)
from agents.wide_view.pipeline import gestalt_samples, resolve_model_dir
from lab.episodes import EpisodeRun, TeamSetup, pipeline_factory
from lab.match import associate_tracks
from team import codec
from team.messages import Relations, WideObjects

RECORDING_VERSION = 1


@dataclass(frozen=True, slots=True)
class RecordedFrame:
    index: int  # frame number in the episode, from 0
    stamp: float
    objects: WideObjects | None  # None: perception rejected the frame
    relations: Relations | None  # None: the robot was not in view (nothing to relate to)
    roi: frozenset[int]  # track ids of the ROI members
    truth_of_track: Mapping[int, int]  # track id -> ground-truth object id (gated)


@dataclass(slots=True)
class EpisodeRecording:
    scenario: str
    episode: int
    situation: Situation
    target_id: int | None  # the task's target (the obstacle of a collision scenario)
    object_names: dict[int, str]  # ground-truth object id -> its name in the scenario
    first_contact: dict[int, float]
    motion_started: float | None
    frames: list[RecordedFrame] = field(default_factory=list)
    fingerprint: str = ""


@dataclass(frozen=True, slots=True)
class RecordJob:
    scenario: str
    episode: int
    setup: TeamSetup
    time_limit_s: float | None = None


def scenario_objects(scenario: str) -> tuple[dict[int, str], int | None]:
    """Object id -> name (layout order, 1-based, as Layout numbers them) and the target's id."""
    from agents.worker_sim.scenario import load_scenario

    spec = load_scenario(scenario)
    names = {i + 1: o.name for i, o in enumerate(spec.objects)}
    target = next((i for i, n in names.items() if n == spec.task.target), None)
    return names, target if spec.task.target else None


def fingerprint(setup: TeamSetup) -> str:
    """What a recording depends on: the site, the wide view's settings, the perception weights."""
    digest = hashlib.sha256()
    digest.update(repr(setup.site).encode())
    digest.update(repr(dataclasses.replace(setup.wide, model_dir="")).encode())
    model_dir = resolve_model_dir(setup.wide.model_dir)
    for name in ("classifier.pt", "detector.pt", "classifier.json", "detector.json"):
        path = model_dir / name
        digest.update(path.read_bytes() if path.is_file() else b"-")
    return digest.hexdigest()[:16]


def record_episode(job: RecordJob) -> EpisodeRecording:
    """One episode through the wide view's pipeline (no situation model: it is not needed)."""
    pipeline = pipeline_factory(job.setup.wide, situation=SituationConfig())()
    run = EpisodeRun(
        job.scenario, job.episode, pipeline, setup=job.setup, time_limit_s=job.time_limit_s
    )
    names, target = scenario_objects(job.scenario)
    recording = EpisodeRecording(
        scenario=run.spec.name,
        episode=job.episode,
        situation=run.spec.situation,
        target_id=target,
        object_names=names,
        first_contact={},
        motion_started=None,
        fingerprint=fingerprint(job.setup),
    )
    for record in run.frames():
        out = record.output
        if out is None:
            recording.frames.append(
                RecordedFrame(record.index, record.frame.stamp, None, None, frozenset(), {})
            )
            continue
        roi = frozenset(m.id for m in out.roi.members) if out.roi is not None else frozenset()
        recording.frames.append(
            RecordedFrame(
                record.index,
                record.frame.stamp,
                out.objects,
                out.relations,
                roi,
                associate_tracks(out.objects.objects, record.truth),
            )
        )
    recording.first_contact = dict(run.stats.first_contact)
    recording.motion_started = run.stats.motion_started
    return recording


# --- files -------------------------------------------------------------------------------


def recording_path(directory: Path, scenario: str, episode: int) -> Path:
    return directory / f"{scenario}-{episode}.msgpack"


def save_recording(recording: EpisodeRecording, directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    body = {
        "version": RECORDING_VERSION,
        "fingerprint": recording.fingerprint,
        "scenario": recording.scenario,
        "episode": recording.episode,
        "situation": recording.situation.value,
        "target_id": recording.target_id,
        "object_names": [[i, n] for i, n in recording.object_names.items()],
        "first_contact": [[i, t] for i, t in recording.first_contact.items()],
        "motion_started": recording.motion_started,
        "frames": [
            {
                "index": f.index,
                "stamp": f.stamp,
                "objects": None if f.objects is None else codec.encode(f.objects),
                "relations": None if f.relations is None else codec.encode(f.relations),
                "roi": sorted(f.roi),
                "truth": [[t, o] for t, o in f.truth_of_track.items()],
            }
            for f in recording.frames
        ],
    }
    path = recording_path(directory, recording.scenario, recording.episode)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(msgpack.packb(body, use_bin_type=True))
    tmp.replace(path)
    return path


def load_recording(path: Path) -> EpisodeRecording:
    """Read a recording; ValueError naming the file when it is not one."""
    try:
        body = msgpack.unpackb(path.read_bytes(), raw=False, strict_map_key=False)
        if body.get("version") != RECORDING_VERSION:
            raise ValueError(f"version {body.get('version')!r}, expected {RECORDING_VERSION}")
        frames = [
            RecordedFrame(
                index=int(f["index"]),
                stamp=float(f["stamp"]),
                objects=None
                if f["objects"] is None
                else codec.decode_as(WideObjects, f["objects"]),
                relations=None
                if f["relations"] is None
                else codec.decode_as(Relations, f["relations"]),
                roi=frozenset(int(i) for i in f["roi"]),
                truth_of_track={int(t): int(o) for t, o in f["truth"]},
            )
            for f in body["frames"]
        ]
        return EpisodeRecording(
            scenario=str(body["scenario"]),
            episode=int(body["episode"]),
            situation=Situation(body["situation"]),
            target_id=None if body["target_id"] is None else int(body["target_id"]),
            object_names={int(i): str(n) for i, n in body["object_names"]},
            first_contact={int(i): float(t) for i, t in body["first_contact"]},
            motion_started=None
            if body["motion_started"] is None
            else float(body["motion_started"]),
            frames=frames,
            fingerprint=str(body["fingerprint"]),
        )
    except (OSError, KeyError, TypeError, ValueError, codec.DecodeError) as error:
        raise ValueError(f"{path}: not a situation recording ({error})") from None


def recordings(
    jobs: Sequence[RecordJob], directory: Path, *, workers: int | None = None
) -> list[EpisodeRecording]:
    """The recording of every job: from `directory` when it holds one of the same
    fingerprint, else simulated (in parallel) and saved there."""
    from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr

    found: list[EpisodeRecording] = []
    todo: list[RecordJob] = []
    for job in jobs:
        path = recording_path(directory, job.scenario, job.episode)
        recording = None
        if path.is_file():
            try:
                recording = load_recording(path)
            except ValueError as error:
                print(f"recording again: {error}", file=sys.stderr)
        if recording is not None and recording.fingerprint == fingerprint(job.setup):
            found.append(recording)
        else:
            todo.append(job)
    with stdout_to_stderr():
        for recording in run_jobs(
            record_episode, todo, workers=workers or DEFAULT_WORKERS, desc="record situation"
        ):
            save_recording(recording, directory)
            found.append(recording)
    return sorted(found, key=lambda r: (r.scenario, r.episode))


# --- replay ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ReplayedObject:
    track_id: int
    truth_id: int | None
    document: ObjectDocument


@dataclass(frozen=True, slots=True)
class ReplayedFrame:
    index: int
    stamp: float
    objects: tuple[ReplayedObject, ...]  # empty when the frame had no robot or was rejected
    roi: frozenset[int]
    theta: dict[Situation, float] | None = None  # the frame's θ (lead_theta); None: nothing
    theta_all: dict[Situation, float] | None = None  # E-weighted over every object
    theta_roi_mean: dict[Situation, float] | None = None  # the mean over the ROI members
    level: Level = Level.STALE  # stale when the frame gave no warning
    red: tuple[int, ...] = ()  # ground-truth ids of the objects red in the warning, worst first
    red_names: tuple[str, ...] = ()  # the warning's red objects as the wide view named them
    time_to_contact: float | None = None  # the worst object's, as the warning carries it


def replay(
    recording: EpisodeRecording,
    config: SituationConfig,
    model: SituationModel | None = None,
) -> list[ReplayedFrame]:
    """The episode's frames as the pipeline (with `model`, or without one) made them."""
    from lab.eval.situation import lead_theta, roi_theta

    tracker = SituationTracker(config)
    out: list[ReplayedFrame] = []
    for frame in recording.frames:
        objects = frame.objects
        relations = frame.relations
        if objects is None or relations is None or objects.robot is None:
            out.append(ReplayedFrame(frame.index, frame.stamp, (), frame.roi))
            continue
        own = [o for o in objects.objects if o.source != "local"]
        samples = gestalt_samples(frame.stamp, own, objects.robot, relations)
        documents = tracker.update(frame.stamp, samples, {o.id: o.name for o in own})
        replayed = tuple(
            ReplayedObject(track_id, frame.truth_of_track.get(track_id), doc)
            for track_id, doc in documents.items()
        )
        if model is None:
            out.append(ReplayedFrame(frame.index, frame.stamp, replayed, frame.roi))
            continue
        assessment = assess_frame(model, documents, stamp=frame.stamp, now=0.0)
        warning = assessment.warning
        red = [o for o in warning.dangerous if o.theta_collision >= _red_threshold()]
        out.append(
            ReplayedFrame(
                frame.index,
                frame.stamp,
                replayed,
                frame.roi,
                theta=lead_theta(assessment, frame.roi),
                theta_all=assessment.theta,
                theta_roi_mean=roi_theta(assessment, frame.roi),
                level=warning.level,
                red=tuple(frame.truth_of_track[o.id] for o in red if o.id in frame.truth_of_track),
                red_names=tuple(o.name for o in red),
                time_to_contact=warning.dangerous[0].time_to_contact if warning.dangerous else None,
            )
        )
    return out


def _red_threshold() -> float:
    from agents.situation import RED_THRESHOLD

    return RED_THRESHOLD


# --- the command line: record, train and score without simulating twice -----------------


def _jobs(
    names: Iterable[str], purpose: str, count: int, setup: TeamSetup, offset: int = 0
) -> list[RecordJob]:
    from lab import seeds

    ranges = {"train": seeds.TRAIN, "tune": seeds.TUNE, "eval": seeds.EVAL}
    return [
        RecordJob(name, e, setup) for name in names for e in ranges[purpose].episodes(count, offset)
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m lab.eval.situation_replay {record,train,score}`: see the module docstring."""
    from lab.eval import situation as sit

    parser = argparse.ArgumentParser(prog="python -m lab.eval.situation_replay")
    parser.add_argument("action", choices=("record", "train", "score", "eval"))
    parser.add_argument("--cache", default="runs/situation-recordings", help="recordings here")
    parser.add_argument("--range", default="tune", choices=("train", "tune"), help="record, score")
    parser.add_argument("--episodes", type=int, default=2, help="per scenario (record, score)")
    parser.add_argument("--seed", type=int, default=0, help="start this far into the range")
    parser.add_argument("--scenario", action="append", help="repeatable; default: all")
    parser.add_argument("--model", help="score: the model directory (default models/situation)")
    parser.add_argument("--out", default=sit.DEFAULT_OUT, help="train: where the model goes")
    parser.add_argument("--config", help="the team file")
    parser.add_argument(
        "--count",
        action="append",
        default=[],
        metavar="SCENARIO=N",
        help="train: episodes of a scenario (default: 20 per situation, DESIGN §6)",
    )
    parser.add_argument("--held-out", type=int, help="train: tune episodes per scenario")
    args = parser.parse_args(argv)
    setup = TeamSetup.load(args.config)
    cache = Path(args.cache)
    if args.action == "record":
        names = args.scenario or [*sit.SITUATION_SCENARIOS, "unlearned"]
        found = recordings(_jobs(names, args.range, args.episodes, setup, args.seed), cache)
        print(json.dumps({"recordings": len(found), "cache": str(cache)}))
        return 0
    if args.action == "train":
        counts = {}
        for item in args.count:
            name, _, number = item.partition("=")
            if not number.isdigit():
                parser.error(f"--count wants SCENARIO=N, got {item!r}")
            counts[name] = int(number)
        result = sit.train_situation(
            argparse.Namespace(
                out=args.out,
                seed=args.seed,
                config=args.config,
                cache=str(cache),
                train_counts=counts,
                held_out=args.held_out,
            )
        )
        print(json.dumps(result, default=str))
        return 0
    names = args.scenario or [*sit.SITUATION_SCENARIOS, "unlearned"]
    # eval: fresh episodes of the eval range, recorded once and scored with the finished
    # model, the numbers `team eval situation` gives (it runs these calls in the pipeline)
    purpose = "eval" if args.action == "eval" else args.range
    episodes = recordings(_jobs(names, purpose, args.episodes, setup, args.seed), cache)
    if args.action == "eval" and args.model is None:
        print(json.dumps({"recordings": len(episodes), "cache": str(cache)}))
        return 0
    model = SituationModel.load(resolve_model_dir(args.model or sit.DEFAULT_OUT))
    summary = sit.summarise([sit.replayed_situation(r, model) for r in episodes])
    print(json.dumps(_rounded(summary)))
    return 0


def _rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


if __name__ == "__main__":
    sys.exit(main())
