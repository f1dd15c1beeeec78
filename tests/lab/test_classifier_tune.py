"""`team tune classifier`: the open-set rule replayed on hand-made objects, and its search."""

from __future__ import annotations

import numpy as np
import pytest

from agents.perception.classifier import SizeDensity
from lab.eval.classifier_tune import (
    OpenSetRule,
    RuleInputs,
    TuneError,
    figures,
    rejected,
    search,
)

N_CLASSES = 2  # crate, debris
PILE = np.log([0.35, 0.25, 0.12])  # a debris pile's size features
TEDDY = np.log([0.27, 0.19, 0.155])


def _inputs(rows: list[dict], pieces: int = 200) -> RuleInputs:
    """Objects from rows of (truth, score, logit, size, cls, explicit, held); the learned
    pieces are debris piles and crates of many sizes."""
    rng = np.random.default_rng(0)
    piece_sizes = np.concatenate(
        [
            rng.normal(np.log([0.4, 0.3, 0.27]), 0.3, (pieces, 3)),
            rng.normal(PILE, 0.05, (pieces, 3)),
        ]
    )

    def col(key: str, default: object) -> list:
        return [r.get(key, default) for r in rows]

    return RuleInputs(
        truth=col("truth", "debris"),
        explicit=np.array(col("explicit", False), dtype=bool),
        score=np.array(col("score", 0.99)),
        logit_score=np.array(col("logit", 0.0)),
        lead_sizes=np.array(col("size", PILE)).reshape(-1, 3),
        lead_class=np.array(col("cls", 1), dtype=np.int64),
        held=np.array(col("held", False), dtype=bool),
        published_unknown=np.zeros(len(rows), dtype=bool),
        piece_sizes=piece_sizes,
        piece_classes=np.repeat([0, 1], pieces),
    )


def test_each_part_of_the_rule_rejects_and_a_held_object_is_judged_by_its_softmax_only() -> None:
    inputs = _inputs(
        [
            {},  # a sure, familiar debris pile: kept
            {"explicit": True},  # the unknown output wins
            {"score": 0.5},  # unsure
            {"logit": 30.0},  # logits unlike any learned piece's
            {"size": TEDDY},  # too tall for its length to be debris
            {"size": TEDDY, "logit": 30.0, "held": True},  # in the gripper: density spared
            {"score": 0.5, "held": True},  # ... but not the softmax
        ]
    )
    sizes = SizeDensity.fit(inputs.piece_sizes, inputs.piece_classes, N_CLASSES, 0.99)
    rule = OpenSetRule(reject_threshold=0.8, density_threshold=20.0, size_quantile=0.99)
    got = rejected(inputs, rule, sizes).tolist()
    assert got == [False, True, True, True, True, False, True]
    # without a size density the teddy-sized pile is kept
    assert not rejected(inputs, rule, None)[4]


def test_figures_leave_the_exposed_outliers_out_of_the_headline() -> None:
    inputs = _inputs(
        [
            {"truth": "debris"},
            {"truth": "crate", "cls": 0},
            {"truth": "unlearned:teddy"},
            {"truth": "unlearned:random_object"},
        ]
    )
    named = np.array([True, False, False, True])
    out = figures(inputs, named, exposed=["random_object"])
    assert out["learned_rejected"] == 0.5
    assert out["unknown_rejected"] == 0.0  # the teddy was kept; the random object does not count
    assert out["unknown_rejected_per_class"] == {"random_object": 1.0, "teddy": 0.0}
    assert out["n_unknown_held_out"] == 1


def test_search_takes_the_size_rule_when_the_softmax_alone_cannot_hold_the_budget() -> None:
    # 40 learned piles, sure; two of them unsure (0.6). Teddies are surer than those two, so
    # a softmax threshold that rejects teddies rejects the unsure piles too (2/40 = 0.05 >
    # budget). Only their size sets them apart.
    rows: list[dict[str, object]] = [{"score": 0.6 if k < 2 else 0.99} for k in range(40)]
    rows += [{"truth": "unlearned:teddy", "size": TEDDY, "score": 0.95} for _ in range(10)]
    inputs = _inputs(rows)
    rule, sizes, points = search(inputs, N_CLASSES, exposed=[], budget=0.03)
    chosen = figures(inputs, rejected(inputs, rule, sizes), [])
    assert chosen["learned_rejected"] <= 0.03
    assert chosen["unknown_rejected"] == 1.0
    assert rule.size_quantile is not None and sizes is not None
    assert rule.reject_threshold < 0.6  # the unsure piles are kept
    # every grid point is reported, and none within the budget rejects more teddies
    within = [p for p in points if p["learned_rejected"] <= 0.03]
    assert max(p["unknown_rejected"] for p in within) == 1.0
    assert any(p["size_quantile"] is None for p in points)


@pytest.mark.parametrize("budget", [0.0, 1.0, -0.1, float("nan")])
def test_a_budget_outside_0_1_is_refused(budget: float) -> None:
    inputs = _inputs([{}])
    with pytest.raises(TuneError, match="budget"):
        search(inputs, N_CLASSES, exposed=[], budget=budget)


def test_no_learned_objects_is_refused() -> None:
    inputs = _inputs([{"truth": "unlearned:teddy"}])
    with pytest.raises(TuneError, match="no learned objects"):
        search(inputs, N_CLASSES, exposed=[])
