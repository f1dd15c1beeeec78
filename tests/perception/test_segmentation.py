"""Segmentation and 3-D measurement on analytic frames with exact ground truth.

Rendered-frame checks against the simulator's segmentation live in
test_rendered.py; these frames are ray-cast boxes (lab.synthetic).
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.perception.floor import FloorModel
from agents.perception.geometry import backproject
from agents.perception.measure import measure_object
from agents.perception.segmentation import segment_objects
from lab.synthetic import SyntheticBox, SyntheticFrame, render_boxes, wide_camera


def _run(frame: SyntheticFrame) -> tuple[list[int], list[tuple[float, float, float]], list]:
    """Segments' majority ground-truth box, their measured positions, their geometries."""
    valid = frame.depth > 0
    pts = backproject(frame.depth, frame.K)
    plane = FloorModel().update(pts, valid, frame.world_T_camera)
    heights = np.where(valid, plane.height(pts), np.nan)
    seg = segment_objects(frame.rgb, frame.depth, heights, valid, frame.K)
    truth, positions, geoms = [], [], []
    for s in seg.segments:
        if len(s.pixels) < 8:
            continue
        ids = frame.seg.ravel()[s.pixels]
        truth.append(int(np.bincount(ids + 1).argmax()) - 1)
        g = measure_object(
            pts.reshape(-1, 3)[s.pixels], plane, frame.world_T_camera, on_floor=s.on_floor
        )
        positions.append(g.position)
        geoms.append(g)
    return truth, positions, geoms


def _grid(n: int) -> list[SyntheticBox]:
    rng = np.random.default_rng(n)
    boxes = []
    for i in range(n):
        sx, sy, sz = rng.uniform(0.08, 0.3), rng.uniform(0.05, 0.2), rng.uniform(0.04, 0.3)
        x, y = 0.9 + 0.55 * (i // 5), -1.1 + 0.55 * (i % 5)
        colour = tuple(int(c) for c in rng.integers(30, 255, size=3))
        boxes.append(SyntheticBox((x, y, sz / 2), (sx, sy, sz), float(rng.uniform(0, 3)), colour))
    return boxes


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_every_box_is_one_segment_at_its_true_position(size: tuple[int, int]) -> None:
    w, h = size
    K, T = wide_camera(w, h)
    boxes = _grid(20)
    truth, positions, geoms = _run(render_boxes(K, T, w, h, boxes))
    assert sorted(truth) == list(range(20)), "one segment per box, no floor, no fragments"
    err = [
        np.linalg.norm(np.subtract(p, boxes[t].centre))
        for t, p in zip(truth, positions, strict=True)
    ]
    assert np.median(err) < 0.01 and max(err) < 0.03
    for t, g in zip(truth, geoms, strict=True):
        true_lw = sorted(boxes[t].size[:2], reverse=True)
        # sizes come from pixel centres: short by about one pixel's footprint
        assert np.allclose(g.size[:2], true_lw, atol=0.03)
        assert abs(g.size[2] - boxes[t].size[2]) < 0.02
        assert g.bottom == 0.0


def test_carried_box_stays_separate_from_the_gripper_and_is_lifted() -> None:
    K, T = wide_camera()
    robot_body = SyntheticBox((1.6, 0.0, 0.2), (0.5, 0.4, 0.4), 0.0, (90, 90, 200))
    gripper = SyntheticBox((1.6, 0.33, 0.45), (0.1, 0.26, 0.1), 0.0, (230, 140, 20))
    # the carried pipe touches the gripper's end; same depth where they meet, other colour
    carried = SyntheticBox((1.6, 0.51, 0.45), (0.3, 0.1, 0.08), 0.0, (40, 180, 60))
    frame = render_boxes(K, T, 320, 240, [robot_body, gripper, carried])
    truth, positions, geoms = _run(frame)
    assert truth.count(2) == 1, "the carried box is exactly one segment"
    i = truth.index(2)
    assert np.linalg.norm(np.subtract(positions[i], carried.centre)) < 0.02
    assert geoms[i].bottom > 0.3, "seen off the floor: its bottom is its own, not the floor"
    assert set(truth) == {0, 1, 2}


def test_touching_boxes_of_one_colour_split_at_their_depth_step() -> None:
    # the tall box stands in front of the low one and hides part of it: a depth step
    # along its top edge. (Side by side, a concave crease with no step would merge.)
    K, T = wide_camera()
    colour = (180, 50, 50)
    tall = SyntheticBox((1.35, 0.0, 0.25), (0.3, 0.3, 0.5), 0.0, colour)
    low = SyntheticBox((1.95, 0.0, 0.05), (0.4, 0.25, 0.1), 0.0, colour)
    truth, _, _ = _run(render_boxes(K, T, 320, 240, [tall, low]))
    assert sorted(truth) == [0, 1]


def test_noise_specks_do_not_become_objects() -> None:
    K, T = wide_camera()
    frame = render_boxes(K, T, 320, 240, [SyntheticBox((1.5, 0.0, 0.1), (0.3, 0.3, 0.2))])
    rng = np.random.default_rng(0)
    noisy = frame.depth.copy()
    specks = rng.integers(0, noisy.size, size=40)
    noisy.ravel()[specks] -= 0.3  # single pixels 30 cm in front of the floor
    frame = SyntheticFrame(frame.rgb, noisy, frame.seg, K, T)
    truth, _, _ = _run(frame)
    assert truth == [0]
