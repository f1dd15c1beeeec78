"""A local view among three monitors, stepped by hand on team.testing.FakeBus: it listens and
speaks on its own monitor's keys, shares the ROI by its teammates' coverage, and ignores and
counts coverage that is not a teammate's promise (DESIGN §7)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from agents.local_view.agent import LocalView
from team import keys
from team.config import load_team_config
from team.messages import Coverage
from team.testing import FakeBus
from tests.console import synthetic

THREE = load_team_config(Path(__file__).with_name("three_monitors_team.toml"))


def own(topic: keys.Topic, monitor: str) -> keys.Topic:
    return keys.for_monitor(topic, monitor)


def test_the_second_monitor_uses_its_own_keys_and_shares_the_roi_out() -> None:
    bus = FakeBus(team=THREE.team)
    spec = THREE.agents["local2"]
    for teammate in ("local_view", "local3"):  # their liveliness tokens: they are there
        bus.declare_token(keys.agent_token(THREE.team, teammate))
    agent = LocalView("local2", spec.settings, bus, THREE)
    agent.setup()
    try:
        assert agent.monitor == "local2"
        base = synthetic.roi(1.0, 7)
        # members 1 at (2.0, 1.5) and 2 at (2.0, -1.5): 3 m apart, one group each
        moved = [
            dataclasses.replace(m, position=(2.0, 1.5 if m.id == 1 else -1.5, m.position[2]))
            for m in base.members
        ]
        proposal = dataclasses.replace(base, members=moved)
        odom = dataclasses.replace(synthetic.odometry(1.0), pose=(0.5, 1.5, 0.0))
        bus.feed(own(keys.LOCAL_ODOM, "local2"), odom)
        bus.feed(keys.WIDE_ROI, proposal)
        now = time.time()
        far = Coverage("local3", 1.0, 7, [1, 2], (3.0, -1.0, 3.1), (3.5, -1.0, 3.1), now + 1.0)
        bus.feed(own(keys.LOCAL_COVERAGE, "local3"), far)
        main = Coverage("local", 1.0, 7, [1, 2], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), now + 1.0, True)
        bus.feed(own(keys.LOCAL_COVERAGE, "local"), main)
        bus.feed(own(keys.LOCAL_ODOM, "local3"), dataclasses.replace(odom, pose=(3.5, -1.0, 3.1)))
        # not promises: a stranger's name on local3's key, an expiry gone by, a member that
        # does not exist
        bus.feed(own(keys.LOCAL_COVERAGE, "local3"), dataclasses.replace(far, monitor="x"))
        bus.feed(
            own(keys.LOCAL_COVERAGE, "local"),
            dataclasses.replace(far, monitor="local", expires_wall=now - 1.0),
        )
        bus.feed(
            own(keys.LOCAL_COVERAGE, "local"),
            dataclasses.replace(far, monitor="local", members=[1, 99]),
        )
        agent.step()
        assert not bus.sent(keys.LOCAL_ROI), "the first monitor's keys are not its own"
        assert bus.last(own(keys.LOCAL_ROI, "local2")).based_on == 7
        assert bus.sent(own(keys.LOCAL_BASE_CMD, "local2"))
        cov = bus.last(own(keys.LOCAL_COVERAGE, "local2"))
        assert cov.monitor == "local2" and cov.based_on == 7 and not cov.main
        # Two helpers (local2, local3), two groups ({1}, {2}): local2 at (0.5, 1.5) is 1.5 m
        # from 1 and 3.35 m from 2, local3 at (3.5, -1.0) 2.92 m from 1 and 1.58 m from 2:
        # local2 takes {1}. `local`, the main one, would take both.
        assert cov.members == [1]
        info = agent.info()
        assert info["monitor"] == "local2" and info["teammates_heard"] == "local,local3"
        assert info["coverage_ignored"] == "3"
        assert bus.stats.counters["coverage_ignored"] == 3
        # local3's target is a spot local2 keeps clear of
        vp = bus.last(own(keys.LOCAL_VIEWPOINT, "local2"))
        assert abs(vp.target[0] - 3.0) + abs(vp.target[1] + 1.0) > 0.5
    finally:
        agent.close()
