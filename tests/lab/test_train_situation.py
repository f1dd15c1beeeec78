"""`team train situation --quick --out DIR`: a tiny real run writes a model the wide view loads.

Needs the trained perception weights in models/ (the robot must be detected for any
document to be written).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.situation import SITUATIONS, SituationModel
from team.cli import main
from team.config import REPO_ROOT

MODELS = REPO_ROOT / "models"


@pytest.mark.slow  # eight short episodes over two processes: about a minute or two
def test_quick_training_writes_a_loadable_model_with_its_card(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if not (MODELS / "classifier.pt").is_file() or not (MODELS / "detector.pt").is_file():
        pytest.skip("perception weights are not in models/ yet (team train classifier/detector)")
    out = tmp_path / "situation"
    assert main(["train", "situation", "--quick", "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    model = SituationModel.load(out)
    card = json.loads((out / "situation_model.json").read_text())
    assert printed["model"] == str(out)
    assert card["data"]["quick"] is True
    assert set(card["data"]["documents_per_situation"]) == {s.value for s in SITUATIONS}
    assert card["data"]["train_episodes"] and card["data"]["held_out_episodes"]
    assert "held_out" in card["scores"] and "warning" in card["scores"]["held_out"]
    assert card["params"]["alpha_init"] == 0.5 and card["params"]["eta_init"] == 0.1
    assert len(model.vocabulary) > 3
