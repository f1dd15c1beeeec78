"""The console agent: the team's keys, drained each step and logged to one rerun recording.

Callbacks only decode into inboxes (latest-only for frames, FIFO for the rest);
step() does the logging on the agent's thread, with images rate-limited and
JPEG-compressed. The agents' status is asked for on a thread of its own, so a
slow query never holds up the loop. One explicit `rr.RecordingStream`, no
global rerun state. Three timelines: sim time ("sim_time") from each message's stamp,
which starts again at 0 each episode; the wall clock when the console logged it
("wall_time"), which never goes back; and the simulator's episode index ("episode"),
so a looping `team up` keeps its episodes apart.
"""

from __future__ import annotations

import collections
import datetime
import os
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rerun as rr

from agents.console import paths, scene, text
from agents.console.blueprint import build_blueprint
from agents.console.config import ConsoleConfig
from agents.console.options import display_available, plan_sinks
from agents.console.sinks import OpenedSinks, next_segment, open_sinks
from team import codec, keys
from team.agent import Agent
from team.bus import Inbox
from team.messages import (
    AgentStatus,
    Coverage,
    DangerWarning,
    LocalOdometry,
    MergedRoi,
    Pose2,
    Relations,
    RgbdFrame,
    RoiProposal,
    SimClock,
    SimTruth,
    SituationReport,
    TaskEstimate,
    Viewpoint,
    WarningLevel,
    WideObjects,
    WorkerState,
)
from team.monitors import FIRST_MONITOR, local_monitors

APPLICATION_ID = "gestalt_team"
TIMELINE = "sim_time"
WALL_TIMELINE = "wall_time"
EPISODE_TIMELINE = "episode"
# How long teardown waits for rerun to write what it holds (the runner's stop deadline is 2 s).
FLUSH_TIMEOUT_S = 1.0
# Draw the wide image's frame at this size until a frame has told the real one.
DEFAULT_IMAGE_SIZE = (640, 480)
# Samples a FIFO inbox holds between two steps; a step drains them all.
FIFO_DEPTH = 256
# The status query's own timeout; short, so a stop never waits long for it.
STATUS_QUERY_TIMEOUT_S = 0.5


class Console(Agent[ConsoleConfig]):
    Config = ConsoleConfig
    idle_s = 0.1  # wakes on every sample; at least this often for the warning's expiry

    def setup(self) -> None:
        cfg = self.config
        self.recording = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        default_record_path = self._default_record_path()  # once: it may hold the time
        # The display is a fact of this host, not a setting: read here, once.
        plan = plan_sinks(
            viewer=cfg.viewer,
            serve=cfg.serve,
            record_path=cfg.record_path,
            default_record_path=default_record_path,
            display=display_available(os.environ),
        )
        self.sinks: OpenedSinks = open_sinks(self.recording, plan, cfg, default_record_path)
        for line in self.sinks.lines:
            print(f"console: {line}", flush=True)
        # Every local monitor of the team file (DESIGN §7): `local` first, then by name.
        self.monitors = [e.monitor for e in local_monitors(self.team.agents)] or [FIRST_MONITOR]
        self._segment_due = time.monotonic() + (cfg.record_segment_s or float("inf"))
        self._start_segment()

        bus = self.bus
        self.cam_wide: Inbox[RgbdFrame] = bus.subscribe(keys.CAM_WIDE, mode="latest")
        self.cam_local: Inbox[RgbdFrame] = bus.subscribe(keys.CAM_LOCAL, mode="latest")
        self.objects: Inbox[WideObjects] = self._fifo(keys.WIDE_OBJECTS)
        self.relations: Inbox[Relations] = self._fifo(keys.WIDE_RELATIONS)
        self.rois: Inbox[RoiProposal] = self._fifo(keys.WIDE_ROI)
        self.merged: Inbox[MergedRoi] = self._fifo(keys.LOCAL_ROI)
        self.situations: Inbox[SituationReport] = self._fifo(keys.WIDE_SITUATION)
        self.tasks: Inbox[TaskEstimate] = bus.subscribe(keys.WIDE_TASK, mode="latest")
        self.warnings: Inbox[DangerWarning] = self._fifo(keys.WARNING)
        self.viewpoints: Inbox[Viewpoint] = self._fifo(keys.LOCAL_VIEWPOINT)
        self.odometry: Inbox[LocalOdometry] = self._fifo(keys.LOCAL_ODOM)
        self.worker: Inbox[WorkerState] = self._fifo(keys.WORKER_STATE)
        # The other monitors' cameras and bases, and who covers what (several monitors only).
        others = [m for m in self.monitors if m != FIRST_MONITOR]
        self.cam_others: dict[str, Inbox[RgbdFrame]] = {
            m: bus.subscribe(keys.for_monitor(keys.CAM_LOCAL, m), mode="latest") for m in others
        }
        self.odom_others: dict[str, Inbox[LocalOdometry]] = {
            m: bus.subscribe(keys.for_monitor(keys.LOCAL_ODOM, m), mode="latest") for m in others
        }
        self.coverage_in: dict[str, Inbox[Coverage]] = (
            {
                m: bus.subscribe(keys.for_monitor(keys.LOCAL_COVERAGE, m), mode="latest")
                for m in self.monitors
            }
            if others
            else {}
        )
        self.last_coverage: dict[str, Coverage] = {}
        # Ground truth is only drawn on the map: the newest is all it needs.
        self.truth: Inbox[SimTruth] = bus.subscribe(keys.SIM_TRUTH, mode="latest")
        # The episode index only; the newest clock is all it needs.
        self.clock: Inbox[SimClock] = bus.subscribe(keys.SIM_CLOCK, mode="latest")
        self.episode = 0
        self.statuses: Inbox[dict[str, AgentStatus]] = Inbox("latest")

        # What the overlays need from other keys: the latest of each.
        self.last_objects: WideObjects | None = None
        self.last_roi: RoiProposal | None = None
        self.last_merged: MergedRoi | None = None
        self.last_local_frame: RgbdFrame | None = None
        self.last_warning: DangerWarning | None = None
        self.shown_level: WarningLevel | None = None
        self.wide_size = DEFAULT_IMAGE_SIZE
        self.last_stamp: float | None = None
        self.image_due = {keys.CAM_WIDE.suffix: 0.0, keys.CAM_LOCAL.suffix: 0.0}
        self.image_due.update(
            {keys.for_monitor(keys.CAM_LOCAL, m).suffix: 0.0 for m in self.cam_others}
        )
        self.trail: collections.deque[Pose2] = collections.deque(maxlen=max(cfg.trail_length, 1))
        # The map logs the newest of its messages at most at map_rate_hz.
        self.map_due = 0.0
        self.map_pending_worker: WorkerState | None = None
        self.map_pending_odometry: LocalOdometry | None = None
        self.map_pending_objects: WideObjects | None = None
        self.series_named: set[int] = set()
        self.known_agents: set[str] = set()
        # Archetypes logged per top-level entity (cam, wide, local, map, ...) and images per camera.
        self.logged: collections.Counter[str] = collections.Counter()
        self.images_logged: collections.Counter[str] = collections.Counter()

        self._log_static()
        self._stop_status = threading.Event()
        self._status_thread = threading.Thread(
            target=self._poll_status, name="console-status", daemon=True
        )
        self._status_thread.start()

    def _fifo(self, topic: keys.Topic) -> Inbox[Any]:
        # Every sample of these matters (a warning, a ROI change); they are small.
        return self.bus.subscribe(topic, mode="fifo", depth=FIFO_DEPTH)

    def _default_record_path(self) -> Path:
        if self.config.run_dir:
            return Path(self.config.run_dir) / "team.rrd"
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        return Path(self.team.launcher.runs_dir) / stamp / "team.rrd"

    def _start_segment(self) -> None:
        """What every file of the run begins with: the layout and the run's name."""
        self.recording.send_blueprint(build_blueprint(self.config, self.monitors))
        self.recording.send_recording_name(f"team {self.team.team} · {self.team.scenario}")

    def _rotate_file(self, now: float) -> None:
        """Every record_segment_s, go on in a new file (bounded memory; whole segments)."""
        if now < self._segment_due:
            return
        self._segment_due = now + self.config.record_segment_s
        path = next_segment(self.recording, self.sinks)
        if path is None:
            return
        self._start_segment()
        self.recording.log(paths.MAP, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.series_named.clear()  # the series' styles again, in this file too
        print(f"console: the run goes on in {path}", flush=True)

    def _log_static(self) -> None:
        rec = self.recording
        rec.log(paths.MAP, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for line in self.sinks.lines:
            rec.log(paths.CONSOLE_LOG, rr.TextLog(line, level="INFO"))
        self._log_all(scene.warning_signal(None, time.time(), *self.wide_size))
        rec.log(paths.WARNING, scene.markdown(text.warning_markdown(None, time.time())))

    # --- the loop --------------------------------------------------------------

    def step(self) -> None:
        now_wall = time.time()
        clock = self.clock.take()
        if clock is not None:
            self.episode = clock.episode
        sections: tuple[tuple[str, Callable[[], None]], ...] = (
            ("warning", lambda: self._warning(now_wall)),  # first: the operator's safety
            ("images", lambda: self._images(time.monotonic())),
            ("wide", self._wide),
            ("local", self._local),
            ("map", self._map),
            ("status", self._status),
            ("segment", lambda: self._rotate_file(time.monotonic())),
        )
        for name, section in sections:
            # One section's fault (an odd but valid message) must not starve the others.
            try:
                with self.sections.section(name):
                    section()
            except Exception as exc:
                detail = f"{type(exc).__name__}: {exc}"
                self.bus.stats.dropped(f"console/{name}", "log_error", detail)

    def _at(self, stamp: float) -> None:
        self.recording.set_time(TIMELINE, duration=stamp)
        self.recording.set_time(WALL_TIMELINE, timestamp=time.time())
        self.recording.set_time(EPISODE_TIMELINE, sequence=self.episode)
        self.last_stamp = stamp

    def _log_all(self, logs: list[scene.Log]) -> None:
        for path, archetype in logs:
            self.recording.log(path, archetype)
            self.logged[path.split("/", 1)[0]] += 1

    def _images(self, now: float) -> None:
        period = 1.0 / self.config.image_rate_hz
        for inbox, topic in ((self.cam_wide, keys.CAM_WIDE), (self.cam_local, keys.CAM_LOCAL)):
            # Not due yet: leave the frame in its latest-only inbox (a newer one replaces it).
            if now < self.image_due[topic.suffix]:
                continue
            frame = inbox.take()
            if frame is None:
                continue
            self.image_due[topic.suffix] = now + period
            self._frame(frame, topic)
            self.images_logged[topic.suffix] += 1
        for monitor, inbox in self.cam_others.items():
            suffix = keys.for_monitor(keys.CAM_LOCAL, monitor).suffix
            if now < self.image_due[suffix]:
                continue
            frame = inbox.take()
            if frame is None:
                continue
            self.image_due[suffix] = now + period
            self._at(frame.stamp)
            logs = [(suffix, scene.image(frame, self.config.jpeg_quality))]
            self._log_all(logs + scene.camera_on_map(paths.on_map(f"cam/{monitor}"), frame))
            self.images_logged[suffix] += 1

    def _frame(self, frame: RgbdFrame, topic: keys.Topic) -> None:
        wide = topic is keys.CAM_WIDE
        self._at(frame.stamp)
        image_path = paths.WIDE_IMAGE if wide else paths.LOCAL_IMAGE
        logs: list[scene.Log] = [(image_path, scene.image(frame, self.config.jpeg_quality))]
        if self.config.log_depth:
            logs.append((paths.WIDE_DEPTH if wide else paths.LOCAL_DEPTH, scene.depth(frame)))
        camera = paths.MAP_WIDE_CAMERA if wide else paths.MAP_LOCAL_CAMERA
        logs += scene.camera_on_map(camera, frame)
        if wide:
            if (frame.width, frame.height) != self.wide_size:
                self.wide_size = (frame.width, frame.height)
                logs += scene.warning_signal(self.last_warning, time.time(), *self.wide_size)
        else:
            self.last_local_frame = frame
            if self.last_merged is not None:
                logs += scene.merged_overlay(self.last_merged, frame)
        self._log_all(logs)

    def _wide(self) -> None:
        for objects in self.objects.drain():
            self.last_objects = objects
            self._at(objects.stamp)
            self._log_all(scene.wide_overlays(objects, self._roi_ids()))
            self.map_pending_objects = objects
            if self.last_roi is not None:
                self._log_all(scene.roi_overlay(self.last_roi, objects))
        for proposal in self.rois.drain():
            self.last_roi = proposal
            self._at(proposal.stamp)
            self._log_all([(paths.ROI, scene.markdown(text.roi_markdown(proposal)))])
            self._log_all(scene.roi_overlay(proposal, self.last_objects))
            self._log_all(scene.map_roi(proposal))
        for relations in self.relations.drain():
            self._at(relations.stamp)
            ids = self._roi_ids()
            new_series = scene.series_styles(relations, self.series_named)
            for path, style in new_series:
                self.recording.log(path, style, static=True)
            self.series_named.update(e.id for e in relations.entries)
            self._log_all(scene.relation_chart(relations, ids))
            self._log_all(scene.relation_series(relations))
        for report in self.situations.drain():
            self._at(report.stamp)
            self._log_all([(paths.SITUATION, scene.markdown(text.situation_markdown(report)))])
        task = self.tasks.take()
        if task is not None:
            self._at(task.stamp)
            self._log_all([(paths.TASK, scene.markdown(text.task_markdown(task)))])

    def _local(self) -> None:
        for merged in self.merged.drain():
            self.last_merged = merged
            self._at(merged.stamp)
            self._log_all([(paths.LOCAL_ROI, scene.markdown(text.merged_markdown(merged)))])
            self._log_all(scene.merged_overlay(merged, self.last_local_frame))
            self._log_all(scene.map_merged_roi(merged))
        for viewpoint in self.viewpoints.drain():
            self._at(viewpoint.stamp)
            self._log_all([(paths.VIEWPOINT, scene.markdown(text.viewpoint_markdown(viewpoint)))])
            self._log_all(scene.map_viewpoint(viewpoint, self.config.max_candidates))

    def _warning(self, now_wall: float) -> None:
        fresh = self.warnings.drain()
        for warning in fresh:
            self.last_warning = warning
            self._at(warning.stamp)
            self.recording.log(paths.THETA_DANGER, rr.Scalars([warning.theta_danger]))
        level = text.effective_level(self.last_warning, now_wall)
        if not fresh and level is self.shown_level:
            return
        # A fresh warning redraws the panel; an expired one turns it stale, never silently green.
        self._log_all(
            [(paths.WARNING, scene.markdown(text.warning_markdown(self.last_warning, now_wall)))]
        )
        self._log_all(scene.warning_signal(self.last_warning, now_wall, *self.wide_size))
        if level is not self.shown_level:
            sentence = self.last_warning.sentence if self.last_warning is not None else ""
            line = f"{level.value.upper()}" + (f": {sentence}" if sentence else "")
            if level is WarningLevel.STALE and self.last_warning is not None:
                line = "STALE: the warning expired without a newer one"
            self.recording.log(
                paths.WARNING_LOG,
                rr.TextLog(line, level=scene.LEVEL_LOG[level], color=scene.LEVEL_RGB[level]),
            )
            self.shown_level = level

    def _map(self) -> None:
        # Drained every step (FIFO inboxes must not fill), logged at the map's rate: the
        # newest state of each robot, so the map never ends on a stale pose.
        for fresh_state in self.worker.drain():
            self.map_pending_worker = fresh_state
        for fresh_odometry in self.odometry.drain():
            self.map_pending_odometry = fresh_odometry
        now = time.monotonic()
        if now < self.map_due:
            return  # the truth stays in its latest-only inbox
        self.map_due = now + 1.0 / self.config.map_rate_hz
        state, self.map_pending_worker = self.map_pending_worker, None
        if state is not None:
            self._at(state.stamp)
            self._log_all(scene.map_worker(state, self.config.robot_size))
            self._log_all([(paths.WORKER, scene.markdown(text.worker_markdown(state)))])
        odometry, self.map_pending_odometry = self.map_pending_odometry, None
        if odometry is not None:
            self._at(odometry.stamp)
            self.trail.append(odometry.pose)
            trail = list(self.trail) if self.config.trail_length else []
            self._log_all(scene.map_local_robot(odometry.pose, self.config.local_robot_size, trail))
        objects, self.map_pending_objects = self.map_pending_objects, None
        if objects is not None:
            self._at(objects.stamp)
            self._log_all(scene.map_objects(objects, self._roi_ids()))
        for index, monitor in enumerate(self.monitors):
            inbox = self.odom_others.get(monitor)
            other = inbox.take() if inbox is not None else None
            if other is not None:
                self._at(other.stamp)
                size = self.config.local_robot_size
                self._log_all(scene.map_monitor(monitor, index, other.pose, size))
        self._coverage()
        truth = self.truth.take()
        if truth is not None:
            self._at(truth.stamp)
            self._log_all(scene.map_truth(truth, self.config.robot_size))

    def _coverage(self) -> None:
        fresh = False
        for monitor, inbox in self.coverage_in.items():
            cov = inbox.take()
            if cov is not None:
                self.last_coverage[monitor] = cov
                fresh = True
        if not fresh:
            return
        now = time.time()
        live = [
            (i, self.last_coverage[m])
            for i, m in enumerate(self.monitors)
            if m in self.last_coverage and self.last_coverage[m].expires_wall > now
        ]
        positions: dict[int, Any] = {}
        if self.last_objects is not None:
            positions.update({o.id: o.position for o in self.last_objects.objects})
        if self.last_roi is not None:
            positions.update({m.id: m.position for m in self.last_roi.members})
        self._log_all(scene.map_coverage(live, positions))
        rows = ["| monitor | covers | target |", "|---|---|---|"]
        for _, cov in live:
            members = ", ".join(f"#{i}" for i in cov.members) or "-"
            x, y, yaw = cov.target
            main = " (main)" if cov.main else ""
            rows.append(f"| {cov.monitor}{main} | {members} | {x:.2f}, {y:.2f}, {yaw:.2f} |")
        self._log_all([(paths.COVERAGE, scene.markdown("\n".join(rows)))])

    def _status(self) -> None:
        statuses = self.statuses.take()
        if statuses is None:
            return
        if self.last_stamp is not None:
            self._at(self.last_stamp)
        self._log_all([(paths.AGENTS, scene.markdown(text.status_markdown(statuses)))])
        names = set(statuses)
        for name in sorted(names - self.known_agents):
            self.recording.log(
                paths.CONSOLE_LOG, rr.TextLog(f"agent {name} answered", level="INFO")
            )
        for name in sorted(self.known_agents - names):
            self.recording.log(
                paths.CONSOLE_LOG, rr.TextLog(f"agent {name} no longer answers", level="WARN")
            )
        self.known_agents = names

    def _roi_ids(self) -> set[int]:
        return {m.id for m in self.last_roi.members} if self.last_roi is not None else set()

    # --- status polling, off the loop ----------------------------------------------

    def _poll_status(self) -> None:
        selector = keys.agent_status(self.team.team, "*")
        period = self.config.status_period_s
        while not self._stop_status.wait(period):
            found: dict[str, AgentStatus] = {}
            try:
                for _key, payload in self.bus.get(selector, timeout_s=STATUS_QUERY_TIMEOUT_S):
                    try:
                        status = codec.decode_as(AgentStatus, payload)
                    except codec.DecodeError as exc:
                        self.bus.stats.dropped("agents/*/status", "malformed", str(exc))
                        continue
                    found[status.name] = status
            except Exception as exc:  # the session closing under us at shutdown
                if self._stop_status.is_set():
                    return
                self.bus.stats.dropped("agents/*/status", "query", f"{type(exc).__name__}: {exc}")
                continue
            self.statuses.put(found)

    # --- lifecycle ------------------------------------------------------------------

    def info(self) -> dict[str, str]:
        # Called from Zenoh's thread while step() counts: work on copies.
        info = {k: str(v) for k, v in sorted(dict(self.logged).items())}
        info.update({f"images {k}": str(v) for k, v in sorted(dict(self.images_logged).items())})
        if self.sinks.record_path is not None:
            info["record"] = str(self.sinks.record_path)
        if self.sinks.web_url is not None:
            info["web"] = self.sinks.web_url
        if self.sinks.viewer_url is not None:
            info["viewer"] = self.sinks.viewer_url
        info["level"] = text.effective_level(self.last_warning, time.time()).value
        return info

    def teardown(self) -> None:
        stop: threading.Event | None = getattr(self, "_stop_status", None)
        if stop is not None:
            stop.set()
            self._status_thread.join(timeout=STATUS_QUERY_TIMEOUT_S + 0.1)
        recording: Any = getattr(self, "recording", None)
        sinks: OpenedSinks | None = getattr(self, "sinks", None)
        if recording is None:
            return
        try:
            recording.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as exc:  # a viewer that went away: the file still has everything
            self.log.warning("flush: %s", exc)
        # Closes the file with its footer (and the viewer connection / server).
        recording.disconnect()
        if sinks is not None and sinks.record_path is not None:
            print(f"console: the run is in {sinks.record_path}", flush=True)
