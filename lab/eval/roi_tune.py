"""`team tune roi --grid KEY=V1,V2 ...`: a search over the relation settings on the tune range.

The relation model reads only perception's output (tracks and the robot), and perception
never reads the relations, so each tune episode is perceived once and its tracks are handed
again, frame by frame, to a fresh wide-view pipeline per grid point (`ReplayPerception`: the
agent's own `WideViewPipeline.process`, latch, motion estimate, hysteresis and all). Scored
with `lab.eval.roi`'s own Eq. 15, each grid point's P is what `team tune roi --set KEY=V`
would report for it, at the cost of one perception pass. `--cache DIR` keeps the perceived
episodes between runs (keyed by the team file's site and wide-view settings and the model
files; clear it when perception's code changes).

The JSON: per grid point its settings, P, P per annotator, false members per frame and
member changes per second; `best` is the point of highest P (ties: the first).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import pickle
import time
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from agents.relations.params import RelationParams
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewOutput, WideViewPipeline
from lab.episodes import EpisodeRun, TeamSetup, pipeline_factory, team_setup
from lab.pool import DEFAULT_WORKERS, run_jobs, stdout_to_stderr
from team.messages import RgbdFrame, RobotTrack, SimTruth, TrackedObject

RELATION_FIELDS = frozenset(f.name for f in fields(RelationParams))


@dataclass(frozen=True, slots=True)
class PerceivedFrame:
    """One wide frame as the relations see it: perception's output (None: rejected)."""

    stamp: float
    seq: int
    sent_wall: float
    objects: tuple[TrackedObject, ...] | None
    robot: RobotTrack | None
    truth: SimTruth


@dataclass(frozen=True, slots=True)
class PerceivedEpisode:
    scenario: str
    episode: int
    frames: tuple[PerceivedFrame, ...]


@dataclass(frozen=True, slots=True)
class PerceiveJob:
    scenario: str
    episode: int
    config: WideViewConfig
    setup: TeamSetup
    time_limit_s: float | None = None


def perceive_episode(job: PerceiveJob) -> PerceivedEpisode:
    """Play one episode through the wide view and keep what perception gave, frame by frame."""
    from agents.situation import SituationConfig

    pipeline = pipeline_factory(job.config, situation=SituationConfig())()
    run = EpisodeRun(
        job.scenario, job.episode, pipeline, setup=job.setup, time_limit_s=job.time_limit_s
    )
    frames = []
    for record in run.frames():
        out = record.output
        objects = tuple(o for o in out.objects.objects if o.source != "local") if out else None
        frames.append(
            PerceivedFrame(
                record.frame.stamp,
                record.frame.seq,
                record.frame.sent_wall,
                objects,
                out.objects.robot if out else None,
                record.truth,
            )
        )
    return PerceivedEpisode(job.scenario, job.episode, tuple(frames))


class ReplayPerception:
    """A PerceptionStep that gives back recorded tracks: `load` the next frame's, then the
    pipeline's `process` reads them (the frame's pixels are not looked at)."""

    def __init__(self) -> None:
        self._next: tuple[list[TrackedObject], RobotTrack | None] = ([], None)
        self.classifier = None

    def load(self, objects: Sequence[TrackedObject], robot: RobotTrack | None) -> None:
        self._next = (list(objects), robot)

    def step(
        self, frame: Any, teammates: Sequence[tuple[float, float]] = ()
    ) -> tuple[list[TrackedObject], RobotTrack | None, Any]:
        objects, robot = self._next
        return objects, robot, None


_PIXEL = np.zeros((1, 1, 3), np.uint8)
_DEPTH = np.zeros((1, 1), np.float32)
_EYE = np.eye(3)
_EYE4 = np.eye(4)


@dataclass(frozen=True, slots=True)
class ReplayedRecord:
    """What lab.eval.roi's scoring reads of a FrameRecord."""

    frame: RgbdFrame
    truth: SimTruth
    output: WideViewOutput | None


def replay(
    episode: PerceivedEpisode, params: RelationParams
) -> tuple[WideViewPipeline, Iterator[ReplayedRecord]]:
    """A fresh pipeline with `params` and the episode's frames through it, as records."""
    from agents.situation import SituationConfig

    perception = ReplayPerception()
    pipeline = WideViewPipeline(perception, None, params=params, situation_config=SituationConfig())

    def records() -> Iterator[ReplayedRecord]:
        for f in episode.frames:
            frame = RgbdFrame("wide", f.stamp, f.seq, _EYE, _EYE4, _PIXEL, _DEPTH, (0.5, 3.5),
                              f.sent_wall)  # fmt: skip
            if f.objects is None:  # rejected: the agent drops the frame, state untouched
                yield ReplayedRecord(frame, f.truth, None)
                continue
            perception.load(f.objects, f.robot)
            yield ReplayedRecord(frame, f.truth, pipeline.process(frame, f.stamp))

    return pipeline, records()


def cache_key(setup: TeamSetup, config: WideViewConfig, scenario: str, episode: int) -> str:
    """What perception's output depends on: the site, the wide view's settings but the
    relations, the model files' bytes, the scenario and episode."""
    digest = hashlib.sha256()
    digest.update(repr(setup.site).encode())
    for f in fields(config):
        if f.name != "relations":
            digest.update(f"{f.name}={getattr(config, f.name)!r}".encode())
    from agents.model_files import resolve_model_dir

    for path in sorted(resolve_model_dir(config.model_dir).glob("*")):
        if path.is_file():
            digest.update(path.name.encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    digest.update(f"{scenario}:{episode}".encode())
    return f"{scenario}-{episode}-{digest.hexdigest()[:16]}"


def perceived_episodes(
    setup: TeamSetup, config: WideViewConfig, plan: dict[str, list[int]], cache: Path | None
) -> list[PerceivedEpisode]:
    """Every planned episode perceived once (from `cache` where it holds them)."""
    found: dict[tuple[str, int], PerceivedEpisode] = {}
    jobs = []
    for scenario, episodes in plan.items():
        for e in episodes:
            path = cache / f"{cache_key(setup, config, scenario, e)}.pkl" if cache else None
            if path is not None and path.exists():
                found[(scenario, e)] = pickle.loads(path.read_bytes())
            else:
                jobs.append(PerceiveJob(scenario, e, config, setup))
    with stdout_to_stderr():
        for result in run_jobs(perceive_episode, jobs, workers=DEFAULT_WORKERS, desc="perceive"):
            found[(result.scenario, result.episode)] = result
            if cache is not None:
                cache.mkdir(parents=True, exist_ok=True)
                key = cache_key(setup, config, result.scenario, result.episode)
                (cache / f"{key}.pkl").write_bytes(pickle.dumps(result))
    return [found[(s, e)] for s, episodes in plan.items() for e in episodes]


def parse_grid(items: Sequence[str]) -> list[dict[str, Any]]:
    """["path_margin=0.3,0.4", "relations.stay_threshold=0.3"] → every combination as
    {field: value}; values are TOML scalars. One clear error for anything else."""
    axes: list[tuple[str, list[Any]]] = []
    for item in items:
        key, sep, values = item.partition("=")
        name = key.strip().removeprefix("relations.")
        if not sep or name not in RELATION_FIELDS:
            raise ValueError(
                f"--grid takes relations.FIELD=V1,V2,... (FIELD of RelationParams), got {item!r}"
            )
        try:
            parsed = [tomllib.loads(f"v = {v.strip()}")["v"] for v in values.split(",")]
        except tomllib.TOMLDecodeError:
            raise ValueError(f"--grid {item!r}: values must be TOML scalars") from None
        axes.append((name, parsed))
    names = [name for name, _ in axes]
    return [
        dict(zip(names, combo, strict=True)) for combo in itertools.product(*(v for _, v in axes))
    ]


def tune_roi_grid(args: argparse.Namespace) -> dict[str, Any]:
    """Score every grid point of `args.grid` on the planned (tune) episodes."""
    from lab.eval.roi import plan_eval, score_frames

    try:
        points = parse_grid(args.grid)
        setup = team_setup(args)
        base = setup.wide.relations
        variants = [replace(base, **point) for point in points]
    except (TypeError, ValueError) as exc:
        from lab.entries import EntryError

        raise EntryError(str(exc)) from None
    plan = plan_eval(args)
    started = time.perf_counter()
    cache = Path(args.cache) if getattr(args, "cache", None) else None
    episodes = perceived_episodes(setup, setup.wide, plan, cache)
    perceived_s = time.perf_counter() - started
    rows: list[dict[str, Any]] = []
    for point, params in zip(points, variants, strict=True):
        from lab.eval.roi import MemberChanges, PanelAgreement

        panel, changes = PanelAgreement(), MemberChanges()
        for episode in episodes:
            pipeline, records = replay(episode, params)
            scored = score_frames(pipeline, records, episode.scenario, episode.episode)
            panel.merge(scored.full)
            changes.merge(scored.changes)
        rows.append(
            {
                "settings": point,
                "P": panel.P,
                "P_by_annotator": panel.P_by_annotator(),
                "false_members_per_frame": panel.false_members / panel.frames
                if panel.frames
                else None,
                "member_changes_per_s": changes.per_s,
            }
        )
    scored_rows = [r for r in rows if r["P"] is not None]
    best = max(scored_rows, key=lambda r: float(r["P"])) if scored_rows else None
    return {
        "grid": rows,
        "best": best,
        "episodes": {s: list(e) for s, e in plan.items()},
        "frames": sum(len(e.frames) for e in episodes),
        "perceive_wall_s": round(perceived_s, 1),
        "wall_s": round(time.perf_counter() - started, 1),
    }
