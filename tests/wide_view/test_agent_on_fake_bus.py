"""The wide-view agent stepped by hand on team.testing.FakeBus: its models, no Zenoh."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator

import pytest

from agents.wide_view import agent as wide_view_agent
from agents.wide_view.agent import WideView
from agents.wide_view.config import WideViewConfig
from agents.wide_view.pipeline import WideViewPipeline, build_pipeline
from agents.worker_sim.agent import WorkerSim
from agents.worker_sim.config import WorkerSimConfig
from team import keys
from team.config import TeamConfig
from team.messages import RoiProposal, WarningLevel
from team.testing import FakeBus
from tests.console import synthetic

TEAM = TeamConfig(team="fake", scenario="transportation")


@pytest.fixture(scope="module")
def pipeline() -> WideViewPipeline:
    """Built once: torch, the shipped models and WordNet take seconds."""
    return build_pipeline(WideViewConfig())


@pytest.fixture
def wide(
    pipeline: WideViewPipeline, monkeypatch: pytest.MonkeyPatch
) -> Iterator[tuple[WideView, FakeBus]]:
    monkeypatch.setattr(wide_view_agent, "build_pipeline", lambda config: pipeline)
    bus = FakeBus()
    agent = WideView("wide_view", WideViewConfig(), bus, TEAM)
    agent.setup()
    yield agent, bus
    agent.close()


def test_when_frames_stop_it_sends_stale_keeping_what_was_dangerous(
    wide: tuple[WideView, FakeBus],
) -> None:
    agent, bus = wide
    red = dataclasses.replace(synthetic.warning(3.0), frame_sent_wall=time.time() - 0.1)
    agent.last_warning = red
    agent.last_frame_wall = time.time() - 1.0  # frame_timeout_s is 0.5
    agent.step()
    before = time.time()
    stale = bus.last(keys.WARNING)
    assert stale.level is WarningLevel.STALE
    assert stale.sentence == "no camera frame for 1.0 s"
    assert [o.id for o in stale.dangerous] == [o.id for o in red.dangerous]
    assert stale.stamp == red.stamp and stale.theta_danger == red.theta_danger
    assert stale.frame_sent_wall == 0.0  # answers no frame: no latency measured on it
    assert before - 0.5 <= stale.expires_wall - 0.5 <= before  # valid 0.5 s from sending
    agent.step()  # again at once: at most one stale warning every 0.2 s
    assert len(bus.sent(keys.WARNING)) == 1
    time.sleep(0.25)
    agent.step()
    assert len(bus.sent(keys.WARNING)) == 2
    age = float(bus.last(keys.WARNING).sentence.split()[-2])
    assert age >= 1.2  # counted from the last frame, not from the last warning


def test_a_frame_gives_objects_for_that_frame_and_a_fresh_warning(
    wide: tuple[WideView, FakeBus],
) -> None:
    agent, bus = wide
    sim_bus = FakeBus()
    sim = WorkerSim("worker_sim", WorkerSimConfig(), sim_bus, TEAM)
    sim.setup()
    try:
        sim.step()  # the cameras are due on the first tick
    finally:
        sim.close()
    frame = sim_bus.last(keys.CAM_WIDE)
    bus.feed(keys.CAM_WIDE, frame)
    agent.step()
    objects = bus.last(keys.WIDE_OBJECTS)
    assert objects.frame_seq == frame.seq and objects.stamp == frame.stamp
    assert objects.robot is not None, "the working robot is in the wide camera's view"
    warning = bus.last(keys.WARNING)
    assert warning.level is not WarningLevel.STALE
    assert warning.frame_sent_wall == frame.sent_wall
    assert agent.info()["frames"] == "1"


def test_the_latest_proposal_is_served_to_a_late_joiner(wide: tuple[WideView, FakeBus]) -> None:
    agent, bus = wide
    key = keys.key(TEAM.team, keys.WIDE_ROI)
    assert bus.query(key) is None  # nothing proposed yet: nothing to say
    agent.latest_roi = synthetic.roi(1.0, 9)
    served = bus.query(key)
    assert isinstance(served, RoiProposal) and served.roi_seq == 9


def test_a_malformed_frame_is_counted_and_reaches_nothing(wide: tuple[WideView, FakeBus]) -> None:
    agent, bus = wide
    bus.feed_payload(keys.CAM_WIDE, b"\x00\xff garbage")
    agent.step()
    assert bus.stats.counters["dropped_malformed"] == 1
    assert bus.sent(keys.WIDE_OBJECTS) == []


def test_a_restarted_wide_view_goes_on_from_the_roi_the_local_view_merged(
    wide: tuple[WideView, FakeBus], pipeline: WideViewPipeline, monkeypatch: pytest.MonkeyPatch
) -> None:
    agent, bus = wide
    monkeypatch.setattr(pipeline, "roi_seq", 0)  # a fresh process counts from 0
    bus.feed(keys.LOCAL_ROI, synthetic.merged(1.0, based_on=41))
    agent.step()
    assert pipeline.roi_seq == 41  # its next proposal is #42, newer than what the team holds
    agent.latest_roi = synthetic.roi(2.0, 42)  # once it has proposed, its own count rules
    bus.feed(keys.LOCAL_ROI, synthetic.merged(2.0, based_on=90))
    agent.step()
    assert pipeline.roi_seq == 41
