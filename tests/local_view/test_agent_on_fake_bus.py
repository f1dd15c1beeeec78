"""The local-view agent stepped by hand on team.testing.FakeBus (no perception, no Zenoh)."""

from __future__ import annotations

import time

from agents.local_view.agent import LocalView
from agents.local_view.config import LocalViewConfig
from team import keys
from team.config import TeamConfig
from team.testing import FakeBus
from tests.console import synthetic

TEAM = TeamConfig(team="fake")


def local_view(bus: FakeBus) -> LocalView:
    agent = LocalView("local", LocalViewConfig(own_perception=False), bus, TEAM)
    agent.setup()
    return agent


def test_a_proposal_and_odometry_in_give_a_merged_roi_a_viewpoint_and_a_command() -> None:
    bus = FakeBus()
    agent = local_view(bus)
    try:
        proposal = synthetic.roi(1.0, 7)
        bus.feed(keys.LOCAL_ODOM, synthetic.odometry(1.0))
        bus.feed(keys.CAM_LOCAL, synthetic.frame("local", 1.0, 1))
        bus.feed(keys.WIDE_ROI, proposal)
        agent.step()
        merged = bus.last(keys.LOCAL_ROI)
        assert merged.based_on == 7 and merged.mode == "merged"
        # Without its own perception every member is the wide view's.
        assert {(m.id, m.source) for m in merged.members} == {
            (m.id, "wide") for m in proposal.members
        }
        assert bus.sent(keys.LOCAL_VIEWPOINT), "a viewpoint is chosen for the merged ROI"
        assert bus.sent(keys.LOCAL_BASE_CMD), "and the base is driven towards it"
        assert agent.info()["based_on"] == "7"
    finally:
        agent.close()


def test_without_a_proposal_it_works_on_its_own_roi_and_says_so() -> None:
    bus = FakeBus()
    agent = local_view(bus)
    try:
        bus.feed(keys.LOCAL_ODOM, synthetic.odometry(1.0))
        agent.step()
        merged = bus.last(keys.LOCAL_ROI)
        assert merged.based_on == -1 and merged.mode == "own_roi"
    finally:
        agent.close()


def test_a_late_joiner_fetches_the_latest_proposal() -> None:
    bus = FakeBus()
    bus.answer(keys.key(TEAM.team, keys.WIDE_ROI), synthetic.roi(2.0, 11))
    agent = local_view(bus)  # its fetcher asks at once, beside the loop
    try:
        deadline = time.monotonic() + 5.0
        while agent.fetched == 0 and time.monotonic() < deadline:
            agent.step()
            time.sleep(0.02)
        assert agent.fetched == 1
        assert bus.last(keys.LOCAL_ROI).based_on == 11
    finally:
        agent.close()


def test_a_malformed_proposal_is_counted_and_changes_nothing() -> None:
    bus = FakeBus()
    agent = local_view(bus)
    try:
        bus.feed_payload(keys.WIDE_ROI, b"\x00\xff garbage")
        agent.step()
        assert bus.stats.counters["dropped_malformed"] == 1
        assert bus.last(keys.LOCAL_ROI).based_on == -1
    finally:
        agent.close()
