"""`team train` smoke runs: a tiny data set, one epoch, to a temporary folder.

The scenes are analytic (lab.synthetic) so the smoke run needs
no simulator; test_rendered.py covers the simulator's renders.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.perception.classifier import INTERNAL_CLASSES, ObjectClassifier
from agents.perception.detector import RobotDetector
from lab.synthetic import synthetic_scenes
from lab.train.perception import (
    eval_classifier,
    eval_detector,
    refit_logit_density,
    train_classifier,
    train_detector,
)

CLASSIFIER_KEYS = {"top1", "top2", "top3", "per_class", "unknown_rejected", "learned_rejected"}


def test_train_and_eval_classifier_smoke(tmp_path: Path) -> None:
    scenes = synthetic_scenes(8, seed=0)
    card = train_classifier(
        tmp_path, scenes=scenes, n_scenes=8, epochs=1, eval_scenes=0, progress=False
    )
    assert (tmp_path / "classifier.pt").stat().st_size < 2_000_000
    on_disk = json.loads((tmp_path / "classifier.json").read_text())
    assert on_disk["classes"] == ["crate", "pillar", "plank"] == card["classes"]
    assert on_disk["data"]["seed"] == 0 and on_disk["training"]["epochs"] == 1
    assert set(on_disk["held_out"]) >= CLASSIFIER_KEYS
    clf = ObjectClassifier.load(tmp_path)
    assert clf.outputs[3:] == list(INTERNAL_CLASSES), "no unlearned pieces: no explicit unknown"
    scores = eval_classifier(tmp_path, scenes=synthetic_scenes(3, seed=9), progress=False)
    assert set(scores) >= CLASSIFIER_KEYS
    json.dumps(scores)  # one JSON object


def test_train_and_eval_detector_smoke(tmp_path: Path) -> None:
    scenes = synthetic_scenes(8, seed=0)
    train_detector(
        tmp_path, scenes=scenes, n_scenes=8, epochs=1, batch_size=4, eval_scenes=0, progress=False
    )
    assert (tmp_path / "detector.pt").stat().st_size < 3_000_000
    card = json.loads((tmp_path / "detector.json").read_text())
    assert {"mean_iou", "map50"} <= set(card["held_out"])
    RobotDetector.load(tmp_path)
    scores = eval_detector(tmp_path, scenes=synthetic_scenes(3, seed=9), progress=False)
    assert {"mean_iou", "map50"} <= set(scores)
    json.dumps(scores)


@pytest.mark.slow
def test_train_on_simulator_renders_smoke(tmp_path: Path) -> None:
    """The `team train` path end to end: render, train, evaluate on a fresh seed, write."""
    card = train_classifier(tmp_path, n_scenes=4, epochs=1, eval_scenes=2, progress=False)
    assert card["held_out_eval"]["n_scenes"] == 2
    exposed = set(card["open_set"]["outlier_classes"])
    assert exposed <= {"random_object"} and bool(exposed) == card["explicit_unknown"]
    # `team train open-set` on those weights renders the same scenes and fits the same density
    inline = card["open_set"]["logit_density"]
    refitted = refit_logit_density(tmp_path, eval_scenes=0, progress=False)
    again = refitted["open_set"]["logit_density"]
    for key in ("means", "log_dets"):
        np.testing.assert_allclose(again[key], inline[key], rtol=1e-6, err_msg=key)
    assert again["threshold_by_camera"] == pytest.approx(inline["threshold_by_camera"])
    det = train_detector(
        tmp_path, n_scenes=4, epochs=1, batch_size=2, eval_scenes=2, progress=False
    )
    assert det["held_out_eval"]["refined_by_pieces"] is True
    assert {"mean_iou", "map50"} <= set(det["held_out_eval"])
