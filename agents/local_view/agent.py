"""The local-view monitor (DESIGN §7): its own camera, the ROI merge, the viewpoint, the base.

Subscribes P/cam/local/rgbd, P/local/base/odom, P/wide/roi, P/wide/objects, P/wide/task and
P/local/override (latest only: each is a state, the newest supersedes the rest); publishes
P/local/roi, P/local/viewpoint and P/local/base/cmd. A local view that starts late asks the
wide view's queryable for the latest proposal. The work itself is `LocalViewCore`; this class
only moves messages between the bus and it, and times the loop.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from agents.local_view.config import LocalViewConfig
from agents.local_view.core import LocalViewCore
from agents.local_view.own_view import PerceptionStep, local_perception
from team import codec, keys
from team.agent import Agent
from team.bus import Inbox
from team.config import REPO_ROOT
from team.messages import RgbdFrame, RoiProposal


class LocalView(Agent[LocalViewConfig]):
    Config = LocalViewConfig

    def setup(self) -> None:
        c = self.config
        self.rate_hz = c.rate_hz
        perception: PerceptionStep | None = None
        if c.own_perception:
            import torch

            from agents.relations.path_table import warm_path_lengths

            torch.set_num_threads(c.torch_threads)
            model_dir = Path(c.model_dir)
            if not model_dir.is_absolute():
                model_dir = REPO_ROOT / model_dir
            own = local_perception(model_dir)  # WeightsError: refuse to start
            # once, here, not in the loop; from the table on disk when it has every pair
            warm_path_lengths(own.classifier.classes, c.relations.semantic_targets)
            perception = own
        self.core = LocalViewCore(c, perception)
        self.frames = self.bus.subscribe(keys.CAM_LOCAL, mode="latest")
        self.odom = self.bus.subscribe(keys.LOCAL_ODOM, mode="latest")
        self.proposals = self.bus.subscribe(keys.WIDE_ROI, mode="latest")
        self.wide_objects = self.bus.subscribe(keys.WIDE_OBJECTS, mode="latest")
        self.tasks = self.bus.subscribe(keys.WIDE_TASK, mode="latest")
        self.overrides = self.bus.subscribe(keys.LOCAL_OVERRIDE, mode="latest")
        self.pub_roi = self.bus.publisher(keys.LOCAL_ROI)
        self.pub_viewpoint = self.bus.publisher(keys.LOCAL_VIEWPOINT)
        self.pub_cmd = self.bus.publisher(keys.LOCAL_BASE_CMD)
        self.frames_rejected = 0
        self.fetched = 0
        # DESIGN §7.1, late joiner: ask for the latest proposal now, and again every few
        # seconds while none is fresh (the wide view may come up after us, or go quiet).
        # The query blocks, so it runs beside the loop; answers reach it through an inbox.
        self.fetched_proposals: Inbox[RoiProposal] = Inbox("latest", wake=self.bus.wake)
        self._want_proposal = threading.Event()
        self._want_proposal.set()
        self._stop_fetching = threading.Event()
        self._fetcher = threading.Thread(
            target=self._fetch_loop, name=f"{self.name}-fetch", daemon=True
        )
        self._fetcher.start()

    def _fetch_loop(self) -> None:
        selector = keys.key(self.team.team, keys.WIDE_ROI)
        while not self._stop_fetching.is_set():
            if self._want_proposal.is_set():
                self._fetch_once(selector)
            self._stop_fetching.wait(self.config.merge.query_retry_s)

    def _fetch_once(self, selector: str) -> None:
        try:
            for _key, payload in self.bus.get(
                selector, timeout_s=self.config.merge.query_timeout_s
            ):
                try:
                    proposal = codec.decode_as(RoiProposal, payload)
                except codec.DecodeError as exc:
                    self.bus.stats.dropped("wide/roi", "malformed", str(exc))
                    continue
                self.fetched_proposals.put(proposal)
                return
        except Exception as exc:  # no route yet, session going down: try again later
            self.log.debug("no latest proposal to fetch (%s: %s)", type(exc).__name__, exc)

    def teardown(self) -> None:
        self._stop_fetching.set()
        self._fetcher.join(timeout=self.config.merge.query_timeout_s + 0.5)

    def step(self) -> None:
        now = time.time()
        with self.sections.section("observe"):
            odom = self.odom.take()
            if odom is not None:
                self.core.on_odometry(odom)
            fetched = self.fetched_proposals.take()
            if fetched is not None:
                self.fetched += 1
                self.core.on_proposal(fetched, now)
            proposal = self.proposals.take()
            if proposal is not None:
                self.core.on_proposal(proposal, now)
            wide = self.wide_objects.take()
            if wide is not None:
                self.core.on_wide_objects(wide, now)
            task = self.tasks.take()
            if task is not None:
                self.core.on_task(task, now)
            override = self.overrides.take()
            if override is not None:
                self.core.on_override(override, now)
            frame = self.frames.take()
            if frame is not None:
                self._on_frame(frame, now)
        with self.sections.section("think"):
            now = time.time()
            if self.core.proposal_fresh(now):
                self._want_proposal.clear()
            else:
                self._want_proposal.set()
            out = self.core.tick(now)
        with self.sections.section("act"):
            if out.command is not None:
                self.pub_cmd.put(out.command)
            self.pub_roi.put(out.roi)
            if out.viewpoint is not None:
                self.pub_viewpoint.put(out.viewpoint)

    def _on_frame(self, frame: RgbdFrame, now: float) -> None:
        if self.core.perception is None:
            self.core.on_frame(frame, now)  # the camera model only
            return
        from agents.perception.pipeline import FrameRejected

        try:
            self.core.on_frame(frame, now)
        except FrameRejected as exc:
            self.frames_rejected += 1
            self.bus.stats.dropped("cam/local/rgbd", "frame_rejected", str(exc))

    def info(self) -> dict[str, str]:
        core = self.core
        merge = core.last_merge
        selection = core.last_selection
        motion = core.last_motion
        lease = core.lease.lease
        info = {
            "mode": "override" if lease is not None else (merge.mode if merge else "none"),
            "based_on": str(merge.based_on) if merge else "-1",
            "roi": ", ".join(f"{m.name}({m.source})" for m in merge.members) if merge else "",
            "frames": str(core.frames_seen),
            "rejected": str(self.frames_rejected),
            "switches": str(core.selector.switches),
            "fetched": str(self.fetched),
            "close_view": str(core.close_view.active),
        }
        if selection is not None:
            x, y, yaw = selection.target
            info["target"] = f"{x:.2f},{y:.2f},{yaw:.2f}"
            info["score"] = f"{selection.score:.3f}"
        if motion is not None:
            info["clearance_m"] = f"{motion.clearance_m:.2f}"
        return info
