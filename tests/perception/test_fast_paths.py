"""The frame budget's fast paths give what the straightforward code gives.

Each check recomputes, the slow and obvious way, what a vectorised or frozen path
of the wide view's perception produces (DESIGN §9, the wide-view pipeline's budget):
segments' boxes, areas and floor contacts, the classifier crops' height channel, the
floor-gap pairs of `group_pieces`, and the detector frozen by TorchScript.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from agents.perception.classifier import HEIGHT_SCALE, make_crop
from agents.perception.detector import (
    INPUT_H,
    INPUT_W,
    STRIDE,
    RobotDetector,
    RobotDetectorNet,
    decode_boxes,
    preprocess,
)
from agents.perception.floor import FloorModel
from agents.perception.pipeline import Pieces, _FloorGaps, cut_pieces, validate_frame
from lab.synthetic import StampedFrame, SyntheticBox, render_boxes, wide_camera


def _scene(n: int, seed: int) -> list[SyntheticBox]:
    """Boxes on a grid, some close enough for the floor-gap join to weigh them."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    boxes = []
    for i in range(n):
        x = 0.9 + 1.6 * (i // side + 0.5) / side
        y = -1.0 + 2.0 * (i % side + 0.5) / side
        sz = rng.uniform(0.06, 0.2, size=3)
        colour = tuple(int(c) for c in rng.integers(30, 255, size=3))
        boxes.append(
            SyntheticBox((x, y, sz[2] / 2), (sz[0], sz[1], sz[2]), float(rng.uniform(0, 3)), colour)  # type: ignore[arg-type]
        )
    return boxes


@pytest.fixture(scope="module")
def pieces() -> Pieces:
    K, T = wide_camera(320, 240)  # the work resolution: no stride, a quicker render
    f = render_boxes(K, T, 320, 240, _scene(30, seed=3))
    cut, _ = cut_pieces(validate_frame(StampedFrame(0.0, K, T, f.rgb, f.depth)), FloorModel())
    return cut


def test_segments_boxes_areas_and_contacts_are_those_of_their_pixels(pieces: Pieces) -> None:
    seg = pieces.segmentation
    h, w = seg.labels.shape
    assert len(seg.segments) >= 30, "every box a segment at least"
    depth = pieces.points[..., 2].ravel()
    scale = 1.0 / (pieces.K[0, 0] * pieces.K[1, 1])
    flat = seg.labels.ravel()
    for s in seg.segments:
        np.testing.assert_array_equal(np.flatnonzero(flat == s.label), s.pixels)
        ys, xs = np.divmod(s.pixels, w)
        assert s.box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        assert s.area_m2 == pytest.approx(float((depth[s.pixels] ** 2).sum() * scale), rel=1e-9)
    # every box stands on the floor: each segment meets it somewhere
    assert sum(s.on_floor for s in seg.segments) >= 30


def test_crop_height_channel_is_nan_free_clipped_metres_over_scale() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(40, 50, 3), dtype=np.uint8)
    heights = rng.uniform(-0.5, 3.0, size=(40, 50))
    heights[rng.random((40, 50)) < 0.2] = np.nan
    labels = np.zeros((40, 50), dtype=np.int32)
    window = (-5, 3, 32)  # leaves the image on the left: zero padding there
    crop = make_crop(rgb, heights, labels, 0, window)
    expected = np.zeros((32, 32), dtype=np.float32)
    inside = np.clip(np.nan_to_num(heights[3:35, 0:27], nan=0.0) / HEIGHT_SCALE, 0.0, 8.0)
    expected[:, 5:] = inside
    # 32 px windows are not resized: the height channel is the window itself (mask 1)
    np.testing.assert_array_equal(crop[3], expected)
    assert crop[3].max() == 8.0 and crop[3].min() == 0.0


def test_floor_gap_candidates_hold_every_pair_within_the_gap(pieces: Pieces) -> None:
    gaps = _FloorGaps(pieces)
    everyone = list(range(len(pieces.segments)))
    for gap in (0.05, 0.10, 0.30):
        near = {(a, b) for a, b in itertools.combinations(everyone, 2) if gaps.within(a, b, gap)}
        candidates = gaps.candidates(everyone, gap)
        assert near <= set(candidates)
        assert candidates == sorted(candidates), "in the order the pairs were tried"
        if gap == 0.30:
            assert near, "the scene has pieces within 0.3 m of each other"
            assert len(candidates) < len(everyone) * (len(everyone) - 1) // 2, "some pruned"


def test_frozen_detector_gives_the_eager_nets_boxes() -> None:
    torch.manual_seed(0)
    net = RobotDetectorNet(width=8)
    for m in net.modules():  # batch norms with statistics of their own: folding them matters
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 2.0)
    arch = {"width": 8, "input_w": INPUT_W, "input_h": INPUT_H, "stride": STRIDE}
    detector = RobotDetector(net, {"architecture": arch})
    K, T = wide_camera(640, 480)
    rgb = render_boxes(K, T, 640, 480, _scene(5, seed=1)).rgb
    x = torch.from_numpy(preprocess(rgb)[None])
    with torch.inference_mode():
        eager = net.eval()(x)
        frozen = detector._inference_net()(x)
    assert frozen is not eager
    np.testing.assert_allclose(frozen.numpy(), eager.numpy(), atol=1e-4)
    scores, boxes = decode_boxes(eager)
    best = int(scores[0].argmax())
    det = detector.detect(rgb, score_threshold=0.0)[0]
    assert det.score == pytest.approx(float(scores[0, best]), abs=1e-5)
    sx, sy = 640 / INPUT_W, 480 / INPUT_H
    b = boxes[0, best].numpy() * np.array([sx, sy, sx, sy])
    clipped = (max(0.0, b[0]), max(0.0, b[1]), min(640.0, b[2]), min(480.0, b[3]))
    np.testing.assert_allclose(det.box, clipped, atol=1e-2)
