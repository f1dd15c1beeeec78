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
    "classifier": _lazy("lab.perception:train_classifier_task"),
    "detector": _lazy("lab.perception:train_detector_task"),
    "open-set": _lazy("lab.perception:refit_open_set_task"),
    "situation": _lazy("lab.eval.situation:train_situation"),
}
EVALUATIONS: dict[str, Task] = {
    "classifier": _lazy("lab.perception:eval_classifier_task"),
    "detector": _lazy("lab.perception:eval_detector_task"),
    "tracking": _lazy("lab.perception:eval_tracking_task"),
    "situation": _lazy("lab.eval.situation:eval_situation"),
    "roi": _lazy("lab.eval.roi:eval_roi"),
    "viewpoint": _lazy("lab.eval.viewpoint:eval_viewpoint"),
}
