"""`team train|eval classifier|detector|tracking` entry points over the CLI's arguments.

Each takes the parsed arguments (`--out`, `--seed`, `--quick`) and returns one
JSON-able dict; progress goes to stderr. `team train classifier` makes both
classifiers: `classifier` (wide view, wide renders) and `classifier_local`
(local view, wide and local renders); `team train open-set` refits only their open-set
logit densities on the shipped weights.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from agents.perception.weights import DEFAULT_MODEL_DIR


def _out(args: argparse.Namespace) -> Path:
    out = getattr(args, "out", None)
    return Path(out) if out else DEFAULT_MODEL_DIR


def _seed(args: argparse.Namespace, default: int) -> int:
    seed = getattr(args, "seed", None)
    return default if seed is None else int(seed)


def _quick(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "quick", False))


def train_classifier_task(args: argparse.Namespace) -> dict[str, Any]:
    from agents.perception.classifier import LOCAL_NAME
    from lab.train.perception import train_classifier

    quick, out, seed = _quick(args), _out(args), _seed(args, 0)
    size = {"n_scenes": 8, "epochs": 1, "eval_scenes": 3} if quick else {}
    wide = train_classifier(out, seed=seed, **size)  # type: ignore[arg-type]
    local = train_classifier(
        out,
        seed=seed,
        name=LOCAL_NAME,
        local_scenes=4 if quick else 300,
        **size,  # type: ignore[arg-type]
    )
    return {"classifier": wide.get("held_out_eval"), LOCAL_NAME: local.get("held_out_eval")}


def refit_open_set_task(args: argparse.Namespace) -> dict[str, Any]:
    """`team train open-set`: both classifiers' logit densities, on their own training
    renders, without training the networks again (`team train classifier` fits them too)."""
    from agents.perception.classifier import LOCAL_NAME
    from lab.train.perception import refit_logit_density

    out = _out(args)
    cards = {name: refit_logit_density(out, name) for name in ("classifier", LOCAL_NAME)}
    return {name: card.get("held_out_eval") for name, card in cards.items()}


def train_detector_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import train_detector

    quick, out, seed = _quick(args), _out(args), _seed(args, 0)
    size = {"n_scenes": 8, "epochs": 1, "eval_scenes": 3, "batch_size": 4} if quick else {}
    card = train_detector(out, seed=seed, **size)  # type: ignore[arg-type]
    return {"detector": card.get("held_out_eval")}


def eval_classifier_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import EVAL_SEED, eval_classifier

    n = 10 if _quick(args) else 150
    return eval_classifier(_out(args), n_scenes=n, seed=_seed(args, EVAL_SEED))


def eval_detector_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import EVAL_SEED, eval_detector

    n = 10 if _quick(args) else 200
    return eval_detector(_out(args), n_scenes=n, seed=_seed(args, EVAL_SEED))


def eval_tracking_task(args: argparse.Namespace) -> dict[str, Any]:
    """The transportation scenario (position error, the carried object's id)."""
    from lab.eval.tracking import eval_transport

    episodes = (0,) if _quick(args) else (0, 1)
    limit = 20.0 if _quick(args) else None
    return eval_transport(_out(args), episodes=episodes, max_time_s=limit)
