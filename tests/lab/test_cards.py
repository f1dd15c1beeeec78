"""Model cards get their scores from the code that measured them (lab.cards)."""

from __future__ import annotations

import json
from pathlib import Path

from lab import cards


def test_a_situation_evaluation_is_written_into_the_card_of_the_model_it_scored(
    tmp_path: Path,
) -> None:
    card = tmp_path / "situation_model.json"
    card.write_text(json.dumps({"scores": {"held_out": {"kept": 1}}}))
    cards.record_situation({"collision": {"CR": 0.5}}, tmp_path, "team eval situation --json")
    cards.record_situation({"collision": {"CR": 0.7}}, tmp_path, "…", scenario="unlearned")
    scores = json.loads(card.read_text())["scores"]
    assert scores["held_out"] == {"kept": 1}
    assert scores["eval"]["collision"] == {"CR": 0.5}
    assert scores["eval"]["measured_by"] == "team eval situation --json"
    assert scores["eval_by_scenario"]["unlearned"]["collision"] == {"CR": 0.7}


def test_no_card_no_write(tmp_path: Path) -> None:
    cards.record_situation({"collision": {"CR": 0.5}}, tmp_path, "team eval situation --json")
    assert not (tmp_path / "situation_model.json").exists()
