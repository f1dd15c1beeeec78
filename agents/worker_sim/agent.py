"""The simulator agent: the site on the bus, publishing what real sensors and drivers would.

Publishes P/cam/wide/rgbd and P/cam/<m>/rgbd (colour, depth, K, pose: nothing
else), P/worker/state, P/<m>/base/odom, P/sim/clock, and P/sim/truth (for
evaluation and the console only), for every local monitor m of the team file (one omni
base and camera each; `local` alone by default). Obeys P/worker/cmd and P/<m>/base/cmd:
every command is checked by the site (NaN, absurd magnitudes, wrong arm size);
a sample that does not even decode is a rejected command too. Either way the
robot stops and the rejection is counted and logged. The work is `Site`; this
class moves messages between the bus and it and paces it to real time. SIGUSR1 /
SIGUSR2 stop the wide / local camera's stream for `stream_stop_s`, a fault drill
for `team chaos`.
"""

from __future__ import annotations

import collections
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from agents.worker_sim.camera import CameraModel, rgbd_frame
from agents.worker_sim.config import CameraSettings, WorkerSimConfig
from agents.worker_sim.scenario import ScenarioSpec, load_scenario, resolve
from agents.worker_sim.site import LOCAL, WIDE, CameraConfig, Site, SiteConfig
from team import keys
from team.agent import Agent
from team.bus import Inbox
from team.config import TeamConfig
from team.messages import LocalBaseCommand, SimClock, WorkerCommand
from team.monitors import local_monitors

#: The agent kinds that watch the site: the first episode waits for them (hold_until_monitors).
MONITOR_KINDS = frozenset({"wide_view", "local_view"})
#: How often the held simulator asks who has announced itself (s).
HOLD_POLL_S = 0.2
#: The fault drill's signals: the camera whose stream each one stops for a while.
STREAM_STOP_SIGNALS = {signal.SIGUSR1: WIDE, signal.SIGUSR2: LOCAL}


@dataclass(frozen=True, slots=True)
class Rejected:
    """A command sample that failed to decode: it stops the robot like a bad value."""

    reason: str


def site_config(c: WorkerSimConfig, monitors: Sequence[str] = (LOCAL,)) -> SiteConfig:
    """The site of these settings with one omni base and local camera per monitor."""

    def camera(s: CameraSettings) -> CameraConfig:
        return CameraConfig(CameraModel(s.width, s.height, depth_noise=s.depth_noise), s.rate_hz)

    cameras = {}
    if c.wide.enabled:
        cameras[WIDE] = camera(c.wide)
    if c.local.enabled:
        for monitor in monitors:
            cameras[monitor] = camera(c.local)
    return SiteConfig(
        physics_hz=c.physics_hz,
        control_hz=c.control_hz,
        deadman_s=c.deadman_s,
        cameras=cameras,
        monitors=tuple(monitors),
    )


def team_monitors(team: TeamConfig) -> tuple[str, ...]:
    """The local monitors the site must hold: every one the team file lists, enabled here
    or not (one may run on another host); `local` alone in a team without any."""
    return tuple(e.monitor for e in local_monitors(team.agents)) or (LOCAL,)


class WorkerSim(Agent[WorkerSimConfig]):
    Config = WorkerSimConfig

    def setup(self) -> None:
        c = self.config
        self.spec: ScenarioSpec = load_scenario(c.scenario or self.team.scenario)  # or refuse
        self.rate_hz = c.control_hz * c.real_time_factor
        self.monitors = team_monitors(self.team)
        self.site_config = site_config(c, self.monitors)
        self.episode = c.first_episode
        self.site = self._new_site()
        self.frame_seq: collections.Counter[str] = collections.Counter()
        self.done_at: float | None = None
        self.next_truth = 0.0
        self.rejected_decode = 0
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self.measured_rtf = c.real_time_factor

        bus = self.bus
        self.pub_frame = {WIDE: bus.publisher(keys.CAM_WIDE, compress=c.compress)}
        for m in self.monitors:
            cam = keys.for_monitor(keys.CAM_LOCAL, m)
            self.pub_frame[m] = bus.publisher(cam, compress=c.compress)
        self.pub_clock = bus.publisher(keys.SIM_CLOCK)
        self.pub_truth = bus.publisher(keys.SIM_TRUTH)
        self.pub_state = bus.publisher(keys.WORKER_STATE)
        self.pub_odom = {
            m: bus.publisher(keys.for_monitor(keys.LOCAL_ODOM, m)) for m in self.monitors
        }
        # FIFO, not latest: a malformed sample between two good ones must still stop the robot.
        self.worker_cmds: Inbox[WorkerCommand | Rejected] = self._commands(keys.WORKER_CMD)
        self.local_cmds: dict[str, Inbox[LocalBaseCommand | Rejected]] = {
            m: self._commands(keys.for_monitor(keys.LOCAL_BASE_CMD, m)) for m in self.monitors
        }
        self.acks = bus.subscribe(keys.WIDE_OBJECTS, mode="latest") if c.lock_step else None
        self.awaiting: tuple[int, float] | None = None  # (wide frame seq, wall deadline)
        self.lock_step_timeouts = 0
        self.holding: set[str] = set()  # monitors the first episode still waits for
        self._hold_deadline = 0.0
        self._presence: threading.Thread | None = None
        self._stop_watching = threading.Event()
        if c.hold_until_monitors:
            self._hold_for_monitors()
        self.stream_stopped_until: dict[str, float] = {}  # camera -> wall (monotonic)
        if threading.current_thread() is threading.main_thread():  # signals: main thread only
            for signum in STREAM_STOP_SIGNALS:
                signal.signal(signum, self._stop_stream)

    def _stop_stream(self, signum: int, _frame: Any) -> None:
        """The drill: the camera sends nothing for a while (the handler only notes when)."""
        camera = STREAM_STOP_SIGNALS[signal.Signals(signum)]
        self.stream_stopped_until[camera] = time.monotonic() + self.config.stream_stop_s

    def _hold_for_monitors(self) -> None:
        """Hold the first step until the team file's monitors have announced themselves
        (their liveliness tokens: they are set up and listening)."""
        monitors = {n for n, s in self.team.agents.items() if s.enabled and s.kind in MONITOR_KINDS}
        if not monitors:
            return
        self.holding = set(monitors)
        self._hold_deadline = time.monotonic() + self.config.hold_timeout_s
        # The query blocks, so it runs beside the loop; the loop only reads `holding`.
        self._presence = threading.Thread(
            target=self._watch_presence, name=f"{self.name}-hold", daemon=True
        )
        self._presence.start()
        self.log.info("holding the first episode until %s announce", ", ".join(sorted(monitors)))

    def _watch_presence(self) -> None:
        prefix = keys.agent_token(self.team.team, "")
        while self.holding and not self._stop_watching.is_set():
            try:
                alive = {key[len(prefix) :] for key in self.bus.alive(f"{prefix}*", 0.5)}
            except Exception as exc:  # no route yet, session going down: ask again
                self.log.debug("presence query failed (%s: %s)", type(exc).__name__, exc)
                alive = set()
            self.holding = self.holding - alive
            if self.holding:
                self._stop_watching.wait(HOLD_POLL_S)
        self.bus.wake.set()

    def _held(self) -> bool:
        """True while the first episode still waits for a monitor."""
        if not self.holding:
            return False
        if time.monotonic() < self._hold_deadline:
            return True
        self.log.warning(
            "starting the first episode without %s: not announced within %.0f s",
            ", ".join(sorted(self.holding)),
            self.config.hold_timeout_s,
        )
        self.holding = set()
        return False

    def _release(self) -> None:
        """The monitors are there (or the wait timed out): the episode's clock starts now."""
        if self._presence is not None:
            self._stop_watching.set()
            self._presence = None
            self.log.info("every monitor announced itself: the first episode starts")
            self._wall0, self._sim0 = time.monotonic(), self.site.time

    def _new_site(self) -> Site:
        layout = resolve(self.spec, self.episode)
        return Site(layout, self.site_config, episode=self.episode)

    def _commands(self, topic: keys.Topic) -> Inbox[Any]:
        """Commands in order; a malformed one arrives as `Rejected` (the robot stops)."""
        label = topic.suffix
        return self.bus.subscribe(
            topic,
            mode="fifo",
            depth=16,
            on_malformed=lambda reason: Rejected(f"{label}: {reason}"),
        )

    # --- the loop ---------------------------------------------------------------

    def _waiting_for_monitors(self) -> bool:
        """Lock-step: hold the sim until the wide view has consumed the last wide frame."""
        if self.awaiting is None or self.acks is None:
            return False
        seq, deadline = self.awaiting
        ack = self.acks.take()
        if ack is not None and ack.frame_seq >= seq:
            self.awaiting = None
            return False
        if time.monotonic() >= deadline:
            self.lock_step_timeouts += 1
            self.awaiting = None
            return False
        return True

    def step(self) -> None:
        if self._held():
            return
        if self._presence is not None:
            self._release()
        if self._waiting_for_monitors():
            return
        site = self.site
        with self.sections.section("observe"):
            for cmd in self.worker_cmds.drain():
                if isinstance(cmd, Rejected):
                    self._reject(cmd)
                elif not site.apply_worker_command(cmd):
                    self.log.warning("rejected a worker command: %s", site.last_rejection)
            for monitor, inbox in self.local_cmds.items():
                for lcmd in inbox.drain():
                    if isinstance(lcmd, Rejected):
                        self._reject(lcmd)
                    elif not site.apply_local_command(lcmd, monitor):
                        self.log.warning("rejected a base command: %s", site.last_rejection)
        with self.sections.section("physics"):
            site.step()
        with self.sections.section("publish_state"):
            self._measure_rtf()
            self.pub_state.put(site.worker_state())
            for monitor, pub in self.pub_odom.items():
                pub.put(site.local_odometry(monitor))
            self.pub_clock.put(
                SimClock(
                    stamp=site.time,
                    step=site.step_count,
                    real_time_factor=round(self.measured_rtf, 3),
                    scenario=self.spec.name,
                    episode=self.episode,
                )
            )
        for camera in site.due_cameras():
            if time.monotonic() < self.stream_stopped_until.get(camera, 0.0):
                continue
            with self.sections.section(f"render_{camera}"):
                image = site.render(camera)
            with self.sections.section("publish_frame"):
                self.frame_seq[camera] += 1
                model = self.site_config.cameras[camera].model
                frame = rgbd_frame(image, self.frame_seq[camera], model, sent_wall=time.time())
                self.pub_frame[camera].put(frame)
                if camera == WIDE and self.acks is not None:
                    deadline = time.monotonic() + self.config.lock_step_timeout_s
                    self.awaiting = (self.frame_seq[camera], deadline)
        if site.time + 1e-9 >= self.next_truth:
            with self.sections.section("truth"):
                self.next_truth = site.time + 1.0 / self.config.truth_rate_hz
                self.pub_truth.put(site.truth())
        self._episode_bookkeeping()

    def _reject(self, rejected: Rejected) -> None:
        # The bus has counted and logged it (rate-limited); the site stops both bases.
        self.rejected_decode += 1
        self.site.reject_input(rejected.reason)

    def _measure_rtf(self) -> None:
        now = time.monotonic()
        if now - self._wall0 >= 1.0:
            self.measured_rtf = (self.site.time - self._sim0) / (now - self._wall0)
            self._wall0, self._sim0 = now, self.site.time

    def _episode_bookkeeping(self) -> None:
        site = self.site
        if not site.judge.done:
            return
        if self.done_at is None:
            self.done_at = site.time
            self.pub_truth.put(site.truth())  # the end, whatever the truth rate
            self.log.info(
                "episode %d of %s %s at %.1f s",
                self.episode,
                self.spec.name,
                "succeeded" if site.judge.success else "timed out",
                site.time,
            )
        if self.config.loop and site.time - self.done_at >= self.config.episode_pause_s:
            rejected = site.rejected_commands
            site.close()
            self.episode += 1
            self.site = self._new_site()
            self.site.rejected_commands = rejected  # a driver's counter survives a new episode
            self.done_at = None
            self.next_truth = 0.0
            self._wall0, self._sim0 = time.monotonic(), 0.0

    def info(self) -> dict[str, str]:
        site = self.site
        return {
            "scenario": self.spec.name,
            "episode": str(self.episode),
            "sim_time": f"{site.time:.2f}",
            "rtf": f"{self.measured_rtf:.2f}",
            "episode_done": str(site.judge.done),
            "episode_success": str(site.judge.success),
            "rejected_commands": str(site.rejected_commands),
            "last_rejection": site.last_rejection,
            "frames": ", ".join(f"{k}:{v}" for k, v in sorted(self.frame_seq.items())),
            "lock_step": f"on, {self.lock_step_timeouts} timeouts" if self.acks else "off",
            "holding_for": ", ".join(sorted(self.holding)),
        }

    def teardown(self) -> None:
        stop_watching = getattr(self, "_stop_watching", None)
        if stop_watching is not None:
            stop_watching.set()
        site = getattr(self, "site", None)
        if site is not None:
            site.close()
