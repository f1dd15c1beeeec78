"""The simulator and the scripted operator stepped by hand on team.testing.FakeBus."""

from __future__ import annotations

import math
import time

import msgpack

from agents.worker_sim.agent import WorkerSim
from agents.worker_sim.config import CameraSettings, ScriptedOperatorConfig, WorkerSimConfig
from agents.worker_sim.scripted_operator import ScriptedOperator
from team import keys
from team.config import TeamConfig
from team.messages import SimClock, WorkerCommand, WorkerState
from team.testing import FakeBus

TEAM = TeamConfig(team="fake", scenario="transportation")
# Small cameras: the test is about the loop, not the images.
SMALL = CameraSettings(width=64, height=48)


def simulator() -> tuple[WorkerSim, FakeBus]:
    bus = FakeBus()
    sim = WorkerSim("worker_sim", WorkerSimConfig(wide=SMALL, local=SMALL), bus, TEAM)
    sim.setup()
    return sim, bus


def speed(state: WorkerState) -> float:
    return math.hypot(state.velocity[0], state.velocity[1])


def test_a_step_publishes_state_odometry_clock_and_due_frames() -> None:
    sim, bus = simulator()
    try:
        sim.step()
        clock = bus.last(keys.SIM_CLOCK)
        assert clock.scenario == "transportation" and clock.episode == 0 and clock.step >= 1
        assert len(bus.sent(keys.WORKER_STATE)) == len(bus.sent(keys.LOCAL_ODOM)) == 1
        frame = bus.last(keys.CAM_WIDE)  # cameras are due on the first tick
        assert (frame.width, frame.height, frame.seq) == (64, 48, 1)
        assert bus.sent(keys.SIM_TRUTH)
    finally:
        sim.close()


def test_commands_drive_the_robot_and_a_malformed_one_stops_it_at_once() -> None:
    sim, bus = simulator()
    try:
        for seq in range(1, 16):  # half a second of 0.3 m/s at the 30 Hz control rate
            bus.feed(keys.WORKER_CMD, WorkerCommand(seq, time.time(), 0.3, 0.0, [], 0.0))
            sim.step()
        assert speed(bus.last(keys.WORKER_STATE)) > 0.2
        bus.feed_payload(keys.WORKER_CMD, msgpack.packb({"_schema": "worker_cmd", "_v": 1}))
        sim.step()
        state = bus.last(keys.WORKER_STATE)
        # No deadman wait (0.4 s): the base is told to stop on the next tick and brakes at
        # its 1 m/s² limit, 0.3 m/s -> 0 in 0.3 s = 9 ticks of 1/30 s.
        assert state.deadman_stopped and state.rejected_commands == 1
        assert speed(state) < 0.3
        for _ in range(9):
            sim.step()
        assert speed(bus.last(keys.WORKER_STATE)) == 0.0
        assert bus.stats.counters["dropped_malformed"] == 1
        assert sim.info()["rejected_commands"] == "1"
    finally:
        sim.close()


def test_the_scripted_operator_waits_for_the_clock_then_commands_every_state() -> None:
    bus = FakeBus()
    operator = ScriptedOperator("operator", ScriptedOperatorConfig(), bus, TEAM)
    operator.setup()
    sim, sim_bus = simulator()
    try:
        sim.step()
        bus.feed(keys.WORKER_STATE, sim_bus.last(keys.WORKER_STATE))
        operator.step()
        assert bus.sent(keys.WORKER_CMD) == []  # no episode known yet: it does not drive
        assert operator.info()["step"] == "waiting for the simulator"
        for _ in range(3):
            sim.step()
            clock: SimClock = sim_bus.last(keys.SIM_CLOCK)
            bus.feed(keys.SIM_CLOCK, clock)
            bus.feed(keys.WORKER_STATE, sim_bus.last(keys.WORKER_STATE))
            operator.step()
        commands = bus.sent(keys.WORKER_CMD)
        assert len(commands) == 3
        assert [c.seq for c in commands] == sorted({c.seq for c in commands})
        assert operator.info()["episode"] == "0"
    finally:
        sim.close()
        operator.close()
