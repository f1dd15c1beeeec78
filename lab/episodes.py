"""Scripted simulator episodes run in-process through the wide view's own pipeline.

One episode: the scenario's site (agents.worker_sim.Site, headless pybullet, no real-time
pacing), driven by the scenario's scripted operator at the control rate; the wide camera
rendered at its configured rate; each render turned into the RgbdFrame the simulator agent
publishes and handed to a WideViewPipeline (built by `build_pipeline`, as the wide-view
agent builds it). Each frame yields a FrameRecord: the ground truth of that instant beside
what the pipeline made of the frame.

What must stay true: the pipeline sees the frame and nothing else. The ground truth
(SimTruth, the segmentation) goes only into the record, for scoring.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from agents.situation import FrameAssessment, ObjectDocument, SituationConfig, SituationModel
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewOutput, WideViewPipeline, build_pipeline
from agents.worker_sim.camera import rgbd_frame
from agents.worker_sim.operator import ScriptedOperator
from agents.worker_sim.scenario import ScenarioSpec, load_scenario, resolve
from agents.worker_sim.site import WIDE, Site, SiteConfig
from team.messages import RgbdFrame, SimTruth

PipelineFactory = Callable[[], WideViewPipeline]
SettingsT = TypeVar("SettingsT")


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """One wide-camera frame of an episode: truth and the pipeline's outputs side by side."""

    scenario: str
    episode: int
    index: int  # frame number in the episode, from 0
    frame: RgbdFrame  # what the pipeline was given
    truth: SimTruth  # ground truth at the frame's stamp; never shown to the pipeline
    output: WideViewOutput | None  # None when perception rejected the frame
    rejected: str  # why it was rejected, else ""
    # The tokens the situation tracker wrote for each track this frame (empty without robot).
    documents: Mapping[int, ObjectDocument]
    assessment: FrameAssessment | None  # θ per object and of the frame; None without model
    process_ms: float  # wall time of pipeline.process


@dataclass(slots=True)
class EpisodeStats:
    scenario: str
    episode: int
    frames: int = 0
    rejected: int = 0
    sim_s: float = 0.0
    wall_s: float = 0.0
    render_s: float = 0.0  # rendering and ground truth
    process_s: float = 0.0  # the wide view's pipeline
    done: bool = False  # the scenario's end condition or its time limit ended it
    success: bool = False
    operator_failed: str = ""
    first_contact: dict[int, float] = field(default_factory=dict)  # object id -> sim time

    def as_dict(self) -> dict[str, object]:
        return {
            "scenario": self.scenario,
            "episode": self.episode,
            "frames": self.frames,
            "rejected": self.rejected,
            "sim_s": round(self.sim_s, 3),
            "wall_s": round(self.wall_s, 3),
            "render_s": round(self.render_s, 3),
            "process_s": round(self.process_s, 3),
            "success": self.success,
            "operator_failed": self.operator_failed,
        }


def team_settings(
    kind: str, cls: type[SettingsT], team_file: str | Path | None = None
) -> SettingsT:
    """The settings of the team file's first agent of `kind` (config/team.toml), else the
    kind's defaults: an evaluation runs each agent's code with the settings `team up` would."""
    from team.config import load_team_config

    team = load_team_config(team_file)
    for spec in team.agents.values():
        if spec.kind == kind and isinstance(spec.settings, cls):
            return spec.settings
    return cls()


def default_site_config(team_file: str | Path | None = None) -> SiteConfig:
    """The site as the simulator agent builds it: cameras (size, rate, depth noise), rates."""
    from agents.worker_sim.agent import site_config
    from agents.worker_sim.config import WorkerSimConfig

    return site_config(team_settings("worker_sim", WorkerSimConfig, team_file))


def wide_view_config(team_file: str | Path | None = None) -> WideViewConfig:
    """The wide view's settings as `team up` gives them to its agent."""
    return team_settings("wide_view", WideViewConfig, team_file)


def pipeline_factory(
    config: WideViewConfig | None = None,
    situation: SituationModel | SituationConfig | None = None,
) -> PipelineFactory:
    """A fresh pipeline per episode (its tracks, latch and situations start empty), built
    by `build_pipeline` as the wide-view agent builds its one; see there for `situation`."""
    cfg = config if config is not None else wide_view_config()

    def make() -> WideViewPipeline:
        return build_pipeline(cfg, situation=situation)

    return make


class EpisodeRun:
    """One scripted episode; iterate it for its FrameRecords, then read `stats`.

    The episode ends at the scenario's end condition, its time limit, or `time_limit_s`
    (sim seconds) if that is shorter. Frames stream: nothing is kept here.
    """

    def __init__(
        self,
        scenario: str | ScenarioSpec,
        episode: int,
        pipeline: WideViewPipeline,
        *,
        site_config: SiteConfig | None = None,
        time_limit_s: float | None = None,
    ) -> None:
        self.spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
        self.episode = episode
        self.pipeline = pipeline
        self.site_config = site_config or default_site_config()
        limit = self.spec.task.time_limit_s
        self.time_limit_s = limit if time_limit_s is None else min(limit, time_limit_s)
        self.stats = EpisodeStats(self.spec.name, episode)

    def __iter__(self) -> Iterator[FrameRecord]:
        spec, stats = self.spec, self.stats
        layout = resolve(spec, self.episode)
        started = time.perf_counter()
        camera = self.site_config.cameras[WIDE].model
        with Site(layout, self.site_config, episode=self.episode) as site:
            operator = ScriptedOperator(spec, layout, site.config.control_hz, site.config.worker)
            seq = 0  # the simulator agent numbers a camera's frames from 1
            # Half a tick of slack: sim time is a rounded sum of ticks and drifts below k/rate.
            end = self.time_limit_s - 0.5 / site.config.control_hz
            while not site.judge.done and site.time < end:
                site.apply_worker_command(operator.command(site.worker_state(), time.time()))
                site.step()
                for object_id in site.contacts():  # every tick: a brief touch counts too
                    stats.first_contact.setdefault(object_id, site.time)
                if WIDE not in site.due_cameras():
                    continue
                t0 = time.perf_counter()
                image = site.render(WIDE)
                truth = site.truth()
                self.pipeline.on_teammate(site.local_odometry())  # as the agent hears it
                seq += 1
                frame = rgbd_frame(image, seq, camera, sent_wall=time.time())
                t1 = time.perf_counter()
                record = self._process(frame, truth, stats.frames)
                stats.render_s += t1 - t0
                stats.process_s += record.process_ms / 1e3
                stats.frames += 1
                stats.rejected += bool(record.rejected)
                yield record
            stats.sim_s = site.time
            stats.done = site.judge.done or site.time >= end
            stats.success = site.judge.success
            stats.operator_failed = operator.failed
        stats.wall_s = time.perf_counter() - started

    def _process(self, frame: RgbdFrame, truth: SimTruth, index: int) -> FrameRecord:
        from agents.perception.pipeline import FrameRejected

        pipeline = self.pipeline
        t0 = time.perf_counter()
        try:
            output: WideViewOutput | None = pipeline.process(frame, time.time())
            rejected = ""
        except FrameRejected as exc:  # the agent drops such a frame and counts it
            output, rejected = None, str(exc) or "rejected"
        ms = (time.perf_counter() - t0) * 1e3
        fresh = output is not None and output.relations is not None
        return FrameRecord(
            scenario=self.spec.name,
            episode=self.episode,
            index=index,
            frame=frame,
            truth=truth,
            output=output,
            rejected=rejected,
            documents=pipeline.last_documents if fresh else {},
            assessment=pipeline.last_assessment if fresh else None,
            process_ms=ms,
        )


def contact_time(stats: EpisodeStats, object_id: int | None = None) -> float | None:
    """Sim time of the first contact with `object_id` (any object when None)."""
    if object_id is not None:
        return stats.first_contact.get(object_id)
    return min(stats.first_contact.values(), default=None)
