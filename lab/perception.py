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
from lab import seeds


def _out(args: argparse.Namespace) -> Path:
    out = getattr(args, "out", None)
    return Path(out) if out else DEFAULT_MODEL_DIR


def _offset(args: argparse.Namespace) -> int | None:
    seed = getattr(args, "seed", None)
    return None if seed is None else int(seed)


def plan_train(args: argparse.Namespace) -> dict[str, list[int]]:
    """The render seeds of a training: the wide and local scenes (train range), its own
    held-out check (tune range)."""
    return {
        "train": seeds.TRAIN.episodes(2, _offset(args)),
        "tune": [seeds.TUNE.seed(_offset(args))],
    }


def plan_refit(args: argparse.Namespace) -> dict[str, list[int]]:
    """The refit renders the cards' own training seeds again (train range) and checks on the
    tune range."""
    return {"train": seeds.TRAIN.episodes(2), "tune": [seeds.TUNE.seed(_offset(args))]}


def plan_eval(args: argparse.Namespace) -> dict[str, list[int]]:
    return {"eval": [seeds.EVAL.seed(_offset(args))]}


def plan_tracking(args: argparse.Namespace) -> dict[str, list[int]]:
    return {"eval": seeds.EVAL.episodes(1 if _quick(args) else 2, _offset(args))}


def _quick(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "quick", False))


def train_classifier_task(args: argparse.Namespace) -> dict[str, Any]:
    from agents.perception.classifier import LOCAL_NAME
    from lab.train.perception import train_classifier

    plan = plan_train(args)
    quick, out, seed, check = _quick(args), _out(args), plan["train"][0], plan["tune"][0]
    size = {"n_scenes": 8, "epochs": 1, "eval_scenes": 3} if quick else {}
    wide = train_classifier(out, seed=seed, eval_seed=check, **size)  # type: ignore[arg-type]
    local = train_classifier(
        out,
        seed=seed,
        eval_seed=check,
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
    check = plan_refit(args)["tune"][0]
    cards = {
        name: refit_logit_density(out, name, eval_seed=check) for name in ("classifier", LOCAL_NAME)
    }
    return {name: card.get("held_out_eval") for name, card in cards.items()}


def train_detector_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import train_detector

    plan = plan_train(args)
    quick, out, seed, check = _quick(args), _out(args), plan["train"][0], plan["tune"][0]
    size = {"n_scenes": 8, "epochs": 1, "eval_scenes": 3, "batch_size": 4} if quick else {}
    card = train_detector(out, seed=seed, eval_seed=check, **size)  # type: ignore[arg-type]
    return {"detector": card.get("held_out_eval")}


def eval_classifier_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import eval_classifier

    n = 10 if _quick(args) else getattr(args, "scenes", None) or 150
    return eval_classifier(_out(args), n_scenes=n, seed=plan_eval(args)["eval"][0])


def eval_detector_task(args: argparse.Namespace) -> dict[str, Any]:
    from lab.train.perception import eval_detector

    n = 10 if _quick(args) else getattr(args, "scenes", None) or 200
    return eval_detector(_out(args), n_scenes=n, seed=plan_eval(args)["eval"][0])


def eval_tracking_task(args: argparse.Namespace) -> dict[str, Any]:
    """The transportation scenario (position error, the carried object's id)."""
    from lab.eval.tracking import eval_transport

    episodes = tuple(plan_tracking(args)["eval"])
    limit = 20.0 if _quick(args) else None
    return eval_transport(_out(args), episodes=episodes, max_time_s=limit)
