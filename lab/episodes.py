"""The one episode loop: a scenario episode through the agents' own code, as the team runs it.

`TeamSetup` reads the team file (config/team.toml, or `--config`, with `--set` overrides) as
`team up` gives it to its agents: the simulator's site (cameras, their rates and depth noise,
control rate), the wide view's settings (tool names, warning validity, model directory) and
the local view's (its tick rate among them). `EpisodeRun` plays one episode on the simulator
library (headless, as fast as it goes) with the scenario's scripted operator, hands each wide
frame to the wide view's pipeline (`build_pipeline`, as its agent builds it) and, when asked,
runs a `LocalViewCore` at its configured rate on the latest local frame, odometry and wide
outputs, its commands driving the simulated base. It yields one `Tick` per control step with
the agents' own outputs beside the ground truth; judges `observe(tick)` and give `result()`.

What must stay true: the agents see what they would see on the bus and nothing else. The
ground truth (SimTruth, the segmentation, `Tick.site` for judges' renders) goes only to
judges — the one exception, `proposal="reference"`, is asked for by name and reported so.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, TypeVar

from agents.situation import FrameAssessment, ObjectDocument, SituationConfig, SituationModel
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewOutput, WideViewPipeline, build_pipeline
from agents.worker_sim.camera import CameraImage, rgbd_frame
from agents.worker_sim.operator import ScriptedOperator
from agents.worker_sim.scenario import ScenarioSpec, load_scenario, resolve
from agents.worker_sim.site import LOCAL, WIDE, Site, SiteConfig
from team.messages import (
    Coverage,
    LocalOdometry,
    RgbdFrame,
    RoiProposal,
    SimTruth,
    TaskEstimate,
    TaskMode,
    WideObjects,
)

if TYPE_CHECKING:
    from agents.local_view.config import LocalViewConfig
    from agents.local_view.core import LocalViewCore, TickOutput

PipelineFactory = Callable[[], WideViewPipeline]
SettingsT = TypeVar("SettingsT")
ProposalSource = Literal["wide", "reference"]


@dataclass(frozen=True, slots=True)
class TeamSetup:
    """The team file's site, settings and rates, as `team up` hands them to its agents."""

    site: SiteConfig
    wide: WideViewConfig
    local: LocalViewConfig
    source: str  # the team file it came from
    # The team file's local monitors in order, (name, settings); the first's are `local`.
    monitors: tuple[tuple[str, LocalViewConfig], ...] = ()
    main: str = LOCAL  # the main monitor's name

    def with_monitors(self, count: int) -> TeamSetup:
        """This setup with `count` local monitors: the team file's first ones, then copies
        of the first's settings named local2, local3, ... (DESIGN §2); the site holds a
        base and a camera for each, as the simulator agent builds them."""
        import dataclasses

        if count < 1:
            raise ValueError("at least one local monitor")
        listed = list(self.monitors) or [(LOCAL, self.local)]
        names = {name for name, _ in listed}
        k = 2
        while len(listed) < count:
            name = f"local{k}"
            if name not in names:
                listed.append((name, self.local))
            k += 1
        chosen = tuple(listed[:count])
        camera = self.site.cameras.get(LOCAL)
        cameras = {n: c for n, c in self.site.cameras.items() if n == WIDE}
        if camera is not None:
            cameras.update({name: camera for name, _ in chosen})
        site = dataclasses.replace(
            self.site, monitors=tuple(name for name, _ in chosen), cameras=cameras
        )
        main = self.main if self.main in {n for n, _ in chosen} else chosen[0][0]
        return dataclasses.replace(self, site=site, monitors=chosen, main=main)

    @classmethod
    def load(cls, team_file: str | Path | None = None, overrides: Sequence[str] = ()) -> TeamSetup:
        from agents.local_view.config import LocalViewConfig
        from agents.worker_sim.agent import site_config
        from agents.worker_sim.config import WorkerSimConfig
        from team.config import load_team_config

        team = load_team_config(team_file, list(overrides))

        def settings(kind: str, cls: type[SettingsT]) -> SettingsT:
            for spec in team.agents.values():
                if spec.kind == kind and isinstance(spec.settings, cls):
                    return spec.settings
            return cls()

        from team.monitors import local_monitors

        entries = local_monitors(team.agents)
        monitors = tuple(
            (e.monitor, team.agents[e.agent].settings)
            for e in entries
            if isinstance(team.agents[e.agent].settings, LocalViewConfig)
        )
        return cls(
            site=site_config(settings("worker_sim", WorkerSimConfig)),
            wide=settings("wide_view", WideViewConfig),
            local=settings("local_view", LocalViewConfig),
            source=str(team.source),
            monitors=monitors,
            main=next((e.monitor for e in entries if e.main), LOCAL),
        )


def team_setup(args: object = None) -> TeamSetup:
    """The setup of a CLI run: its `--config FILE` and `--set KEY=VALUE` (if it has them)."""
    return TeamSetup.load(getattr(args, "config", None), getattr(args, "set", None) or ())


def wide_view_config(team_file: str | Path | None = None) -> WideViewConfig:
    """The wide view's settings as `team up` gives them to its agent."""
    return TeamSetup.load(team_file).wide


def default_site_config(team_file: str | Path | None = None) -> SiteConfig:
    """The site as the simulator agent builds it: cameras (size, rate, depth noise), rates."""
    return TeamSetup.load(team_file).site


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


@dataclass(frozen=True, slots=True)
class Tick:
    """One control step of an episode: what the agents made of it beside the ground truth."""

    scenario: str
    episode: int
    step: int  # control steps since the start, from 1
    time: float  # sim seconds
    motion_started: float | None  # sim time the working robot first moved, else None
    truth: SimTruth | None  # at steps on which a camera rendered
    wide: FrameRecord | None  # the wide view's frame of this step, if one was due
    local_image: CameraImage | None  # the local camera's render (link-level masks), if due
    local_tick: TickOutput | None  # the local view's output, if it ticked this step
    local: LocalViewCore | None  # its state, for judges (last merge, selection, switches)
    odometry: LocalOdometry
    site: Site  # judges only: render_from, finger_segments, the simulator's state
    # Several monitors: each one's render (if due) and odometry, by name, the first included.
    monitor_images: Mapping[str, CameraImage] = field(default_factory=dict)
    monitor_odometry: Mapping[str, LocalOdometry] = field(default_factory=dict)
    # judges only: what the scripted operator's plan is doing, the task mode's ground truth
    operator_phase: TaskMode = TaskMode.NAVIGATION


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
    local_s: float = 0.0  # the local view's perception and ticks
    done: bool = False  # the scenario's end condition or its time limit ended it
    success: bool = False
    operator_failed: str = ""
    motion_started: float | None = None  # sim time the working robot first moved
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
            "local_s": round(self.local_s, 3),
            "success": self.success,
            "operator_failed": self.operator_failed,
        }


#: The working robot counts as moving above this planar speed (m/s) or turn rate (rad/s).
MOTION_SPEED = 0.02
MOTION_TURN = 0.05


class EpisodeRun:
    """One scripted episode; iterate it for its Ticks (or `frames()` for the wide view's
    FrameRecords alone), then read `stats`.

    wide: the wide view's pipeline (None: no wide view). local: a LocalViewCore to run at the
    team file's local rate (None: no local view). proposal: where the local view's ROI
    proposal comes from, the wide view's pipeline or, only when asked, the simulator's
    reference ROI. teammates: the other local monitors' cores, by name, each on its own base
    and camera of a site with that many monitors (`TeamSetup.with_monitors`); they hear each
    other's coverage messages one tick late, as over the bus. The episode ends at the
    scenario's end condition, its time limit, or `time_limit_s` (sim seconds) if that is
    shorter. Nothing is kept between ticks.
    """

    def __init__(
        self,
        scenario: str | ScenarioSpec,
        episode: int,
        wide: WideViewPipeline | None = None,
        *,
        setup: TeamSetup | None = None,
        local: LocalViewCore | None = None,
        proposal: ProposalSource = "wide",
        time_limit_s: float | None = None,
        teammates: Mapping[str, LocalViewCore] | None = None,
    ) -> None:
        self.spec = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
        self.episode = episode
        self.pipeline = wide
        self.setup = setup or TeamSetup.load()
        self.local = local
        self.teammates = dict(teammates or {})
        if self.teammates and local is None:
            raise ValueError("teammates need the first local monitor's core too")
        self.proposal = proposal
        if local is not None and proposal == "wide" and wide is None:
            raise ValueError("a local view fed by the wide view needs the wide view's pipeline")
        limit = self.spec.task.time_limit_s
        self.time_limit_s = limit if time_limit_s is None else min(limit, time_limit_s)
        self.stats = EpisodeStats(self.spec.name, episode)
        self._at_end: list[Callable[[Site], None]] = []

    def at_end(self, finish: Callable[[Site], None]) -> None:
        """Call `finish(site)` when the episode has ended, before the site closes (a judge
        that renders the episode's instants again, as the upper bound does)."""
        self._at_end.append(finish)

    def frames(self) -> Iterator[FrameRecord]:
        for tick in self:
            if tick.wide is not None:
                yield tick.wide

    def __iter__(self) -> Iterator[Tick]:
        spec, stats, core = self.spec, self.stats, self.local
        layout = resolve(spec, self.episode)
        started = time.perf_counter()
        site_config = self.setup.site
        wide_model = site_config.cameras[WIDE].model
        with Site(layout, site_config, episode=self.episode) as site:
            operator = ScriptedOperator(spec, layout, site.config.control_hz, site.config.worker)
            first = site.monitors[0]
            cores: dict[str, LocalViewCore] = {}
            if core is not None:
                cores[first] = core
            for name, teammate in self.teammates.items():
                if name not in site.bases:
                    raise ValueError(f"the site has no local monitor {name!r}")
                cores[name] = teammate
            # the simulator agent numbers a camera's frames from 1
            seq = dict.fromkeys((WIDE, *site.monitors), 0)
            # Half a tick of slack: sim time is a rounded sum of ticks and drifts below k/rate.
            end = self.time_limit_s - 0.5 / site.config.control_hz
            local_period = 1.0 / self.setup.local.rate_hz
            next_local = 0.0
            # The latest of each input since the local views' last tick (their inboxes hold
            # the newest only, DESIGN §2).
            inbox_objects: WideObjects | None = None
            inbox_proposal: RoiProposal | None = None
            inbox_frames: dict[str, RgbdFrame] = {}
            coverage_out: list[Coverage] = []  # published at the last tick, heard at the next
            inbox_task: TaskEstimate | None = None
            while not site.judge.done and site.time < end:
                site.apply_worker_command(operator.command(site.worker_state(), time.time()))
                site.step()
                now = site.time
                for object_id in site.contacts():  # every tick: a brief touch counts too
                    stats.first_contact.setdefault(object_id, now)
                if stats.motion_started is None and _moving(site):
                    stats.motion_started = now
                odometries = {m: site.local_odometry(m) for m in site.monitors}
                odometry = odometries[first]
                due = site.due_cameras()
                t0 = time.perf_counter()
                images: dict[str, CameraImage] = {}
                if WIDE in due:
                    images[WIDE] = site.render(WIDE)
                for name in cores:
                    if name in due:
                        images[name] = site.render(name, links=True)
                truth = site.truth() if images else None  # after the renders: their masks
                stats.render_s += time.perf_counter() - t0
                record = None
                if WIDE in images and truth is not None:
                    seq[WIDE] += 1
                    frame = rgbd_frame(images[WIDE], seq[WIDE], wide_model, sent_wall=time.time())
                    if self.pipeline is not None:
                        for name, odom in odometries.items():  # as the agent hears them
                            self.pipeline.on_teammate(odom, name)
                        record = self._process(frame, truth, stats.frames)
                        stats.process_s += record.process_ms / 1e3
                        stats.frames += 1
                        stats.rejected += bool(record.rejected)
                        if record.output is not None and self.proposal == "wide":
                            inbox_objects = record.output.objects
                            inbox_task = record.output.task or inbox_task
                            if record.output.roi is not None:
                                inbox_proposal = record.output.roi
                    if self.proposal == "reference":
                        from lab.reference import reference_proposal

                        inbox_proposal, inbox_objects = reference_proposal(truth, seq[WIDE])
                monitor_images = {n: im for n, im in images.items() if n in cores}
                for name, image in monitor_images.items():
                    seq[name] += 1
                    inbox_frames[name] = rgbd_frame(
                        image, seq[name], site.renderers[name].model, sent_wall=now
                    )
                local_image = images.get(first) if core is not None else None
                local_tick = None
                if cores and now + 1e-9 >= next_local:
                    next_local = max(next_local + local_period, now + 0.5 * local_period)
                    t1 = time.perf_counter()
                    heard, coverage_out = coverage_out, []
                    for name, monitor_core in cores.items():
                        for msg in heard:
                            if msg.monitor != name:
                                monitor_core.on_coverage(msg, now)
                        for other, odom in odometries.items():
                            if other != name:
                                monitor_core.on_teammate_odometry(other, odom)
                        out = self._tick_local(
                            monitor_core,
                            now,
                            odometries[name],
                            inbox_proposal,
                            inbox_objects,
                            inbox_frames.pop(name, None),
                            inbox_task,
                        )
                        if out.command is not None:
                            site.apply_local_command(out.command, name)
                        if out.coverage is not None:
                            coverage_out.append(out.coverage)
                        if name == first:
                            local_tick = out
                    inbox_proposal = inbox_objects = None
                    inbox_task = None
                    stats.local_s += time.perf_counter() - t1
                yield Tick(
                    scenario=spec.name,
                    episode=self.episode,
                    step=site.step_count,
                    time=now,
                    motion_started=stats.motion_started,
                    truth=truth,
                    wide=record,
                    local_image=local_image,
                    local_tick=local_tick,
                    local=core,
                    odometry=odometry,
                    site=site,
                    monitor_images=monitor_images,
                    monitor_odometry=odometries,
                    operator_phase=operator.phase,
                )
            for finish in self._at_end:
                finish(site)
            stats.sim_s = site.time
            stats.done = site.judge.done or site.time >= end
            stats.success = site.judge.success
            stats.operator_failed = operator.failed
        stats.wall_s = time.perf_counter() - started

    @staticmethod
    def _tick_local(
        core: LocalViewCore,
        now: float,
        odometry: LocalOdometry,
        proposal: RoiProposal | None,
        objects: WideObjects | None,
        frame: RgbdFrame | None,
        task: TaskEstimate | None = None,
    ) -> TickOutput:
        """One step of the local view's agent loop: observe (odometry, proposal, wide
        objects, task mode, frame, in the agent's order), then think."""
        from agents.perception.pipeline import FrameRejected

        core.on_odometry(odometry)
        if proposal is not None:
            core.on_proposal(proposal, now)
        if objects is not None:
            core.on_wide_objects(objects, now)
        if task is not None:
            core.on_task(task, now)
        if frame is not None:
            with contextlib.suppress(FrameRejected):  # the agent drops such a frame
                core.on_frame(frame, now)
        return core.tick(now)

    def _process(self, frame: RgbdFrame, truth: SimTruth, index: int) -> FrameRecord:
        from agents.perception.pipeline import FrameRejected

        pipeline = self.pipeline
        assert pipeline is not None
        t0 = time.perf_counter()
        try:
            output: WideViewOutput | None = pipeline.process(frame, frame.stamp)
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


def _moving(site: Site) -> bool:
    v = site.worker.velocity
    return abs(float(v[0])) > MOTION_SPEED or abs(float(v[2])) > MOTION_TURN


def contact_time(stats: EpisodeStats, object_id: int | None = None) -> float | None:
    """Sim time of the first contact with `object_id` (any object when None)."""
    if object_id is not None:
        return stats.first_contact.get(object_id)
    return min(stats.first_contact.values(), default=None)
