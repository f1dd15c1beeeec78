"""The data step of `team train`: labels agree with the masks, one seed gives one dataset."""

from __future__ import annotations

import numpy as np

from agents.worker_sim.catalog import LEARNED_CLASSES, UNLEARNED_CLASSES
from lab.dataset import render_dataset


def test_scenes_are_labelled_consistently() -> None:
    scenes = list(render_dataset(4, seed=11, cameras=("wide", "local")))
    assert len(scenes) == 8
    for scene in scenes:
        h, w = scene.depth.shape
        assert scene.rgb.shape == (h, w, 3) and scene.rgb.dtype == np.uint8
        assert scene.seg.shape == (h, w) and scene.seg.dtype == np.int32
        assert scene.depth.dtype == np.float32
        valid = scene.depth[scene.depth > 0]
        assert valid.min() >= 0.5 and valid.max() <= 3.5
        for inst in scene.instances:
            assert inst.cls in LEARNED_CLASSES or inst.cls in UNLEARNED_CLASSES
            assert inst.learned == (inst.cls in LEARNED_CLASSES)
            ys, xs = np.nonzero(scene.seg == inst.instance_id)
            assert len(xs) == inst.visible_px
            assert inst.box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        robot = scene.robot_instance_ids[0]
        if scene.robot_box is not None:
            ys, xs = np.nonzero(scene.seg == robot)
            assert scene.robot_box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        if scene.carried_id is not None:
            assert scene.carried_id not in scene.robot_instance_ids


def test_one_seed_gives_one_dataset() -> None:
    a = list(render_dataset(2, seed=4))
    b = list(render_dataset(2, seed=4))
    for sa, sb in zip(a, b, strict=True):
        assert np.array_equal(sa.rgb, sb.rgb)
        assert np.array_equal(sa.depth, sb.depth)
        assert [i.cls for i in sa.instances] == [i.cls for i in sb.instances]
