"""The shipped networks and the pipeline on the simulator's renders, against its ground truth.

Scenes come from lab.dataset with seeds neither training nor the
held-out evaluation uses. Floors here are well below the DESIGN §9 targets
(which `team eval` checks on bigger sets); they catch a broken model or
pipeline, not a slightly worse one.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from agents.perception.pipeline import WidePerception
from agents.perception.weights import DEFAULT_MODEL_DIR
from lab.train.perception import eval_classifier, eval_detector, render_scenes

SEED = 424_242


@lru_cache(maxsize=1)
def _scenes() -> tuple:
    return tuple(render_scenes(10, SEED))


def test_segmentation_and_positions_match_ground_truth() -> None:
    perception = WidePerception.from_model_dir(DEFAULT_MODEL_DIR)
    errors, found, wanted = [], 0, 0
    for k, sc in enumerate(_scenes()):
        perception.floor.invalidate()
        h, w = sc.depth.shape
        per = perception.perceive(_Frame(float(k), sc))
        targets = [
            i
            for i in sc.instances
            if i.learned
            and not i.carried
            and i.visible_px >= 150
            and i.box[0] > 2
            and i.box[1] > 2
            and i.box[2] < w - 2
            and i.box[3] < h - 2
        ]
        wanted += len(targets)
        if not targets or not per.objects:
            continue
        a = np.array([o.position for o in per.objects])
        b = np.array([t.position for t in targets])
        cost = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=-1)
        rows, cols = linear_sum_assignment(np.where(cost < 0.3, cost, 1e6))
        for r, c in zip(rows, cols, strict=True):
            if cost[r, c] < 0.3:
                found += 1
                errors.append(float(np.linalg.norm(a[r] - b[c])))
    assert found >= 0.85 * wanted, f"found {found} of {wanted} objects"
    assert np.median(errors) <= 0.05, f"median 3-D error {np.median(errors):.3f} m"


def test_shipped_classifier_beats_a_floor() -> None:
    scores = eval_classifier(DEFAULT_MODEL_DIR, scenes=_scenes(), progress=False)
    # top-k count the objects the segmentation missed as errors; over the segmented ones
    # alone the network itself is judged
    assert scores["top1"] >= 0.8 and scores["segmented_only"]["top3"] >= 0.9, scores
    assert scores["top1"] <= scores["segmented_only"]["top1"]
    assert scores["learned_rejected"] <= 0.15, scores


def test_shipped_detector_beats_a_floor() -> None:
    scores = eval_detector(DEFAULT_MODEL_DIR, scenes=_scenes(), progress=False)
    assert scores["mean_iou"] >= 0.75 and scores["map50"] >= 0.85, scores


@pytest.mark.slow
def test_tracking_keeps_the_carried_pipe_and_positions_in_transportation() -> None:
    from lab.eval.tracking import eval_transport

    # DESIGN §9: <= 5 cm median position error; the carried object keeps its id
    # through >= 90 % of the transportation frames
    out = eval_transport(DEFAULT_MODEL_DIR, episodes=(1,), progress=False)
    assert out["transport_frames"] > 50, out
    assert out["median_position_error_m"] <= 0.05, out
    assert out["carried_id_kept"] >= 0.9, out


class _Frame:
    def __init__(self, stamp: float, sc: object) -> None:
        self.stamp = stamp
        self.K = sc.K  # type: ignore[attr-defined]
        self.world_T_camera = sc.world_T_camera  # type: ignore[attr-defined]
        self.rgb = sc.rgb  # type: ignore[attr-defined]
        self.depth = sc.depth  # type: ignore[attr-defined]
