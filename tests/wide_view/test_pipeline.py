"""The wide view's per-frame pipeline on scripted tracks (perception faked, DESIGN §5–§6).

The perception is handed in, so these tests drive the relations, the ROI, the
situation and the warning with exact positions and velocities.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from agents.relations import RelationParams
from agents.situation import VOCABULARY, Situation, SituationConfig, SituationModel
from agents.wide_view.pipeline import WideViewPipeline
from team.messages import (
    MergedMember,
    MergedRoi,
    NameProbability,
    RgbdFrame,
    RobotTrack,
    TrackedObject,
    WarningLevel,
)

DT = 1 / 15


def collision_model() -> SituationModel:
    """A topic model by hand: "on the path, close, approaching" words mean collision."""
    vocab = list(VOCABULARY)
    lam = np.full((3, len(vocab)), 0.05)
    for i, token in enumerate(vocab):
        if token.startswith(("approach_on_path_close", "near_on_path")) or token == "ttc_short":
            lam[2, i] = 50.0
        elif "carrying" in token or token == "has":
            lam[0, i] = 50.0
        elif "off_path" in token or token == "leaving_path":
            lam[1, i] = 50.0
        else:
            lam[:, i] = 5.0
    topics = {Situation.TRANSPORTATION: 0, Situation.AVOIDANCE: 1, Situation.COLLISION: 2}
    return SituationModel(
        vocabulary=vocab,
        topic_word=lam,
        alpha=[0.5, 0.5, 0.5],
        topics=topics,
        config=SituationConfig(),
    )


class ScriptedPerception:
    """Tracks that follow a script: robot and objects at given positions per frame."""

    def __init__(self) -> None:
        self.robot: tuple[np.ndarray, np.ndarray] | None = None
        self.objects: dict[int, tuple[str, np.ndarray, np.ndarray]] = {}
        self.heights: dict[int, float] = {}  # centre height of an object (m), else 0.1

    def step(
        self, frame: Any, teammates: Any = ()
    ) -> tuple[list[TrackedObject], RobotTrack | None, None]:
        tracked = [
            TrackedObject(
                id=i,
                names=[NameProbability(name, 0.9), NameProbability("unknown", 0.1)],
                position=(float(p[0]), float(p[1]), self.heights.get(i, 0.1)),
                velocity=(float(v[0]), float(v[1]), 0.0),
                size=(0.2, 0.2, 0.2),
                box=(0.0, 0.0, 10.0, 10.0),
            )
            for i, (name, p, v) in self.objects.items()
        ]
        robot = None
        if self.robot is not None:
            p, v = self.robot
            robot = RobotTrack(
                (float(p[0]), float(p[1]), 0.2),
                (float(v[0]), float(v[1]), 0.0),
                (0.0, 0.0, 20.0, 20.0),
                0.99,
            )
        return tracked, robot, None


def frame(seq: int) -> RgbdFrame:
    return RgbdFrame(
        camera="wide",
        stamp=seq * DT,
        seq=seq,
        K=np.eye(3),
        world_T_camera=np.eye(4),
        rgb=np.zeros((2, 2, 3), np.uint8),
        depth=np.ones((2, 2), np.float32),
    )


@pytest.fixture
def pipeline() -> tuple[WideViewPipeline, ScriptedPerception]:
    perception = ScriptedPerception()
    params = RelationParams(tool_names=("pipe",))
    return WideViewPipeline(perception, collision_model(), params=params), perception


def test_no_robot_gives_objects_but_no_roi_and_no_fresh_warning(pipeline: Any) -> None:
    pipe, perception = pipeline
    perception.objects = {1: ("valve", np.array([1.0, 0.0]), np.zeros(2))}
    out = pipe.process(frame(0), now=100.0)
    assert [o.id for o in out.objects.objects] == [1]
    assert out.roi is None and out.warning is None and out.relations is None


def test_robot_driving_at_an_obstacle_turns_red_and_ranks_it_first(pipeline: Any) -> None:
    pipe, perception = pipeline
    # Robot at x = 0.5 t drives +x at 0.5 m/s towards debris at x = 1.5, straight ahead;
    # a valve 1.4 m to the side stays put.
    levels = []
    for seq in range(30):
        t = seq * DT
        perception.robot = (np.array([0.5 * t, 0.0]), np.array([0.5, 0.0]))
        perception.objects = {
            1: ("debris", np.array([1.5, 0.0]), np.zeros(2)),
            2: ("valve", np.array([0.2, 1.4]), np.zeros(2)),
        }
        out = pipe.process(frame(seq), now=100.0 + t)
        levels.append(out.warning.level)
    rel = {e.id: e for e in out.relations.entries}
    # Straight ahead: Φ = 0; at d = 0.5 m D = (0.5 / 1.75)² ≈ 0.082 → E_g = exp(-0.7·0.082) ≈ 0.94.
    assert rel[1].continuity == pytest.approx(0.0, abs=1e-9)
    assert rel[1].geometric == pytest.approx(np.exp(-0.7 * (0.517 / 1.75) ** 2), abs=0.02)
    assert rel[1].value > rel[2].value
    assert [m.id for m in out.roi.members] == [1]
    assert levels[-1] is WarningLevel.RED
    assert out.warning.dangerous[0].id == 1
    assert "debris" in out.warning.sentence
    assert out.warning.expires_wall == pytest.approx(100.0 + 29 * DT + 0.5)
    # roi_seq increases by one per proposal.
    assert out.roi.roi_seq == 30


def test_carried_object_has_common_fate_and_stays_in_the_roi(pipeline: Any) -> None:
    pipe, perception = pipeline
    perception.heights[7] = 0.5  # in the gripper: the arm carries at 0.4-0.55 m
    for seq in range(20):
        t = seq * DT
        robot_p = np.array([0.4 * t, 0.0])
        perception.robot = (robot_p, np.array([0.4, 0.0]))
        perception.objects = {
            7: ("pipe", robot_p + [0.3, 0.0], np.array([0.4, 0.0])),
            8: ("debris", np.array([2.5, 1.2]), np.zeros(2)),
        }
        out = pipe.process(frame(seq), now=float(seq))
    rel = {e.id: e for e in out.relations.entries}
    assert rel[7].common_fate and rel[7].geometric == 1.0
    # E = 0.75·1 + 0.25·E_s, with E_s = 0.9·sim(pipe, pipe) / (0.9 + 0.1) = 0.9.
    assert rel[7].value == pytest.approx(0.75 + 0.25 * 0.9, abs=1e-6)
    assert 7 in {m.id for m in out.roi.members}
    assert out.warning.level is not WarningLevel.RED


def test_local_only_objects_from_the_merged_roi_are_reported(pipeline: Any) -> None:
    pipe, perception = pipeline
    perception.robot = (np.zeros(2), np.zeros(2))
    perception.objects = {1: ("valve", np.array([1.0, 0.0]), np.zeros(2))}
    pipe.merged = MergedRoi(
        based_on=3,
        stamp=0.0,
        threshold=0.5,
        mode="merged",
        members=[
            MergedMember(1, "valve", (1.0, 0.0, 0.1), (0.2, 0.2, 0.2), 0.8, "both"),
            MergedMember(100004, "debris", (1.2, -0.6, 0.1), (0.3, 0.3, 0.2), 0.7, "local"),
        ],
    )
    out = pipe.process(frame(0), now=0.0)
    sources = {o.id: o.source for o in out.objects.objects}
    assert sources == {1: "wide", 100004: "local"}
