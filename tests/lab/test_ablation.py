"""WideViewPipeline.relate: the factor ablation the ROI evaluation runs on each frame.

Perception is faked with exact tracks, so the relations are known: a robot at the origin
driving +x at 0.3 m/s carries an object (moving with it) and has another straight
ahead at 1.0 m and a third 1.2 m to its left; all `unknown` (E_s = 0, no WordNet needed).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.relations import RelationParams
from agents.situation import SituationConfig
from agents.wide_view.pipeline import WideViewPipeline
from team.messages import NameProbability, RgbdFrame, RobotTrack, TrackedObject

DT = 1 / 15


class Tracks:
    def __init__(self) -> None:
        self.t = 0.0

    def step(self, frame: Any, teammates: Any = ()) -> tuple[list[TrackedObject], RobotTrack, None]:
        x = 0.3 * self.t

        def obj(i: int, name: str, p: tuple[float, float], v: float) -> TrackedObject:
            return TrackedObject(
                id=i,
                names=[NameProbability(name, 1.0)],
                position=(p[0], p[1], 0.1),
                velocity=(v, 0.0, 0.0),
                size=(0.2, 0.2, 0.2),
                box=(0.0, 0.0, 1.0, 1.0),
            )

        objects = [
            obj(1, "unknown", (x + 0.5, 0.0), 0.3),
            obj(2, "unknown", (1.0, 0.0), 0.0),
            obj(3, "unknown", (0.0, 1.2), 0.0),
        ]
        robot = RobotTrack((x, 0.0, 0.2), (0.3, 0.0, 0.0), (0.0, 0.0, 1.0, 1.0), 0.99)
        return objects, robot, None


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


def test_relate_with_all_factors_is_what_process_published_and_steps_nothing() -> None:
    tracks = Tracks()
    pipeline = WideViewPipeline(
        tracks,
        None,
        params=RelationParams(tool_names=("pipe",), model="paper"),
        situation_config=SituationConfig(),
    )
    for seq in range(5):
        tracks.t = seq * DT
        out = pipeline.process(frame(seq), now=0.0)
    assert out.roi is not None and out.relations is not None and out.objects.robot is not None
    assert out.situation is None and out.warning is None  # no model: documents only
    assert set(pipeline.last_documents) == {1, 2, 3}
    objects, robot = out.objects.objects, out.objects.robot
    relations, roi = pipeline.relate(
        frame(4), objects, robot, ["common_fate", "proximity", "continuity", "similarity"]
    )
    assert relations == out.relations
    assert [m.id for m in roi.members] == [m.id for m in out.roi.members]
    assert roi.roi_seq == out.roi.roi_seq == pipeline.roi_seq == 5

    # Common fate alone: the carried pipe has E = 1, the others 0; the ROI is the pipe.
    relations, roi = pipeline.relate(frame(4), objects, robot, ["common_fate"])
    values = {e.id: e.value for e in relations.entries}
    assert values == {1: 1.0, 2: 0.0, 3: 0.0}
    assert [m.id for m in roi.members] == [1]
    # Continuity alone: the debris ahead (Φ = 0, E = 1) outranks the valve abeam (Φ = 1).
    relations, _ = pipeline.relate(frame(4), objects, robot, ["continuity"])
    values = {e.id: e.value for e in relations.entries}
    assert values[2] == 1.0 and values[3] < 0.5
    assert pipeline.roi_seq == 5


def test_the_relations_fed_ground_truth_score_against_the_reference() -> None:
    from agents.situation import Situation
    from lab.eval.roi import PanelAgreement, _truth_inputs_agreement
    from team.messages import SimTruth, TruthObject

    def truth(t: float, reference: list[int]) -> SimTruth:
        x = 0.3 * t

        def obj(i: int, p: tuple[float, float], v: float) -> TruthObject:
            # unlearned shapes: named `unknown`, E_s = 0, as in Tracks
            return TruthObject(i, "duck", False, (p[0], p[1], 0.1), 0.0, (v, 0.0, 0.0), (0.2,) * 3)

        return SimTruth(
            stamp=t,
            scenario="scratch",
            episode=0,
            situation=Situation.TRANSPORTATION,
            objects=[obj(1, (x + 0.5, 0.0), 0.3), obj(2, (1.0, 0.0), 0.0), obj(3, (0.0, 1.2), 0.0)],
            robot_pose=(x, 0.0, 0.0),
            robot_velocity=(0.3, 0.0, 0.0),
            robot_boxes={},
            robot_mask_ids={},
            contacts=[],
            grasped=[1],
            reference_roi=reference,
        )

    def scored(reference: list[int]) -> tuple[int, int]:
        pipeline = WideViewPipeline(
            Tracks(), None, params=RelationParams(), situation_config=SituationConfig()
        )
        last = PanelAgreement()
        for seq in range(5):
            last = PanelAgreement()
            _truth_inputs_agreement(
                pipeline, frame(seq), truth(seq * DT, reference), {1, 2, 3}, last
            )
        task = last.by_annotator["task"]
        return task.agree, task.seen

    # The carried object (E = 0.75) and the one straight ahead (0.62) are the ROI, the
    # one abeam (0.16) is not: a reference of exactly that agrees on all three objects.
    assert scored([1, 2]) == (3, 3)
    assert scored([1, 2, 3]) == (2, 3)
    assert scored([3]) == (0, 3)
