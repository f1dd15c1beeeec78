"""Settings of the simulator agent and of the scripted operator agent (config/team.toml)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from team.config import TeamConfig


def check_scenario(scenario: str, team: TeamConfig) -> None:
    """The scenario (this agent's, or else the team's) loads; ScenarioError names the fault."""
    from agents.worker_sim.scenario import load_scenario

    load_scenario(scenario or team.scenario)


@dataclass(frozen=True, slots=True)
class CameraSettings:
    enabled: bool = True
    width: int = 320  # pixels; the field of view stays 58 degrees across
    height: int = 240
    rate_hz: float = 15.0  # frames per second of sim time
    # Scale of the Xtion depth noise model (0: exact depth); 1 is a real sensor.
    depth_noise: float = 1.0

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 1920 and 16 <= self.height <= 1440):
            raise ValueError("camera width must be within 16..1920 and height within 16..1440")
        if not 0 < self.rate_hz <= 60:
            raise ValueError("camera rate_hz must be within (0, 60]")
        if not 0 <= self.depth_noise <= 5:
            raise ValueError("depth_noise must be within [0, 5]")


@dataclass(frozen=True, slots=True)
class WorkerSimConfig:
    # config/scenarios/<name>.toml; empty plays the team's scenario (team up --scenario).
    scenario: str = ""
    # Start the next episode (next seed) when one ends; the default team loops.
    loop: bool = True
    # Sim seconds the finished scene stays up before the next episode starts.
    episode_pause_s: float = 2.0
    # The first episode's index (its seed is the scenario's seed + 1000 x index).
    first_episode: int = 0
    # Sim seconds per wall second; the loop paces control ticks to it.
    real_time_factor: float = 1.0
    control_hz: int = 30  # drivers, deadman and published state
    physics_hz: int = 240  # fixed physics step
    # A base stops this long (sim time) after its last valid command. 0.4 s, so that with the
    # 30 Hz control tick that notices it and the tick that brakes, a base whose commander died
    # stands within 0.5 s of its last command (`team chaos`: 0.567-0.6 s at 0.5).
    deadman_s: float = 0.4
    wide: CameraSettings = field(default_factory=CameraSettings)
    local: CameraSettings = field(default_factory=CameraSettings)
    # Frames as JPEG colour and millimetre depth (for links slower than shared memory).
    compress: bool = False
    # Ground truth on P/sim/truth, per second of sim time (evaluation, console).
    truth_rate_hz: float = 15.0
    # Evaluation: after each wide frame, wait (sim time stands still) until the wide view
    # has published P/wide/objects for it (its frame_seq), or lock_step_timeout_s passed.
    lock_step: bool = False
    lock_step_timeout_s: float = 2.0
    # Hold the first episode (sim time stands at 0) until every enabled monitor of the team
    # file has announced itself, so no episode plays to its end before they see it. `team
    # up` turns it on; `team run worker_sim` alone leaves it off. Past the timeout (wall s)
    # the episode starts anyway, with one line naming who is missing.
    hold_until_monitors: bool = False
    hold_timeout_s: float = 120.0
    # A fault drill (`team chaos`): SIGUSR1 stops the wide camera's stream, SIGUSR2 the
    # local one's, for this long (wall s), as a camera whose driver hangs would.
    stream_stop_s: float = 3.0

    def __post_init__(self) -> None:
        if not 0.05 <= self.real_time_factor <= 100:
            raise ValueError("real_time_factor must be within [0.05, 100]")
        if not 5 <= self.control_hz <= 240:
            raise ValueError("control_hz must be within 5..240")
        if self.physics_hz < self.control_hz or self.physics_hz % self.control_hz:
            raise ValueError("physics_hz must be a multiple of control_hz")
        if not 0.05 <= self.deadman_s <= 10:
            raise ValueError("deadman_s must be within [0.05, 10]")
        if not 0 < self.truth_rate_hz <= 240:
            raise ValueError("truth_rate_hz must be within (0, 240]")
        if not 0 < self.lock_step_timeout_s <= 60:
            raise ValueError("lock_step_timeout_s must be within (0, 60]")
        if not 0 < self.hold_timeout_s <= 3600:
            raise ValueError("hold_timeout_s must be within (0, 3600]")
        if not 0 < self.stream_stop_s <= 600:
            raise ValueError("stream_stop_s must be within (0, 600]")
        if self.episode_pause_s < 0 or self.first_episode < 0:
            raise ValueError("episode_pause_s and first_episode must be >= 0")

    def check_start(self, team: TeamConfig) -> None:
        check_scenario(self.scenario, team)


@dataclass(frozen=True, slots=True)
class ScriptedOperatorConfig:
    # The scenario whose plan it plays; empty: the team's scenario (as the simulator).
    scenario: str = ""

    def check_start(self, team: TeamConfig) -> None:
        check_scenario(self.scenario, team)
