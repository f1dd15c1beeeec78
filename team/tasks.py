"""`team train WHAT` and `team eval WHAT`: names to the functions that do them.

Each entry takes the parsed CLI arguments and returns a JSON-able result (or
None when it prints its own). The functions live beside the algorithms they
train or evaluate; this table only names them, so `team --help` stays fast.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from team.config import import_object

Task = Callable[[argparse.Namespace], Any]


def _lazy(path: str) -> Task:
    def run(args: argparse.Namespace) -> Any:
        return import_object(path)(args)

    return run


TRAINERS: dict[str, Task] = {
    "classifier": _lazy("agents.perception.tasks:train_classifier_task"),
    "detector": _lazy("agents.perception.tasks:train_detector_task"),
    "open-set": _lazy("agents.perception.tasks:refit_open_set_task"),
    "situation": _lazy("agents.evaluation.situation:train_situation"),
}
EVALUATIONS: dict[str, Task] = {
    "classifier": _lazy("agents.perception.tasks:eval_classifier_task"),
    "detector": _lazy("agents.perception.tasks:eval_detector_task"),
    "tracking": _lazy("agents.perception.tasks:eval_tracking_task"),
    "situation": _lazy("agents.evaluation.situation:eval_situation"),
    "roi": _lazy("agents.evaluation.roi:eval_roi"),
    "viewpoint": _lazy("agents.local_view.evaluation:eval_viewpoint"),
}
