"""`team tune classifier`: the wide classifier's open-set rule, chosen on the tune range.

The rule (agents.perception.classifier, grouped by agents.perception.pipeline.group_pieces):
an object is unknown when the explicit unknown output wins for its biggest piece, when its
pixel-weighted best-class softmax is below `reject_threshold`, or, unless the gripper holds
it off the floor, when its biggest piece's logits (LogitDensity) or metric size
(SizeDensity) lie where no learned piece's do. Three settings: the softmax threshold, the
logit-density threshold and the size quantile (each class's size threshold is that quantile
of its own learned pieces' distances).

Why a search: the thresholds calibrated at training (a fixed quantile of held-out learned
pieces) rejected 6.3 % of the learned objects of the tune range and still took half of its
teddies for debris at softmax 0.92-0.99 with familiar logits; the size is what tells them
apart (a teddy is taller for its length than any debris pile).

The search renders tune-range scenes once, as `team eval classifier` renders eval ones (the
run-time front end, one forward pass per scene, the wide view's grouping), keeps per object
what the rule reads, fits the size Gaussians on the learned pieces of those scenes and
replays the rule for every grid point (`rejected`; the replay of the card's own rule must
agree with the grouping's decisions, `replay_agrees`). The chosen point rejects the most
held-out unknown objects (duck, teddy, soccer ball: the tune range's scenes of them; the
eval range's are other scenes of the same classes) among those that reject at most
`budget` of the learned objects. `--write` puts it into `<out>/classifier.json` with the
tune figures; the weights stay as they are. `team train classifier` and `team train
open-set` calibrate afresh and drop the choice: run this again after them.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from numpy.typing import NDArray

from agents.perception.classifier import UNKNOWN, ObjectClassifier, SizeDensity
from agents.perception.pipeline import PerceptionParams, group_pieces
from agents.perception.weights import DEFAULT_MODEL_DIR, load_card
from lab import seeds
from lab.entries import EntryError
from lab.train.perception import (
    MIN_PURITY,
    OPEN_SET_SCORE,
    TRAIN_THREADS,
    piece_labels,
    render_scenes,
    scene_pieces,
)

#: The share of learned objects the chosen rule may reject on the tune range: under the
#: DESIGN §9 limit of 0.05 by about two standard errors of a 150-scene eval (~1000 objects).
LEARNED_REJECTED_BUDGET: Final = 0.035
STREAMS: Final = 3  # render streams of the tune range (seeds), SCENES_PER_STREAM each
SCENES_PER_STREAM: Final = 50
SOFTMAX_GRID: Final = tuple(round(0.05 * k, 2) for k in range(0, 19))  # 0.0 .. 0.9
#: logit-density thresholds as quantiles of the learned objects' own scores (1.0: the largest)
DENSITY_QUANTILES: Final = (0.9, 0.93, 0.95, 0.96, 0.97, 0.98, 0.99, 1.0)
#: None: no size density
SIZE_QUANTILES: Final = (None, 0.9, 0.93, 0.95, 0.96, 0.97, 0.98, 0.99, 0.995, 1.0)
UNLEARNED: Final = "unlearned:"


class TuneError(EntryError):
    """A tuning request that cannot be honoured (a budget outside (0, 1), no objects)."""


@dataclass(frozen=True, slots=True)
class OpenSetRule:
    reject_threshold: float  # pixel-weighted best-class softmax below this: unknown
    density_threshold: float  # biggest piece's LogitDensity score above this: unknown
    size_quantile: float | None  # per-class size threshold at this quantile (None: off)


@dataclass(slots=True)
class RuleInputs:
    """Per scored object (the biggest group made mostly of one true object), what the rule
    reads; and the learned pieces the size Gaussians are fitted on."""

    truth: list[str]  # a learned class or "unlearned:<cls>"
    explicit: NDArray[np.bool_]  # the biggest piece's unknown output beats every learned one
    score: NDArray[np.float64]  # pixel-weighted best learned-class softmax
    logit_score: NDArray[np.float64]  # the biggest piece's LogitDensity score
    lead_sizes: NDArray[np.float64]  # (N, 3) the biggest piece's size features
    lead_class: NDArray[np.int64]  # the biggest piece's best learned class
    held: NDArray[np.bool_]  # touches the robot off the floor: only the softmax decides
    published_unknown: NDArray[np.bool_]  # what the grouping decided with the card's rule
    piece_sizes: NDArray[np.float64]  # (M, 3) learned pieces' size features
    piece_classes: NDArray[np.int64]  # their true class index
    n_scenes: int = 0

    @property
    def learned(self) -> NDArray[np.bool_]:
        return np.array([not t.startswith(UNLEARNED) for t in self.truth], dtype=bool)


def rejected(inputs: RuleInputs, rule: OpenSetRule, sizes: SizeDensity | None) -> NDArray[np.bool_]:
    """Which objects the rule names unknown (the grouping's decision, replayed)."""
    unfamiliar = inputs.logit_score > rule.density_threshold
    if sizes is not None and len(inputs.truth):
        unfamiliar = unfamiliar | ~sizes.plausible(inputs.lead_sizes, inputs.lead_class)
    return np.asarray(
        inputs.explicit | (inputs.score < rule.reject_threshold) | (unfamiliar & ~inputs.held)
    )


def figures(
    inputs: RuleInputs, named_unknown: NDArray[np.bool_], exposed: Iterable[str]
) -> dict[str, Any]:
    """learned_rejected, and unknown_rejected over the unlearned classes never trained on
    (not the exposed outliers), with the share per unlearned class, as `team eval` counts."""
    learned = inputs.learned
    exposed_names = {UNLEARNED + c for c in exposed}
    held_out = np.array(
        [(not k) and t not in exposed_names for t, k in zip(inputs.truth, learned, strict=True)],
        dtype=bool,
    )
    per_class = {
        t[len(UNLEARNED) :]: float(named_unknown[[x == t for x in inputs.truth]].mean())
        for t in sorted({t for t in inputs.truth if t.startswith(UNLEARNED)})
    }
    return {
        "learned_rejected": float(named_unknown[learned].mean()) if learned.any() else None,
        "unknown_rejected": float(named_unknown[held_out].mean()) if held_out.any() else None,
        "unknown_rejected_per_class": per_class,
        "n_learned": int(learned.sum()),
        "n_unknown_held_out": int(held_out.sum()),
    }


def search(
    inputs: RuleInputs,
    n_classes: int,
    exposed: Sequence[str],
    budget: float = LEARNED_REJECTED_BUDGET,
) -> tuple[OpenSetRule, SizeDensity | None, list[dict[str, Any]]]:
    """Every grid point's figures; the chosen rule (most unknowns rejected within `budget`
    of learned objects rejected; ties: fewer learned rejected) and its size density."""
    if not 0.0 < budget < 1.0:
        raise TuneError(f"learned-rejected budget {budget} is not in (0, 1)")
    learned = inputs.learned
    if not learned.any():
        raise TuneError("no learned objects in the tune scenes: nothing to hold the budget on")
    own = inputs.logit_score[learned & ~inputs.explicit]
    densities = (
        sorted({float(np.quantile(own, q)) for q in DENSITY_QUANTILES}) if len(own) else [np.inf]
    )
    size_models = {
        q: None
        if q is None
        else SizeDensity.fit(inputs.piece_sizes, inputs.piece_classes, n_classes, q)
        for q in SIZE_QUANTILES
    }
    points: list[dict[str, Any]] = []
    best: tuple[tuple[float, float], OpenSetRule] | None = None
    for ts, td, q in itertools.product(SOFTMAX_GRID, densities, SIZE_QUANTILES):
        rule = OpenSetRule(ts, td, q)
        got = figures(inputs, rejected(inputs, rule, size_models[q]), exposed)
        points.append({**asdict(rule), **got})
        lr, ur = got["learned_rejected"], got["unknown_rejected"] or 0.0
        if lr <= budget and (best is None or (ur, -lr) > best[0]):
            best = ((ur, -lr), rule)
    if best is None:
        raise TuneError(
            f"no grid point rejects at most {budget} of the learned objects "
            "(the explicit unknown output alone rejects more)"
        )
    rule = best[1]
    return rule, size_models[rule.size_quantile], points


def collect(
    clf: ObjectClassifier, scenes: Iterable[Any], params: PerceptionParams | None = None
) -> RuleInputs:
    """The rule's inputs on labelled scenes, through the wide view's front end and grouping."""
    p = params or PerceptionParams()
    n_cls = len(clf.classes)
    index = {c: i for i, c in enumerate(clf.classes)}
    rows: dict[str, list[Any]] = {
        k: [] for k in ("truth", "explicit", "score", "logit", "size", "cls", "held", "pub")
    }
    piece_sizes: list[NDArray[np.float32]] = []
    piece_classes: list[int] = []
    n_scenes = 0
    for sc in scenes:
        n_scenes += 1
        got = scene_pieces(sc, p)
        if got is None:
            continue
        pieces, truth = got
        logits = clf.logits(pieces.crops, pieces.sizes)
        classes = clf.decide(logits, pieces.sizes)
        for size, name in zip(pieces.sizes, piece_labels(sc, pieces, truth), strict=True):
            if name in index:
                piece_sizes.append(size)
                piece_classes.append(index[name])
        logit_scores = (
            clf.density.score(logits) if clf.density is not None else np.zeros(len(logits))
        )
        flat = truth.ravel()
        best: dict[int, tuple[int, Any]] = {}
        for g in group_pieces(pieces, classes, clf.classes, clf.threshold):
            ids, counts = np.unique(flat[g.pixels], return_counts=True)
            j = int(np.argmax(counts))
            if (
                counts[j] >= MIN_PURITY * len(g.pixels)
                and len(g.pixels) > best.get(int(ids[j]), (0, None))[0]
            ):
                best[int(ids[j])] = (len(g.pixels), g)
        for inst in sc.instances:
            if int(inst.instance_id) not in best:
                continue  # missed by the segmentation: no rule decides it
            g = best[int(inst.instance_id)][1]
            weights = np.array([len(pieces.segments[i].pixels) for i in g.members], float)
            lead = g.members[int(np.argmax(weights))]
            rows["truth"].append(inst.cls if inst.learned else UNLEARNED + inst.cls)
            rows["explicit"].append(
                clf.explicit_unknown and bool(logits[lead, -1] > logits[lead, :n_cls].max())
            )
            rows["score"].append(
                float(np.average([classes[i].known_score for i in g.members], weights=weights))
            )
            rows["logit"].append(float(logit_scores[lead]))
            rows["size"].append(pieces.sizes[lead])
            rows["cls"].append(int(np.argmax(classes[lead].probabilities)))
            rows["held"].append(bool(g.touches_robot and not g.on_floor))
            rows["pub"].append(g.classification.names[0][0] == UNKNOWN)
    return RuleInputs(
        truth=rows["truth"],
        explicit=np.array(rows["explicit"], dtype=bool),
        score=np.array(rows["score"], dtype=np.float64),
        logit_score=np.array(rows["logit"], dtype=np.float64),
        lead_sizes=np.array(rows["size"], dtype=np.float64).reshape(-1, 3),
        lead_class=np.array(rows["cls"], dtype=np.int64),
        held=np.array(rows["held"], dtype=bool),
        published_unknown=np.array(rows["pub"], dtype=bool),
        piece_sizes=np.array(piece_sizes, dtype=np.float64).reshape(-1, 3),
        piece_classes=np.array(piece_classes, dtype=np.int64),
        n_scenes=n_scenes,
    )


def plan_tune(args: argparse.Namespace) -> dict[str, list[int]]:
    """The render seeds: STREAMS streams of the tune range (`--seed` shifts them)."""
    offset = getattr(args, "seed", None)
    return {"tune": seeds.TUNE.episodes(1 if _quick(args) else STREAMS, offset)}


def _quick(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "quick", False))


def tune_classifier(args: argparse.Namespace) -> dict[str, Any]:
    """`team tune classifier [--write] [--out DIR]`: the search's choice and the card's own
    rule on the same tune objects; `--write` records the choice in the wide card."""
    torch.set_num_threads(TRAIN_THREADS)
    out = Path(getattr(args, "out", None) or DEFAULT_MODEL_DIR)
    clf = ObjectClassifier.load(out, "wide")
    streams = plan_tune(args)["tune"]
    per_stream = 4 if _quick(args) else SCENES_PER_STREAM
    started = time.process_time()
    inputs = _merge([collect(clf, render_scenes(per_stream, s)) for s in streams])
    exposed = list(clf.card.get("open_set", {}).get("outlier_classes", []))
    current = OpenSetRule(clf.threshold, _density_threshold(clf), None)
    replay = rejected(inputs, current, clf.size_density)
    rule, sizes, points = search(inputs, len(clf.classes), exposed)
    result = {
        "seeds": streams,
        "scenes": inputs.n_scenes,
        "objects": len(inputs.truth),
        "learned_pieces": len(inputs.piece_classes),
        "budget": LEARNED_REJECTED_BUDGET,
        "replay_agrees": float((replay == inputs.published_unknown).mean())
        if len(replay)
        else None,
        "card_rule": {**asdict(current), **figures(inputs, replay, exposed)},
        "chosen": {**asdict(rule), **figures(inputs, rejected(inputs, rule, sizes), exposed)},
        "grid_points": len(points),
        "cpu_s": round(time.process_time() - started, 1),
    }
    if getattr(args, "write", False):
        write_rule(out, rule, sizes, result)
        result["written"] = str(out / "classifier.json")
    return result


def write_rule(
    model_dir: Path, rule: OpenSetRule, sizes: SizeDensity | None, result: dict[str, Any]
) -> None:
    """The chosen rule into the wide classifier's card (its wide-camera settings only)."""
    card = load_card(model_dir, ObjectClassifier.NAME)
    card["reject_threshold"] = rule.reject_threshold
    card.setdefault("reject_threshold_by_camera", {})["wide"] = rule.reject_threshold
    open_set = card.setdefault("open_set", {})
    open_set["logit_density"]["threshold_by_camera"]["wide"] = rule.density_threshold
    if sizes is None:
        open_set.pop("size_density", None)
    else:
        open_set["size_density"] = {
            **sizes.to_card(),
            "cameras": ["wide"],
            "quantile": rule.size_quantile,
            "fitted_on": (
                f"{result['learned_pieces']} learned pieces of {result['scenes']} tune-range "
                f"scenes (render seeds {result['seeds']})"
            ),
        }
    open_set["score"] = OPEN_SET_SCORE
    open_set["tuned"] = {
        "by": "team tune classifier --write",
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        **{k: result[k] for k in ("seeds", "scenes", "objects", "budget", "replay_agrees")},
        "before": result["card_rule"],
        "tune": result["chosen"],
    }
    path = Path(model_dir) / f"{ObjectClassifier.NAME}.json"
    path.write_text(json.dumps(card, indent=2) + "\n")


def _density_threshold(clf: ObjectClassifier) -> float:
    return float(clf.density.threshold) if clf.density is not None else float("inf")


def _merge(parts: list[RuleInputs]) -> RuleInputs:
    def cat(name: str) -> Any:
        return np.concatenate([getattr(p, name) for p in parts])

    return RuleInputs(
        truth=[t for p in parts for t in p.truth],
        explicit=cat("explicit"),
        score=cat("score"),
        logit_score=cat("logit_score"),
        lead_sizes=cat("lead_sizes"),
        lead_class=cat("lead_class"),
        held=cat("held"),
        published_unknown=cat("published_unknown"),
        piece_sizes=cat("piece_sizes"),
        piece_classes=cat("piece_classes"),
        n_scenes=sum(p.n_scenes for p in parts),
    )
