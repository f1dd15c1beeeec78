"""The local-view monitor (DESIGN §7): its own camera, the ROI merge, the viewpoint, the base.

Local monitor m (`local` for the team file's first, DESIGN §2) subscribes P/cam/<m>/rgbd,
P/<m>/base/odom, P/wide/roi, P/wide/objects, P/wide/task and P/<m>/override (latest only:
each is a state, the newest supersedes the rest); publishes P/<m>/roi, P/<m>/viewpoint and
P/<m>/base/cmd. A local view that starts late asks the wide view's queryable for the latest
proposal. In a team of several monitors it also hears its teammates' P/<m>/coverage and
P/<m>/base/odom and their liveliness tokens, and publishes its own P/<m>/coverage: they share
the ROI out (coverage.py). The work itself is `LocalViewCore`; this class only moves messages
between the bus and it, and times the loop.
"""

from __future__ import annotations

import dataclasses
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
from team.messages import Coverage, LocalOdometry, RgbdFrame, RoiProposal
from team.monitors import FIRST_MONITOR, local_monitors, main_monitor


class LocalView(Agent[LocalViewConfig]):
    Config = LocalViewConfig
    # What setup imports lazily: a standby (team.launcher) imports it ahead.
    preload = ("torch", "agents.perception.pipeline", "agents.relations.path_table")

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
        # Which monitor this agent is (DESIGN §2): `local` for the team file's first.
        entries = {e.agent: e for e in local_monitors(self.team.agents)}
        me = entries.get(self.name)
        self.monitor = me.monitor if me is not None else FIRST_MONITOR

        def mine(topic: keys.Topic) -> keys.Topic:
            return keys.for_monitor(topic, self.monitor)

        self.frames = self.bus.subscribe(mine(keys.CAM_LOCAL), mode="latest")
        self.odom = self.bus.subscribe(mine(keys.LOCAL_ODOM), mode="latest")
        self.proposals = self.bus.subscribe(keys.WIDE_ROI, mode="latest")
        self.wide_objects = self.bus.subscribe(keys.WIDE_OBJECTS, mode="latest")
        self.tasks = self.bus.subscribe(keys.WIDE_TASK, mode="latest")
        self.overrides = self.bus.subscribe(mine(keys.LOCAL_OVERRIDE), mode="latest")
        self.pub_roi = self.bus.publisher(mine(keys.LOCAL_ROI))
        self.pub_viewpoint = self.bus.publisher(mine(keys.LOCAL_VIEWPOINT))
        self.pub_cmd = self.bus.publisher(mine(keys.LOCAL_BASE_CMD))
        # Several monitors (DESIGN §7): the teammates' coverage and odometry, ours out.
        self.teammate_agents = {
            e.agent: e.monitor for e in entries.values() if e.agent != self.name
        }
        self.coverage_in: dict[str, Inbox[Coverage]] = {}
        self.teammate_odom: dict[str, Inbox[LocalOdometry]] = {}
        self.pub_coverage = None
        self._watcher: threading.Thread | None = None
        if self.teammate_agents:
            main = main_monitor(self.team.agents)
            known = [e.monitor for e in entries.values()]
            self.core.enable_coverage(self.monitor, known, main, c.coverage)
            for m in self.teammate_agents.values():
                self.coverage_in[m] = self.bus.subscribe(
                    keys.for_monitor(keys.LOCAL_COVERAGE, m), mode="fifo", depth=8
                )
                self.teammate_odom[m] = self.bus.subscribe(
                    keys.for_monitor(keys.LOCAL_ODOM, m), mode="latest"
                )
            self.pub_coverage = self.bus.publisher(mine(keys.LOCAL_COVERAGE))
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
        # Liveliness: who of the teammates is there, asked beside the loop (the query blocks);
        # a killed teammate's token goes with its session, before its coverage expires.
        self._alive_monitors: list[str] | None = None
        if self.teammate_agents:
            self._watcher = threading.Thread(
                target=self._watch_teammates, name=f"{self.name}-alive", daemon=True
            )
            self._watcher.start()

    def _watch_teammates(self) -> None:
        prefix = keys.agent_token(self.team.team, "")
        period = self.core.coverage.params.liveliness_period_s if self.core.coverage else 0.5
        while not self._stop_fetching.is_set():
            try:
                agents = {k[len(prefix) :] for k in self.bus.alive(f"{prefix}*", period)}
                self._alive_monitors = [m for a, m in self.teammate_agents.items() if a in agents]
                self.bus.wake.set()
            except Exception as exc:  # no route yet, session going down: ask again
                self.log.debug("liveliness query failed (%s: %s)", type(exc).__name__, exc)
            self._stop_fetching.wait(period)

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
        if self._watcher is not None:
            self._watcher.join(timeout=1.5)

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
            self._observe_teammates(now)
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
            if out.coverage is not None and self.pub_coverage is not None:
                self.pub_coverage.put(out.coverage)

    def _observe_teammates(self, now: float) -> None:
        alive, self._alive_monitors = self._alive_monitors, None
        if alive is not None:
            self.core.on_alive(alive)
        for monitor, odometry in self.teammate_odom.items():
            odom = odometry.take()
            if odom is not None:
                self.core.on_teammate_odometry(monitor, odom)
        for monitor, coverage in self.coverage_in.items():
            for msg in coverage.drain():
                # A message on m's key in another's name is nobody's promise.
                named = msg if msg.monitor == monitor else dataclasses.replace(msg, monitor="?")
                if not self.core.on_coverage(named, now):
                    self.bus.stats.count("coverage_ignored")

    def _on_frame(self, frame: RgbdFrame, now: float) -> None:
        if self.core.perception is None:
            self.core.on_frame(frame, now)  # the camera model only
            return
        from agents.perception.pipeline import FrameRejected

        try:
            self.core.on_frame(frame, now)
        except FrameRejected as exc:
            self.frames_rejected += 1
            self.bus.stats.dropped(f"cam/{self.monitor}/rgbd", "frame_rejected", str(exc))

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
            "perception_skipped": str(core.perception_gate.skipped),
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
        info["monitor"] = self.monitor
        cov = core.coverage
        if cov is not None:
            info["covers"] = (
                "all" if cov.assigned is None else ",".join(str(i) for i in sorted(cov.assigned))
            )
            info["main"] = str(cov.main)
            info["teammates_heard"] = ",".join(sorted(cov.book.heard))
            info["coverage_ignored"] = str(sum(cov.book.ignored.values()))
            info["teammates_lost"] = str(cov.book.losses)
        return info
