"""The wide-view pipeline on analytic frames: bad frames are rejected, objects are tracked."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from numpy.typing import NDArray

from agents.perception.classifier import (
    Classification,
    ObjectClassifier,
    ObjectClassifierNet,
)
from agents.perception.detector import (
    INPUT_H,
    INPUT_W,
    STRIDE,
    RobotDetection,
    RobotDetector,
    RobotDetectorNet,
)
from agents.perception.pipeline import FrameRejected, WidePerception, validate_frame
from lab.synthetic import SyntheticBox, render_boxes, wide_camera


@dataclass(frozen=True)
class Frame:
    stamp: float
    K: NDArray[np.float64]
    world_T_camera: NDArray[np.float64]
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]


class EveryPieceIsAnObject(ObjectClassifier):
    """Stands in for the network: names each piece "box"; no robot parts."""

    def __init__(self) -> None:
        super().__init__(ObjectClassifierNet(2, width=8), {"classes": ["box"]})

    def classify(
        self, crops: NDArray[np.float32], sizes: NDArray[np.float32]
    ) -> list[Classification]:
        one = np.ones(1, dtype=np.float32)
        return [Classification([("box", 1.0)], None, 1.0, one, "box") for _ in crops]


class NoRobot(RobotDetector):
    def __init__(self) -> None:
        card = {"architecture": {"width": 8, "input_w": INPUT_W, "input_h": INPUT_H}}
        super().__init__(RobotDetectorNet(width=8), {**card, "stride": STRIDE})

    def detect(
        self, rgb: NDArray[np.uint8], score_threshold: float | None = None
    ) -> list[RobotDetection]:
        return []


def _frame(boxes: list[SyntheticBox], stamp: float = 0.0, size: tuple[int, int] = (320, 240)):
    K, T = wide_camera(*size)
    f = render_boxes(K, T, size[0], size[1], boxes)
    return Frame(stamp, K, T, f.rgb, f.depth)


BOXES = [
    SyntheticBox((1.2, -0.5, 0.1), (0.2, 0.2, 0.2), 0.3, (200, 50, 50)),
    SyntheticBox((2.0, 0.4, 0.05), (0.4, 0.1, 0.1), 1.0, (50, 200, 50)),
]


def test_wrong_shapes_are_rejected_with_the_reason() -> None:
    good = _frame(BOXES)
    validate_frame(good)
    with pytest.raises(FrameRejected, match="rgb must be HxWx3"):
        validate_frame(replace(good, rgb=good.rgb[..., 0]))
    with pytest.raises(FrameRejected, match="depth must be HxW matching"):
        validate_frame(replace(good, depth=good.depth[:-1]))
    with pytest.raises(FrameRejected, match="K must be"):
        validate_frame(replace(good, K=np.zeros((3, 3))))
    with pytest.raises(FrameRejected, match="world_T_camera"):
        validate_frame(replace(good, world_T_camera=np.full((4, 4), np.nan)))


def test_empty_and_all_nan_depth_are_rejected() -> None:
    good = _frame(BOXES)
    with pytest.raises(FrameRejected, match="empty"):
        validate_frame(replace(good, depth=np.zeros_like(good.depth)))
    with pytest.raises(FrameRejected, match="all NaN"):
        validate_frame(replace(good, depth=np.full_like(good.depth, np.nan)))
    sparse = np.zeros_like(good.depth)
    sparse[:3] = 2.0
    with pytest.raises(FrameRejected, match="nearly empty"):
        validate_frame(replace(good, depth=sparse))


def test_rejected_frame_leaves_the_tracker_untouched() -> None:
    perception = WidePerception(EveryPieceIsAnObject(), NoRobot())
    for k in range(3):
        perception.step(_frame(BOXES, stamp=0.1 * k))
    before = [(t.id, t.hits) for t in perception.tracker.tracks]
    bad = replace(_frame(BOXES, stamp=0.3), depth=np.full((240, 320), np.nan, np.float32))
    with pytest.raises(FrameRejected):
        perception.step(bad)
    assert [(t.id, t.hits) for t in perception.tracker.tracks] == before


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_objects_are_measured_and_tracked_with_velocity(size: tuple[int, int]) -> None:
    perception = WidePerception(EveryPieceIsAnObject(), NoRobot())
    tracked = []
    for k in range(8):
        t = 0.1 * k
        moving = replace(BOXES[1], centre=(2.0 - 0.3 * t, 0.4, 0.05))  # 0.3 m/s towards -x
        tracked, robot, per = perception.step(_frame([BOXES[0], moving], stamp=t, size=size))
    assert robot is None
    assert len(tracked) == 2
    by_x = sorted(tracked, key=lambda o: o.position[1])
    still, mover = by_x
    assert np.allclose(still.position, BOXES[0].centre, atol=0.02)
    assert np.allclose(mover.position, (2.0 - 0.3 * 0.7, 0.4, 0.05), atol=0.03)
    assert np.allclose(mover.velocity[:2], (-0.3, 0.0), atol=0.08)
    assert np.allclose(still.velocity, 0.0, atol=0.05)
    assert mover.names[0].name == "box"
    # boxes are in the frame's pixels whatever the working stride
    assert max(mover.box[2], still.box[2]) > size[0] / 3
    assert per.stride == (1 if size[0] == 320 else 2)


def test_a_clock_that_starts_again_starts_tracking_afresh() -> None:
    # a looping simulator: episode 2 starts at stamp 0 with the box moved; kept, the old
    # track would stand still in time (no ageing, no velocity) until the clock caught up
    perception = WidePerception(EveryPieceIsAnObject(), NoRobot())
    for k in range(6):
        before, _, _ = perception.step(_frame(BOXES[:1], stamp=20.0 + 0.1 * k))
    (old,) = before
    after: list = []
    for k in range(8):
        t = 0.1 * k
        moved = replace(BOXES[0], centre=(1.6 - 0.3 * t, 0.3, 0.1))  # 0.3 m/s towards -x
        after, _, _ = perception.step(_frame([moved], stamp=t))
    (new,) = after
    assert new.id > old.id, "ids are never reused"
    assert abs(new.velocity[0] + 0.3) < 0.08, "the clock runs again: velocities come back"
    assert all(t.id != old.id for t in perception.tracker.tracks)
    # a late frame (less than the jump) is no restart
    perception.step(_frame([replace(BOXES[0], centre=(1.4, 0.3, 0.1))], stamp=0.3))
    assert any(t.id == new.id for t in perception.tracker.tracks)


def test_what_stands_where_a_teammate_reports_itself_is_no_object() -> None:
    # the local monitoring robot, seen by the wide camera, is not an object of the site
    perception = WidePerception(EveryPieceIsAnObject(), NoRobot())
    teammate = (BOXES[0].centre[0] + 0.05, BOXES[0].centre[1])
    for k in range(4):
        tracked, _, per = perception.step(_frame(BOXES, stamp=0.1 * k), [teammate])
    assert len(per.objects) == 1 and len(tracked) == 1
    assert abs(tracked[0].position[0] - BOXES[1].centre[0]) < 0.05
    tracked, _, per = perception.step(_frame(BOXES, stamp=0.5))
    assert len(per.objects) == 2, "without the teammate's pose both boxes are objects"
