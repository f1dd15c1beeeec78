"""Grouping pieces into objects and snapping the robot box, on analytic frames."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from agents.perception.classifier import ROBOT_PART, Classification
from agents.perception.floor import FloorModel
from agents.perception.pipeline import (
    PerceptionParams,
    cut_pieces,
    group_pieces,
    refine_robot_box,
    validate_frame,
)
from lab.synthetic import SyntheticBox, render_boxes, wide_camera

NAMES = ["pipe", "crate"]


class _Frame:
    def __init__(self, boxes: list[SyntheticBox]) -> None:
        K, T = wide_camera()
        f = render_boxes(K, T, 320, 240, boxes)
        self.stamp, self.K, self.world_T_camera = 0.0, K, T
        self.rgb, self.depth, self.seg = f.rgb, f.depth, f.seg


def _pieces(frame: _Frame):
    pieces, _ = cut_pieces(validate_frame(frame), FloorModel(), PerceptionParams(depth_median=0))
    return pieces


def _classes(frame: _Frame, pieces, kinds: dict[int, str]) -> list[Classification]:
    """What a perfect classifier would say: each piece named by the box under most of it."""
    out = []
    for s in pieces.segments:
        ids = frame.seg[:: pieces.stride, :: pieces.stride].ravel()[s.pixels]
        kind = kinds[int(np.bincount(ids + 1).argmax()) - 1]
        probs = np.array([kind == n for n in NAMES], dtype=np.float32)
        if kind == ROBOT_PART:
            out.append(
                Classification(
                    [("pipe", 0.5)], ROBOT_PART, 0.5, np.full(2, 0.5, np.float32), "pipe"
                )
            )
        else:
            out.append(Classification([(kind, 1.0)], None, 1.0, probs, kind))
    return out


def test_a_finger_across_a_carried_pipe_does_not_make_two_pipes() -> None:
    body = SyntheticBox((1.6, 0.0, 0.2), (0.5, 0.4, 0.4), 0.0, (240, 180, 20))
    pipe = SyntheticBox((1.6, 0.45, 0.5), (0.08, 0.5, 0.08), 0.0, (40, 90, 200))
    finger = SyntheticBox((1.6, 0.45, 0.5), (0.14, 0.04, 0.16), 0.0, (140, 140, 145))
    arm = SyntheticBox((1.6, 0.2, 0.58), (0.05, 0.5, 0.04), 0.0, (140, 140, 145))
    crate = SyntheticBox((2.4, -0.6, 0.15), (0.3, 0.3, 0.3), 0.3, (150, 100, 50))
    frame = _Frame([body, pipe, finger, arm, crate])
    pieces = _pieces(frame)
    kinds = {0: ROBOT_PART, 1: "pipe", 2: ROBOT_PART, 3: ROBOT_PART, 4: "crate"}
    classes = _classes(frame, pieces, kinds)
    assert sum(c.is_object and c.names[0][0] == "pipe" for c in classes) == 2, "cut in two"
    groups = group_pieces(pieces, classes, NAMES)
    names = sorted(g.classification.names[0][0] for g in groups)
    assert names == ["crate", "pipe"]
    (held,) = [g for g in groups if g.classification.names[0][0] == "pipe"]
    assert held.touches_robot and not held.on_floor

    # the detector's rough box snaps to the robot's pieces, arm included
    true_robot = frame.seg[np.isin(frame.seg, [0, 2, 3])]
    assert len(true_robot)
    ys, xs = np.nonzero(np.isin(frame.seg, [0, 2, 3]))
    truth = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    rough = (truth[0] + 6.0, truth[1] + 5.0, truth[2] - 8.0, truth[3] - 4.0)
    snapped = refine_robot_box(rough, pieces, classes, margin=0.1)
    assert np.allclose(snapped, truth, atol=1.0)


def test_touching_pieces_of_different_names_stay_apart() -> None:
    pipe = SyntheticBox((1.6, 0.0, 0.04), (0.08, 0.6, 0.08), 0.0, (40, 90, 200))
    crate = SyntheticBox((1.6, 0.45, 0.04), (0.3, 0.3, 0.08), 0.0, (150, 100, 50))
    frame = _Frame([pipe, crate])
    pieces = _pieces(frame)
    classes = _classes(frame, pieces, {0: "pipe", 1: "crate"})
    groups = group_pieces(pieces, classes, NAMES)
    assert sorted(g.classification.names[0][0] for g in groups) == ["crate", "pipe"]


def test_pieces_of_one_name_close_on_the_floor_are_one_object_far_apart_two() -> None:
    # a pile: two stones 6 cm apart with floor between them; a third of its kind 40 cm off
    a = SyntheticBox((1.6, 0.0, 0.04), (0.15, 0.12, 0.08), 0.0, (150, 100, 50))
    b = SyntheticBox((1.6, 0.195, 0.04), (0.15, 0.12, 0.08), 0.0, (150, 100, 50))
    far = SyntheticBox((1.6, 0.65, 0.04), (0.15, 0.12, 0.08), 0.0, (150, 100, 50))
    frame = _Frame([a, b, far])
    pieces = _pieces(frame)
    classes = _classes(frame, pieces, {0: "crate", 1: "crate", 2: "crate"})
    assert len(pieces.segments) == 3, "the image shows three pieces"
    groups = group_pieces(pieces, classes, NAMES, join_gap_m=0.10)
    assert sorted(len(g.members) for g in groups) == [1, 2]
    assert len(group_pieces(pieces, classes, NAMES, join_gap_m=0.0)) == 3


def test_an_unfamiliar_biggest_piece_makes_its_object_unknown_a_small_one_does_not() -> None:
    big = SyntheticBox((1.6, 0.0, 0.04), (0.3, 0.3, 0.08), 0.0, (150, 100, 50))
    small = SyntheticBox((1.6, 0.2, 0.04), (0.1, 0.1, 0.08), 0.0, (40, 90, 200))
    frame = _Frame([big, small])
    pieces = _pieces(frame)
    classes = _classes(frame, pieces, {0: "crate", 1: "crate"})
    assert len(pieces.segments) == 2, "two colours, two pieces"
    biggest = int(np.argmax([len(s.pixels) for s in pieces.segments]))

    def unfamiliar(i: int) -> list[Classification]:
        return [replace(c, familiar=False) if k == i else c for k, c in enumerate(classes)]

    (group,) = group_pieces(pieces, unfamiliar(biggest), NAMES)
    assert group.classification.names[0][0] == "unknown" and len(group.members) == 2
    (group,) = group_pieces(pieces, unfamiliar(1 - biggest), NAMES)
    assert group.classification.names[0][0] == "crate"


def _held_pipe(height: float) -> tuple[_Frame, object, list[Classification]]:
    """A pipe cut in two by a finger across it, its halves given different names."""
    body = SyntheticBox((1.6, 0.0, 0.2), (0.5, 0.4, 0.4), 0.0, (240, 180, 20))
    pipe = SyntheticBox((1.6, 0.45, height), (0.08, 0.5, 0.08), 0.0, (40, 90, 200))
    finger = SyntheticBox((1.6, 0.45, height), (0.14, 0.04, 0.16), 0.0, (140, 140, 145))
    arm = SyntheticBox((1.6, 0.2, height + 0.08), (0.05, 0.5, 0.04), 0.0, (140, 140, 145))
    frame = _Frame([body, pipe, finger, arm])
    pieces = _pieces(frame)
    kinds = {0: ROBOT_PART, 1: "pipe", 2: ROBOT_PART, 3: ROBOT_PART}
    classes = _classes(frame, pieces, kinds)
    halves = [i for i, c in enumerate(classes) if c.is_object]
    assert len(halves) == 2, "the finger cuts the pipe in two"
    probs = np.array([0.0, 1.0], dtype=np.float32)
    classes[halves[1]] = Classification([("crate", 0.6)], None, 0.6, probs, "crate")
    return frame, pieces, classes


def test_lifted_pieces_held_by_the_gripper_are_one_object_whatever_their_names() -> None:
    _, pieces, classes = _held_pipe(height=0.5)
    (held,) = group_pieces(pieces, classes, NAMES)
    assert len(held.members) == 2 and held.touches_robot and not held.on_floor
    # on the floor, pieces of different names touching the robot are still two things
    _, pieces, classes = _held_pipe(height=0.04)
    assert len(group_pieces(pieces, classes, NAMES)) == 2


def test_the_density_does_not_decide_for_an_object_the_gripper_lifts() -> None:
    for height, name in ((0.5, "pipe"), (0.04, "unknown")):
        _, pieces, classes = _held_pipe(height)
        classes = [
            replace(c, names=[("unknown", 1.0)], best="pipe", familiar=False) if c.is_object else c
            for c in classes
        ]
        names = sorted(g.classification.names[0][0] for g in group_pieces(pieces, classes, NAMES))
        assert names[0] == name, f"at {height} m"
