"""Three local monitors over real Zenoh (`team up`): they split a hand-made ROI between them,
ignore bad coverage messages, and re-cover what one showed when it is killed (DESIGN §7).

The team: the simulator (physics and odometry, no cameras), a stand-in wide view proposing
members 4 (1.0, -1.2), 11 (-1.0, -0.6) and 12 (-0.2, 1.1), and three local views without
their own perception. The avoidance scenario puts `local` at (-1.05, 1.2); the simulator
puts local2 at (1.9, -1.95) and local3 at (-1.9, -1.95) (the corners farthest from those
taken). The rule (agents/local_view/coverage.py): `local`, the main monitor, takes all three;
the two helpers split them in two groups, 11 and 12 together (1.88 m apart, the closest
pair); 4 is 1.17 m from local2, {11, 12}'s centroid (-0.6, 0.25) 2.55 m from local3 and
3.28 m from local2: local2 takes {4}, local3 {11, 12}. Killed, local3's members go to
local2, the only helper left.
"""

from __future__ import annotations

import math
import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest

from team import codec
from team.messages import Coverage
from tests.team.harness import plain_session, start_team, team_status

CONFIG = Path(__file__).with_name("three_monitors_team.toml")
TEAM = "lvmulti"
#: DESIGN §9: a monitor killed -> its members covered again within 3 s.
TAKE_OVER_S = 3.0


class CoverageListener:
    """The latest coverage message of each monitor, with when it arrived (monotonic)."""

    def __init__(self, endpoint: str) -> None:
        self.session = plain_session(endpoint)
        self.lock = threading.Lock()
        self.latest: dict[str, tuple[float, Coverage]] = {}
        self.sub = self.session.declare_subscriber(f"team/{TEAM}/*/coverage", self._on)

    def _on(self, sample: object) -> None:
        msg = codec.decode_as(Coverage, sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self.lock:
            self.latest[msg.monitor] = (time.monotonic(), msg)

    def members(self, since: float = -math.inf) -> dict[str, frozenset[int]]:
        with self.lock:
            return {m: frozenset(c.members) for m, (t, c) in self.latest.items() if t >= since}

    def wait_for(
        self, want: dict[str, set[int]], timeout: float, since: float = -math.inf
    ) -> float:
        """Monotonic time at which every monitor of `want` published exactly its members."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            now = self.members(since)
            if all(now.get(m) == frozenset(v) for m, v in want.items()):
                return time.monotonic()
            time.sleep(0.02)
        raise AssertionError(f"coverage never became {want}; last {self.members()}")

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def agent_pid(lines: list[str], name: str) -> int:
    pids = [
        int(m.group(1))
        for line in lines
        if (m := re.search(rf"started {name} \(.*pid (\d+)", line))
    ]
    assert pids, f"no start line for {name}"
    return pids[-1]


@pytest.mark.slow
def test_three_monitors_split_the_roi_and_re_cover_a_killed_one(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = start_team(CONFIG, tmp_path, port, child_env)
    listener: CoverageListener | None = None
    try:
        team.wait_for("all 5 agents announced themselves", timeout=90)
        listener = CoverageListener(team.endpoint)
        split = {"local": {4, 11, 12}, "local2": {4}, "local3": {11, 12}}
        listener.wait_for(split, timeout=30)
        with listener.lock:
            targets = {m: c.target for m, (_, c) in listener.latest.items()}
        # no two chase the same spot: targets at least two footprints and the safety apart
        for a in targets:
            for b in targets:
                if a < b:
                    assert math.dist(targets[a][:2], targets[b][:2]) >= 2 * 0.18 + 0.3

        # Bad coverage on local2's key: a stranger's name, an expiry gone by, members that do
        # not exist. Each is ignored and counted; the split stands.
        pub = listener.session.declare_publisher(f"team/{TEAM}/local2/coverage")
        now = time.time()
        bad = [
            Coverage("stranger", 1.0, 1, [4], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), now + 1.0),
            Coverage("local2", 1.0, 1, [4], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), now - 5.0),
            Coverage("local2", 1.0, 1, [4, 77], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), now + 1.0),
        ]
        for msg in bad:
            pub.put(codec.encode(msg))
        time.sleep(1.0)
        pub.undeclare()
        status = team_status(CONFIG, team.endpoint, child_env, tmp_path)
        for name in ("local_view", "local3"):
            info = status[name]["info"]
            assert isinstance(info, dict)
            assert int(info["coverage_ignored"]) >= 3, info
        listener.wait_for(split, timeout=10, since=time.monotonic())

        # SIGKILL local3: local2, the only helper left, takes its members within 3 s.
        pid = agent_pid(team.lines, "local3")
        killed = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        covered = listener.wait_for({"local2": {4, 11, 12}}, timeout=10, since=killed)
        assert covered - killed <= TAKE_OVER_S, f"re-covered after {covered - killed:.2f} s"
        print(f"local3 killed: its members taken over by local2 after {covered - killed:.2f} s")
        # The launcher restarts it; the split comes back.
        team.wait_for("restarting local3", timeout=20)
        listener.wait_for(split, timeout=60, since=time.monotonic())
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]
