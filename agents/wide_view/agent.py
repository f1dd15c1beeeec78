"""The wide-view monitor: RGB-D frames in; objects, relations, ROI, situation, warnings out.

Subscribes P/cam/wide/rgbd (latest only: a late frame is worth nothing), P/local/roi and
P/<m>/base/odom of every local monitor (they are no objects of the site); publishes P/wide/objects,
P/wide/relations, P/wide/roi (and answers queries for the latest proposal, for a local
view that joins late), P/wide/situation, P/wide/task (the robot's task mode) and
P/warning. When frames stop it publishes `stale`, never a silent green.
"""

from __future__ import annotations

import time

from agents.situation import SituationModelError, stale_warning
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import build_pipeline
from team import codec, keys
from team.agent import Agent
from team.config import ConfigError
from team.messages import DangerWarning, RgbdFrame, RoiProposal, WarningLevel
from team.monitors import FIRST_MONITOR, local_monitors, main_monitor


class ModelMissing(ConfigError):  # noqa: N818 - reads as the condition it reports
    """The situation model cannot be used; a restart cannot fix it."""


class WideView(Agent[WideViewConfig]):
    Config = WideViewConfig
    idle_s = 0.05
    # What setup imports lazily: a standby (team.launcher) imports it ahead.
    preload = ("torch", "agents.perception.pipeline", "agents.relations.path_table")

    def setup(self) -> None:
        try:
            self.pipeline = build_pipeline(self.config)
        except SituationModelError as exc:
            raise ModelMissing(f"{exc} (make it with `team train situation`)") from None
        self.frames = self.bus.subscribe(keys.CAM_WIDE, mode="latest")
        monitors = [e.monitor for e in local_monitors(self.team.agents)] or [FIRST_MONITOR]
        # The main monitor's merged ROI: the operator's main view (DESIGN §7).
        main = main_monitor(self.team.agents) or FIRST_MONITOR
        self.merged = self.bus.subscribe(keys.for_monitor(keys.LOCAL_ROI, main), mode="latest")
        # Every local monitor's pose: the wide camera sees them, and they are no objects of
        # the site (DESIGN §7, several local monitors).
        self.teammates = {
            m: self.bus.subscribe(keys.for_monitor(keys.LOCAL_ODOM, m), mode="latest")
            for m in monitors
        }
        self.pub_objects = self.bus.publisher(keys.WIDE_OBJECTS)
        self.pub_relations = self.bus.publisher(keys.WIDE_RELATIONS)
        self.pub_roi = self.bus.publisher(keys.WIDE_ROI)
        self.pub_situation = self.bus.publisher(keys.WIDE_SITUATION)
        self.pub_warning = self.bus.publisher(keys.WARNING)
        self.pub_task = self.bus.publisher(keys.WIDE_TASK)
        self.latest_roi: RoiProposal | None = None
        self.bus.declare_queryable(keys.key(self.team.team, keys.WIDE_ROI), self._latest_roi)
        self.last_frame_wall = time.time()
        self.last_warning: DangerWarning | None = None
        self.frames_processed = 0
        self.frames_rejected = 0

    def _latest_roi(self) -> bytes | None:
        roi = self.latest_roi
        return None if roi is None else codec.encode(roi)

    def step(self) -> None:
        from agents.perception.pipeline import FrameRejected

        merged = self.merged.take()
        if merged is not None:
            self.pipeline.merged = merged
            self._continue_roi_seq(merged.based_on)
        for monitor, inbox in self.teammates.items():
            odometry = inbox.take()
            if odometry is not None:
                self.pipeline.on_teammate(odometry, monitor)
        frame: RgbdFrame | None = self.frames.take()
        now = time.time()
        if frame is None:
            if now - self.last_frame_wall > self.config.frame_timeout_s:
                self._publish_stale(now)
            return
        self.last_frame_wall = now
        try:
            out = self.pipeline.process(frame, now)
        except FrameRejected as exc:
            self.frames_rejected += 1
            self.bus.stats.dropped("cam/wide/rgbd", "frame_rejected", str(exc))
            return
        for name, ms in out.timings_ms.items():
            self.sections.record(name, ms)
        with self.sections.section("publish"):
            self.pub_objects.put(out.objects)
            if out.relations is not None:
                self.pub_relations.put(out.relations)
            if out.roi is not None:
                self.latest_roi = out.roi
                self.pub_roi.put(out.roi)
            if out.situation is not None:
                self.pub_situation.put(out.situation)
            if out.task is not None:
                self.pub_task.put(out.task)
            if out.warning is not None:
                warning = _sent(out.warning)
                self.last_warning = warning
                self.pub_warning.put(warning)
        self.frames_processed += 1

    def _continue_roi_seq(self, based_on: int) -> None:
        """A restarted wide view goes on from the proposal the local view last merged, so
        its first proposals are not taken for old ones (DESIGN §10: faults)."""
        if self.latest_roi is None and based_on > self.pipeline.roi_seq:
            self.pipeline.roi_seq = based_on

    def _publish_stale(self, now: float) -> None:
        """Frames stopped: say so, at most every 0.2 s (DESIGN §6: never a silent green)."""
        last = self.last_warning
        if last is not None and last.level is WarningLevel.STALE and now - last.sent_wall < 0.2:
            return
        age = now - self.last_frame_wall
        warning = stale_warning(
            last,
            f"no camera frame for {age:.1f} s",
            expires_wall=now + self.config.warning_valid_s,
            sent_wall=now,
        )
        self.last_warning = warning
        self.pub_warning.put(warning)

    def info(self) -> dict[str, str]:
        roi = self.latest_roi
        level = self.last_warning.level.value if self.last_warning else "none"
        return {
            "frames": str(self.frames_processed),
            "rejected": str(self.frames_rejected),
            "roi": ", ".join(m.name for m in roi.members) if roi else "",
            "level": level,
            "task": self.pipeline.task.mode.value,
        }


def _sent(warning: DangerWarning) -> DangerWarning:
    import dataclasses

    return dataclasses.replace(warning, sent_wall=time.time())
