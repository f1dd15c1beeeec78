"""Model cards get their evaluation scores from the code that measured them.

`record(result)` writes the figures of one full `team eval all` run into the cards in
models/ (the classifier's, the detector's, the situation model's), under `eval`, with the
command and the episodes that produced them; `record_situation` those of one `team eval
situation` run into the card of the situation model it scored. Nothing else writes those
fields.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from team.config import REPO_ROOT

MODELS = REPO_ROOT / "models"
COMMAND = "team eval all --json"


def _write(path: Path, update: dict[str, Any], where: tuple[str, ...]) -> None:
    if not path.is_file():
        return
    card = json.loads(path.read_text())
    node = card
    for key in where[:-1]:
        node = node.setdefault(key, {})
    node[where[-1]] = update
    path.write_text(json.dumps(card, indent=2, default=float) + "\n")


def record_situation(
    result: dict[str, Any], model_dir: Path, command: str, scenario: str | None = None
) -> None:
    """`team eval situation`'s figures into the card of the model it scored: scores.eval for
    every scenario, scores.eval_by_scenario.<name> for one (`--scenario`)."""
    header = {"measured_by": command, "date": time.strftime("%Y-%m-%d", time.gmtime())}
    where = ("scores", "eval") if scenario is None else ("scores", "eval_by_scenario", scenario)
    _write(model_dir / "situation_model.json", {**header, **result}, where)


def record(result: dict[str, Any], models: Path = MODELS) -> None:
    stamp = time.strftime("%Y-%m-%d", time.gmtime())
    header = {"measured_by": COMMAND, "date": stamp}
    classifier = result.get("classifier")
    if isinstance(classifier, dict):
        _write(models / "classifier.json", {**header, **classifier}, ("eval",))
    detector = result.get("detector")
    if isinstance(detector, dict):
        _write(models / "detector.json", {**header, **detector}, ("eval",))
    situation = result.get("situation")
    if isinstance(situation, dict):
        _write(
            models / "situation" / "situation_model.json",
            {**header, **situation},
            ("scores", "eval"),
        )
