"""Missing or corrupt weights: a clear error naming the path, the reason and `team train ...`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from agents.perception.classifier import CROP, ObjectClassifier, ObjectClassifierNet
from agents.perception.detector import INPUT_H, INPUT_W, STRIDE, RobotDetector, RobotDetectorNet
from agents.perception.weights import WeightsError, save_model


def _classifier_card() -> dict:
    return {"classes": ["a", "b"], "architecture": {"crop": CROP, "width": 8}}


def test_missing_classifier_names_path_and_command(tmp_path: Path) -> None:
    with pytest.raises(WeightsError) as err:
        ObjectClassifier.load(tmp_path)
    text = str(err.value)
    assert str(tmp_path / "classifier.json") in text and "team train classifier" in text


def test_missing_weight_file_beside_a_card(tmp_path: Path) -> None:
    save_model(tmp_path, "classifier", ObjectClassifierNet(3, width=8), _classifier_card())
    (tmp_path / "classifier.pt").unlink()
    with pytest.raises(WeightsError, match=r"classifier\.pt: weight file missing.*team train"):
        ObjectClassifier.load(tmp_path)


def test_corrupt_weight_file(tmp_path: Path) -> None:
    save_model(tmp_path, "classifier", ObjectClassifierNet(3, width=8), _classifier_card())
    (tmp_path / "classifier.pt").write_bytes(b"\x00not a torch file")
    with pytest.raises(WeightsError, match=r"classifier\.pt: weight file corrupt"):
        ObjectClassifier.load(tmp_path)


def test_truncated_weight_file(tmp_path: Path) -> None:
    save_model(tmp_path, "classifier", ObjectClassifierNet(3, width=8), _classifier_card())
    pt = tmp_path / "classifier.pt"
    pt.write_bytes(pt.read_bytes()[:200])
    with pytest.raises(WeightsError, match="corrupt"):
        ObjectClassifier.load(tmp_path)


def test_weights_of_another_shape(tmp_path: Path) -> None:
    save_model(tmp_path, "classifier", ObjectClassifierNet(5, width=8), _classifier_card())
    with pytest.raises(WeightsError, match="do not fit"):
        ObjectClassifier.load(tmp_path)


def test_corrupt_card(tmp_path: Path) -> None:
    (tmp_path / "detector.json").write_text("{not json")
    with pytest.raises(
        WeightsError, match=r"detector\.json: model card unreadable.*train detector"
    ):
        RobotDetector.load(tmp_path)


def test_a_pickle_with_code_is_refused(tmp_path: Path) -> None:
    card = {"architecture": {"width": 8, "input_w": INPUT_W, "input_h": INPUT_H, "stride": STRIDE}}
    save_model(tmp_path, "detector", RobotDetectorNet(width=8), card)
    # a whole module pickled (code, not a state_dict): weights_only loading refuses it
    torch.save(RobotDetectorNet(width=8), tmp_path / "detector.pt")
    with pytest.raises(WeightsError, match="corrupt"):
        RobotDetector.load(tmp_path)


def test_round_trip(tmp_path: Path) -> None:
    card = {"architecture": {"width": 8, "input_w": INPUT_W, "input_h": INPUT_H, "stride": STRIDE}}
    save_model(tmp_path, "detector", RobotDetectorNet(width=8), card)
    det = RobotDetector.load(tmp_path)
    assert json.loads((tmp_path / "detector.json").read_text())["model"] == "detector"
    assert det.card["weights_bytes"] == (tmp_path / "detector.pt").stat().st_size


def test_local_view_takes_its_own_classifier_when_there_is_one(tmp_path: Path) -> None:
    save_model(tmp_path, "classifier", ObjectClassifierNet(3, width=8), _classifier_card())
    assert ObjectClassifier.load(tmp_path, camera="local").card["model"] == "classifier"
    local = {**_classifier_card(), "reject_threshold_by_camera": {"local": 0.3, "wide": 0.6}}
    save_model(tmp_path, "classifier_local", ObjectClassifierNet(3, width=8), local)
    clf = ObjectClassifier.load(tmp_path, camera="local")
    assert clf.card["model"] == "classifier_local" and clf.threshold == 0.3
    (tmp_path / "classifier_local.pt").write_bytes(b"junk")
    with pytest.raises(WeightsError, match=r"classifier_local\.pt.*`team train classifier`"):
        ObjectClassifier.load(tmp_path, camera="local")
