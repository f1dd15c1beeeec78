"""The simulator and the scripted operator as processes over real Zenoh on loopback.

`team up` runs the two agents (tests/worker_sim/sim_team.toml); a plain Zenoh
session listens as an evaluation tool would. The scripted operator drives the
scenario to its end through P/worker/state and P/worker/cmd alone, the ground
truth on P/sim/truth says it succeeded, and the frames decode with a camera
model that agrees with them. Bad commands sent from outside stop the robot and
are counted.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
import pytest

from agents.worker_sim.scenario import load_scenario
from team import codec, keys
from team.messages import LocalOdometry, RgbdFrame, SimTruth, WorkerCommand, WorkerState
from tests.team.harness import TeamProcess, plain_session, start_team

CONFIG = Path(__file__).with_name("sim_team.toml")
TEAM = "simtest"
RTF = 2.0  # twice real time: the whole episode in CI time, the operator still keeps up


class Listener:
    def __init__(self, endpoint: str) -> None:
        self.session = plain_session(endpoint)
        self.lock = threading.Lock()
        self.truths: list[SimTruth] = []
        self.frames: dict[str, list[tuple[float, RgbdFrame]]] = {"wide": [], "local": []}
        self.state: WorkerState | None = None
        self.odom: LocalOdometry | None = None
        self.subs = [
            self._sub(keys.SIM_TRUTH, self._truth),
            self._sub(keys.CAM_WIDE, self._frame),
            self._sub(keys.CAM_LOCAL, self._frame),
            self._sub(keys.WORKER_STATE, self._state),
            self._sub(keys.LOCAL_ODOM, self._odom),
        ]

    def _sub(self, topic: keys.Topic, handler: Any) -> Any:
        def cb(sample: Any) -> None:
            handler(codec.decode_as(topic.type, sample.payload.to_bytes()))

        return self.session.declare_subscriber(keys.key(TEAM, topic), cb)

    def _truth(self, msg: SimTruth) -> None:
        with self.lock:
            self.truths.append(msg)

    def _frame(self, msg: RgbdFrame) -> None:
        with self.lock:
            self.frames[msg.camera].append((time.monotonic(), msg))

    def _state(self, msg: WorkerState) -> None:
        with self.lock:
            self.state = msg

    def _odom(self, msg: LocalOdometry) -> None:
        with self.lock:
            self.odom = msg

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()


def start(tmp_path: Path, port: int, env: dict[str, str], *extra: str) -> TeamProcess:
    return start_team(CONFIG, tmp_path, port, env, *extra)


def _run_scenario(name: str, tmp_path: Path, port: int, env: dict[str, str]) -> None:
    spec = load_scenario(name)
    team = start(
        tmp_path,
        port,
        env,
        "--scenario",
        name,
        "--set",
        f"agents.worker_sim.settings.real_time_factor={RTF}",
        "--set",
        "agents.worker_sim.settings.wide.rate_hz=5.0",
        "--set",
        "agents.worker_sim.settings.local.rate_hz=5.0",
    )
    listener: Listener | None = None
    try:
        team.wait_for("all 2 agents announced themselves", timeout=60)
        listener = Listener(team.endpoint)  # type: ignore[attr-defined]
        deadline = time.monotonic() + spec.task.time_limit_s / RTF * 3 + 10
        end: SimTruth | None = None
        while time.monotonic() < deadline and end is None:
            time.sleep(0.2)
            with listener.lock:
                end = next((t for t in listener.truths if t.episode_done), None)
        assert end is not None, f"{name}: no end of episode\n{team.output()[-3000:]}"
        assert end.episode_success, f"{name}: timed out at {end.stamp:.1f} s"
        assert end.scenario == name and end.situation == spec.situation
        with listener.lock:
            wide = list(listener.frames["wide"])
            local = list(listener.frames["local"])
        assert wide and local
        _check_frames(wide)
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]


def _check_frames(frames: list[tuple[float, RgbdFrame]]) -> None:
    # what a real camera gives and nothing else: colour, depth, K, pose, stamps, sequence
    seqs = [f.seq for _, f in frames]
    assert seqs == sorted(seqs)
    stamps = [f.stamp for _, f in frames]
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert periods and abs(sorted(periods)[len(periods) // 2] - 0.2) < 0.02  # 5 Hz of sim time
    frame = frames[-1][1]
    assert frame.rgb.shape == (240, 320, 3) and frame.depth.shape == (240, 320)
    assert frame.K[0, 0] == pytest.approx(160 / math.tan(math.radians(29)))
    valid = frame.depth[frame.depth > 0]
    assert valid.min() >= 0.5 and valid.max() <= 3.5


@pytest.mark.parametrize("name", ["collision"])
def test_scripted_operator_drives_the_scenario_to_its_end_over_zenoh(
    name: str, tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    _run_scenario(name, tmp_path, port, child_env)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["transportation", "avoidance", "peg_in_hole", "unlearned"])
def test_every_scenario_over_zenoh(
    name: str, tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    _run_scenario(name, tmp_path, port, child_env)


def test_bad_commands_over_zenoh_stop_the_robot_and_count(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = start(tmp_path, port, child_env, "--set", "agents.operator.enabled=false")
    listener: Listener | None = None
    try:
        team.wait_for("all 1 agents announced themselves", timeout=60)
        listener = Listener(team.endpoint)  # type: ignore[attr-defined]
        pub = listener.session.declare_publisher(keys.key(TEAM, keys.WORKER_CMD))

        def drive(linear: float, seconds: float) -> None:
            end = time.monotonic() + seconds
            seq = 0
            while time.monotonic() < end:
                seq += 1
                pub.put(codec.encode(WorkerCommand(seq, time.time(), linear, 0.0, [], 0.0)))
                time.sleep(0.03)

        def speed() -> float:
            with listener.lock:  # type: ignore[union-attr]
                state = listener.state  # type: ignore[union-attr]
            assert state is not None
            return math.hypot(*state.velocity[:2])

        drive(0.3, 1.0)
        assert speed() > 0.2
        # a sample of the wrong schema: rejected, the robot stops at once (no deadman wait)
        pub.put(msgpack.packb({"_schema": "worker_cmd", "_v": 1, "linear": "fast"}))
        time.sleep(0.6)
        assert speed() == 0.0
        with listener.lock:
            assert listener.state is not None and listener.state.rejected_commands == 1
        # an absurd speed: the same
        drive(0.3, 1.0)
        pub.put(codec.encode(WorkerCommand(99, time.time(), 40.0, 0.0, [], 0.0)))
        time.sleep(0.6)
        assert speed() == 0.0
        # and when good commands simply stop, the deadman stops it
        drive(0.3, 1.0)
        assert speed() > 0.2
        time.sleep(1.2)
        assert speed() == 0.0
        with listener.lock:
            assert listener.state is not None
            assert listener.state.deadman_stopped and listener.state.rejected_commands == 2
        pub.undeclare()
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]


def test_lock_step_waits_for_the_wide_view(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    # The wide view needs 0.25 s of wall time per frame; at 15 frames per sim second the
    # simulator must slow to about a quarter of real time and skip no frame.
    team = start(
        tmp_path,
        port,
        child_env,
        "--set",
        "agents.slow_wide.enabled=true",
        "--set",
        "agents.worker_sim.settings.lock_step=true",
        "--set",
        "agents.worker_sim.settings.local.enabled=false",
    )
    listener: Listener | None = None
    try:
        team.wait_for("all 3 agents announced themselves", timeout=60)
        listener = Listener(team.endpoint)  # type: ignore[attr-defined]
        time.sleep(4.0)
        with listener.lock:
            frames = list(listener.frames["wide"])
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]
    assert len(frames) >= 8
    seqs = [f.seq for _, f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # none skipped
    wall = frames[-1][0] - frames[0][0]
    sim = frames[-1][1].stamp - frames[0][1].stamp
    assert 0.1 < sim / wall < 0.4, (sim, wall)
