"""`python -m agents.teleop` in a pseudo-terminal, against a real Zenoh endpoint.

The test listens on a free port (as `team up` would), plays the working robot's
state, types keys into the teleop's terminal and checks the WorkerCommand and
LocalOverride samples that arrive, their rate, and the decay when keys stop.
"""

from __future__ import annotations

import fcntl
import os
import pty
import signal
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import pytest

from team import keys
from team.bus import Bus
from team.config import ZenohConfig
from team.messages import LocalOverride, WorkerCommand, WorkerState
from tests.conftest import free_port

TEAM = "teleoptest"
HOLD_S = 0.4


@dataclass
class Received:
    commands: list[tuple[float, WorkerCommand]] = field(default_factory=list)
    overrides: list[tuple[float, LocalOverride]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def since(self, t: float) -> list[WorkerCommand]:
        with self.lock:
            return [c for at, c in self.commands if at >= t]

    def overrides_since(self, t: float) -> list[LocalOverride]:
        with self.lock:
            return [o for at, o in self.overrides if at >= t]


def _own_terminal() -> None:
    """In the child: a session of its own whose controlling terminal is the pty, as in a
    shell, so the line discipline turns Ctrl-C into SIGINT for it."""
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class PtyTeleop:
    """The teleop on the slave side of a pty; the test types on the master side."""

    def __init__(self, endpoint: str, env: dict[str, str]) -> None:
        self.master, slave = pty.openpty()
        self.slave_attrs = termios.tcgetattr(slave)
        cmd = [sys.executable, "-m", "agents.teleop", "--connect", endpoint,
               "--set", f'team="{TEAM}"', "--set", "zenoh.shared_memory=false",
               "--hold", str(HOLD_S), "--rate", "20"]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, stdin=slave, stdout=slave, stderr=slave, env=env, preexec_fn=_own_terminal
        )
        self.slave = slave
        self.output = b""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        # Drain the pty, or the teleop would block writing its status line.
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            self.output += data

    def type(self, keys_: bytes) -> None:
        os.write(self.master, keys_)

    def wait_output(self, text: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while text.encode() not in self.output:
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise AssertionError(f"never saw {text!r}: {self.output.decode(errors='replace')}")
            time.sleep(0.05)

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        os.close(self.slave)
        os.close(self.master)
        self._reader.join(timeout=2)


@pytest.fixture
def operator_site(child_env: dict[str, str]) -> Iterator[tuple[PtyTeleop, Received, Bus]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = Bus(TEAM, ZenohConfig(shared_memory=False), listen=(endpoint,))
    received = Received()

    def keep(into: list[tuple[float, object]]) -> Callable[[object], None]:
        def put(msg: object) -> None:
            with received.lock:
                into.append((time.monotonic(), msg))

        return put

    bus.subscribe(keys.WORKER_CMD, on_message=keep(received.commands))  # type: ignore[arg-type]
    bus.subscribe(keys.LOCAL_OVERRIDE, on_message=keep(received.overrides))  # type: ignore[arg-type]
    state_pub = bus.publisher(keys.WORKER_STATE)
    stop = threading.Event()

    def play_robot() -> None:
        while not stop.wait(0.05):
            state_pub.put(
                WorkerState(
                    0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), [0.0, 0.5, -0.5, 0.0], 1.0, True, False
                )  # fmt: skip
            )

    robot = threading.Thread(target=play_robot, daemon=True)
    robot.start()
    teleop = PtyTeleop(endpoint, child_env)
    yield teleop, received, bus
    stop.set()
    robot.join(timeout=2)
    teleop.close()
    bus.close()


def wait_until(check: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError("condition never held")
        time.sleep(0.02)


def hold_key(teleop: PtyTeleop, key: bytes, seconds: float) -> None:
    """Type `key` every 50 ms, as a terminal's key repeat does."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        teleop.type(key)
        time.sleep(0.05)


def test_keys_in_a_terminal_become_commands_on_the_bus(
    operator_site: tuple[PtyTeleop, Received, Bus],
) -> None:
    teleop, received, _bus = operator_site
    teleop.wait_output("teleop ready")
    # Steady commands while running (the worker's deadman is fed), standing still, and the
    # gripper starting where the robot's state says it is (closed: it holds something).
    wait_until(lambda: any(c.gripper == 1.0 for c in received.since(0.0)))
    t0 = time.monotonic()
    time.sleep(1.0)
    idle = received.since(t0)
    assert 14 <= len(idle) <= 26, len(idle)  # 20 Hz
    assert all(c.linear == 0.0 and c.angular == 0.0 and c.source == "teleop" for c in idle)
    assert [c.seq for c in idle] == sorted(c.seq for c in idle)

    # Drive: held w moves forward; letting go decays to zero within the hold time.
    t_drive = time.monotonic()
    hold_key(teleop, b"w", 0.6)
    released = time.monotonic()
    wait_until(lambda: any(c.linear == pytest.approx(0.3) for c in received.since(t_drive)))
    time.sleep(HOLD_S + 0.3)
    after = received.since(released + HOLD_S + 0.15)
    assert after and all(c.linear == 0.0 for c in after)

    # Turn right with d, stopped at once by space.
    t_turn = time.monotonic()
    teleop.type(b"d")
    wait_until(lambda: any(c.angular == pytest.approx(-0.8) for c in received.since(t_turn)))
    teleop.type(b" ")
    t_space = time.monotonic()
    time.sleep(0.2)
    assert all(c.angular == 0.0 for c in received.since(t_space + 0.1))

    # Arm: joint 2 up twice from the robot's 0.5; gripper opened.
    t_arm = time.monotonic()
    teleop.type(b"2++o")
    wait_until(
        lambda: any(
            c.arm == pytest.approx([0.0, 0.6, -0.5, 0.0]) and c.gripper == 0.0
            for c in received.since(t_arm)
        )
    )

    # Local robot: take it (lease), move it with the up arrow, give it back.
    t_local = time.monotonic()
    teleop.type(b"l")
    hold_key(teleop, b"\x1b[A", 0.3)
    wait_until(
        lambda: any(o.twist[0] == pytest.approx(0.25) for o in received.overrides_since(t_local))
    )
    leases = received.overrides_since(t_local)
    assert all(not o.release and o.lease_s == 1.0 for o in leases)
    teleop.type(b"l")
    wait_until(lambda: any(o.release for o in received.overrides_since(t_local)))
    time.sleep(0.5)
    assert received.overrides_since(time.monotonic() - 0.2) == []  # autonomy again

    # Quit: a last stop, the terminal restored, exit 0, and silence on the key.
    teleop.type(b"w")
    time.sleep(0.1)
    teleop.type(b"q")
    assert teleop.proc.wait(timeout=10) == 0, teleop.output.decode(errors="replace")
    teleop.wait_output("teleop stopped")
    last = received.since(0.0)[-1]
    assert last.linear == 0.0
    assert termios.tcgetattr(teleop.slave)[3] == teleop.slave_attrs[3]  # echo, canonical back
    t_end = time.monotonic()
    time.sleep(0.3)
    assert received.since(t_end) == []


def test_ctrl_c_in_the_terminal_stops_cleanly_and_gives_the_local_robot_back(
    operator_site: tuple[PtyTeleop, Received, Bus],
) -> None:
    teleop, received, _bus = operator_site
    teleop.wait_output("teleop ready")
    teleop.type(b"l")
    wait_until(lambda: bool(received.overrides_since(0.0)))
    teleop.type(b"\x03")  # the pty's line discipline turns it into SIGINT
    assert teleop.proc.wait(timeout=10) == 0, teleop.output.decode(errors="replace")
    wait_until(lambda: any(o.release for o in received.overrides_since(0.0)))
    assert received.since(0.0)[-1].linear == 0.0


def test_without_a_terminal_the_teleop_says_so(child_env: dict[str, str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "agents.teleop", "--connect", "tcp/127.0.0.1:1"],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, env=child_env, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "needs a terminal" in proc.stderr


def test_the_teleop_announces_itself_like_every_agent(
    operator_site: tuple[PtyTeleop, Received, Bus],
) -> None:
    from team import codec
    from team.messages import AgentStatus

    teleop, _received, bus = operator_site
    teleop.wait_output("teleop ready")
    assert bus.alive(keys.agent_token(TEAM, "teleop"), timeout_s=3.0) == [
        keys.agent_token(TEAM, "teleop")
    ]
    replies = list(bus.get(keys.agent_status(TEAM, "teleop"), timeout_s=3.0))
    assert len(replies) == 1
    status = codec.decode_as(AgentStatus, replies[0][1])
    assert (status.name, status.kind, status.state) == ("teleop", "teleop", "running")
    assert status.pid == teleop.proc.pid
    teleop.type(b"q")
    assert teleop.proc.wait(timeout=10) == 0
