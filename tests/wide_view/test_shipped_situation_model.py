"""The shipped situation model (models/situation) on hand-made tracks, through the pipeline.

The perception is scripted (tests/wide_view/test_pipeline.py), everything after it is the
wide view's own: relations, the sentence builder, the documents and the trained LDA model.
What must hold whatever the training data: a robot standing beside an object raises no alarm,
and a robot driving at a box nobody has named turns red, naming the box, early enough.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.relations import RelationParams
from agents.situation import SituationModel
from agents.wide_view.pipeline import WideViewPipeline
from team.config import REPO_ROOT
from team.messages import WarningLevel
from tests.wide_view.test_pipeline import DT, ScriptedPerception, frame

MODEL = REPO_ROOT / "models" / "situation"
ROBOT_FRONT_M = 0.33  # SituationConfig.robot_front_m: centre to bumper
BOX_RADIUS_M = 0.1  # the scripted tracks are 0.2 m boxes


@pytest.fixture(scope="module")
def model() -> SituationModel:
    if not (MODEL / "situation_model.json").is_file():
        pytest.skip("no trained situation model in models/situation (team train situation)")
    return SituationModel.load(MODEL)


def pipeline(model: SituationModel) -> tuple[WideViewPipeline, ScriptedPerception]:
    perception = ScriptedPerception()
    return WideViewPipeline(perception, model, params=RelationParams(tool_names=("pipe",))), (
        perception
    )


def test_a_robot_standing_beside_an_object_stays_green(model: SituationModel) -> None:
    pipe, perception = pipeline(model)
    # 4 s standing still, a box 0.6 m ahead and a valve 0.5 m to its side
    for seq in range(60):
        perception.robot = (np.zeros(2), np.zeros(2))
        perception.objects = {
            1: ("unknown", np.array([0.6, 0.0]), np.zeros(2)),
            2: ("valve", np.array([0.0, 0.5]), np.zeros(2)),
        }
        out = pipe.process(frame(seq), now=100.0 + seq * DT)
        assert out.warning is not None
        assert out.warning.level is WarningLevel.GREEN, (seq, out.warning.sentence)


def test_a_robot_driving_at_an_unknown_box_turns_red_before_contact(
    model: SituationModel,
) -> None:
    pipe, perception = pipeline(model)
    # The robot stands 0.5 s, then sets off straight at a box 1.45 m ahead, speeding up at
    # 0.6 m/s² to 0.3 m/s and never slowing: the scripted collision. Contact when its front
    # reaches the box's face, at a centre distance of 0.33 + 0.1 m.
    box = np.array([1.45, 0.0])
    x, v = 0.0, 0.0
    contact_seq = None
    red_from: int | None = None
    for seq in range(120):
        t = seq * DT
        if t >= 0.5:
            v = min(0.3, v + 0.6 * DT)
        x += v * DT
        perception.robot = (np.array([x, 0.0]), np.array([v, 0.0]))
        perception.objects = {
            7: ("unknown", box, np.zeros(2)),
            8: ("valve", np.array([0.3, 1.1]), np.zeros(2)),  # a bystander off the path
        }
        out = pipe.process(frame(seq), now=100.0 + t)
        assert out.warning is not None
        if t < 0.5:
            assert out.warning.level is WarningLevel.GREEN  # standing: no alarm yet
        red = out.warning.level is WarningLevel.RED and out.warning.dangerous[0].id == 7
        if red and red_from is None:
            red_from = seq
        elif not red:
            red_from = None  # it must hold until the contact
        if box[0] - x <= ROBOT_FRONT_M + BOX_RADIUS_M:
            contact_seq = seq
            break
    assert contact_seq is not None and red_from is not None
    lead_s = (contact_seq - red_from) * DT
    assert lead_s >= 1.0, f"red {lead_s:.2f} s before contact"
    warned = out.warning.dangerous[0]
    assert warned.name == "unknown" and "unknown" in out.warning.sentence
    # the wide view's estimate at the contact frame: nearly nothing left to go
    assert warned.time_to_contact is not None and warned.time_to_contact < 0.3
