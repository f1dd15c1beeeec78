"""The classifier's logit density: a confident softmax far from every learned class is unknown."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.perception.classifier import (
    CROP,
    MIN_SIZE_PIECES,
    UNKNOWN,
    LogitDensity,
    ObjectClassifier,
    ObjectClassifierNet,
    SizeDensity,
)
from agents.perception.weights import WeightsError, save_model

CLASSES = ["crate", "debris"]
OUTPUTS = 3  # the two classes and robot_part


def _two_clusters(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Logits of crates around (4, 0, 0) and of debris around (0, 4, 0)."""
    crate = rng.normal((4.0, 0.0, 0.0), 0.3, size=(200, OUTPUTS))
    debris = rng.normal((0.0, 4.0, 0.0), 0.3, size=(200, OUTPUTS))
    return np.concatenate([crate, debris]), np.repeat([0, 1], 200)


def test_density_scores_a_learned_piece_low_and_a_stranger_high() -> None:
    x, y = _two_clusters(np.random.default_rng(0))
    density = LogitDensity.fit(x, y, len(CLASSES))
    near = density.score(np.array([[4.0, 0.1, 0.0], [0.1, 3.9, 0.0]]))
    # as sure of debris as any debris (softmax ~1), but far beyond what debris looked like
    stranger = density.score(np.array([[0.0, 9.0, 0.0]]))
    typical = np.quantile(density.score(x), 0.99)
    assert near.max() < typical < stranger[0]
    np.testing.assert_array_equal(density.means.shape, (2, OUTPUTS))


def test_density_card_round_trip_and_shapes_checked() -> None:
    x, y = _two_clusters(np.random.default_rng(1))
    density = LogitDensity.fit(x, y, len(CLASSES))
    again = LogitDensity.from_card(density.to_card(), len(CLASSES), threshold=5.0)
    probe = x[:7]
    np.testing.assert_allclose(again.score(probe), density.score(probe))
    with pytest.raises(ValueError, match="does not fit 3 classes"):
        LogitDensity.from_card(density.to_card(), 3, threshold=5.0)
    with pytest.raises(ValueError, match="threshold"):
        LogitDensity.from_card(density.to_card(), len(CLASSES), threshold=float("nan"))
    corrupt = density.to_card()
    corrupt["means"][0][0] = float("nan")
    with pytest.raises(ValueError, match="not finite"):
        LogitDensity.from_card(corrupt, len(CLASSES), threshold=5.0)


def _card(density: LogitDensity | None, threshold: float) -> dict:
    card: dict = {
        "classes": CLASSES,
        "internal_classes": ["robot_part"],
        "architecture": {"crop": CROP, "width": 8},
        "reject_threshold": 0.5,
        "open_set": {},
    }
    if density is not None:
        card["open_set"]["logit_density"] = {
            **density.to_card(),
            "threshold_by_camera": {"wide": threshold},
        }
    return card


def test_a_confident_stranger_is_unknown_but_keeps_its_best_name_for_grouping() -> None:
    x, y = _two_clusters(np.random.default_rng(2))
    density = LogitDensity.fit(x, y, len(CLASSES))
    threshold = float(np.quantile(density.score(x), 0.99))
    logits = np.array([[0.1, 4.1, 0.0], [0.0, 9.0, 0.0]], dtype=np.float32)
    with_density = ObjectClassifier(ObjectClassifierNet(OUTPUTS, 8), _card(density, threshold))
    debris, stranger = with_density.decide(logits)
    assert debris.names[0][0] == "debris" and debris.familiar
    assert stranger.names == [(UNKNOWN, 1.0)] and not stranger.familiar
    assert stranger.best == "debris" and stranger.known_score > 0.99
    # without a density the softmax alone decides: the stranger is debris
    softmax_only = ObjectClassifier(ObjectClassifierNet(OUTPUTS, 8), _card(None, threshold))
    assert softmax_only.decide(logits)[1].names[0][0] == "debris"


def test_a_broken_density_in_the_card_refuses_to_load(tmp_path: Path) -> None:
    x, y = _two_clusters(np.random.default_rng(3))
    card = _card(LogitDensity.fit(x, y, len(CLASSES)), 10.0)
    card["open_set"]["logit_density"]["means"] = [[1.0, 2.0]]  # one class, two outputs
    save_model(tmp_path, "classifier", ObjectClassifierNet(OUTPUTS, width=8), card)
    with pytest.raises(WeightsError, match=r"classifier\.json: .*open set unusable .*does not fit"):
        ObjectClassifier.load(tmp_path)


def test_a_class_without_pieces_never_makes_a_piece_familiar() -> None:
    x, y = _two_clusters(np.random.default_rng(4))
    crates = y == 0
    density = LogitDensity.fit(x[crates], y[crates], len(CLASSES))
    # the unseen class sits at the overall mean with the pooled spread, but never wins
    at_its_mean = density.means[1:2]
    assert density.score(at_its_mean)[0] < 1e5
    debris_like = np.array([[0.0, 4.0, 0.0]])
    assert density.score(debris_like)[0] > np.quantile(density.score(x[crates]), 0.99)


# --- the size density: a size implausible for the best class makes a piece unknown -------


def _debris_and_crates(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Log-size features: flat debris piles (tight) and crates of many sizes (loose)."""
    debris = rng.normal(np.log([0.35, 0.25, 0.12]), 0.05, size=(300, 3))
    crates = rng.normal(np.log([0.4, 0.3, 0.27]), 0.3, size=(300, 3))
    return np.concatenate([crates, debris]), np.repeat([0, 1], 300)


def test_a_size_far_from_its_class_is_implausible_and_each_class_has_its_own_threshold() -> None:
    x, y = _debris_and_crates(np.random.default_rng(5))
    sizes = SizeDensity.fit(x, y, len(CLASSES), quantile=0.99)
    # per class, about 1 % of its own pieces lie beyond its threshold
    for c in range(len(CLASSES)):
        own = x[y == c]
        share = 1.0 - sizes.plausible(own, np.full(len(own), c)).mean()
        assert 0.0 < share < 0.03
    teddy = np.log([[0.27, 0.19, 0.155]])  # shorter and taller than any debris pile
    assert not sizes.plausible(teddy, np.array([1]))[0]
    assert sizes.plausible(np.log([[0.35, 0.25, 0.12]]), np.array([1]))[0]
    # the same size named a crate is plausible: crates come in every size
    assert sizes.plausible(teddy, np.array([0]))[0]


def test_the_size_density_refuses_bad_settings_and_round_trips() -> None:
    x, y = _debris_and_crates(np.random.default_rng(6))
    with pytest.raises(ValueError, match="quantile"):
        SizeDensity.fit(x, y, len(CLASSES), quantile=0.0)
    with pytest.raises(ValueError, match="quantile"):
        SizeDensity.fit(x, y, len(CLASSES), quantile=1.5)
    # too few pieces of debris: no Gaussian, every size admitted, written as null
    few = np.concatenate([np.flatnonzero(y == 0), np.flatnonzero(y == 1)[: MIN_SIZE_PIECES - 1]])
    sizes = SizeDensity.fit(x[few], y[few], len(CLASSES), quantile=0.95)
    entry = sizes.to_card()
    assert entry["thresholds"][1] is None and entry["thresholds"][0] > 0
    again = SizeDensity.from_card(entry, len(CLASSES))
    np.testing.assert_allclose(again.distance(x[:5], y[:5]), sizes.distance(x[:5], y[:5]))
    assert again.plausible(np.log([[5.0, 5.0, 5.0]]), np.array([1]))[0]
    for broken in ({"thresholds": [1.0]}, {"thresholds": [1.0, -2.0]}, {"means": [[0.0] * 3]}):
        with pytest.raises(ValueError, match="does not fit 2 classes"):
            SizeDensity.from_card({**entry, **broken}, len(CLASSES))


def _size_card(sizes: SizeDensity, cameras: list[str]) -> dict:
    card = _card(None, 0.0)
    card["open_set"]["size_density"] = {**sizes.to_card(), "cameras": cameras}
    return card


def test_a_sure_debris_of_a_teddy_size_is_unknown_but_keeps_its_best_name() -> None:
    x, y = _debris_and_crates(np.random.default_rng(7))
    sizes = SizeDensity.fit(x, y, len(CLASSES), quantile=0.99)
    clf = ObjectClassifier(ObjectClassifierNet(OUTPUTS, 8), _size_card(sizes, ["wide"]))
    sure_debris = np.array([[0.0, 6.0, 0.0], [0.0, 6.0, 0.0]], dtype=np.float32)
    piece_sizes = np.log([[0.35, 0.25, 0.12], [0.27, 0.19, 0.155]]).astype(np.float32)
    pile, teddy = clf.decide(sure_debris, piece_sizes)
    assert pile.names[0][0] == "debris" and pile.familiar
    assert teddy.names == [(UNKNOWN, 1.0)] and not teddy.familiar and teddy.best == "debris"
    # without sizes (or on a camera the density was not chosen for) the softmax decides
    assert clf.decide(sure_debris)[1].names[0][0] == "debris"
    local = ObjectClassifier(ObjectClassifierNet(OUTPUTS, 8), _size_card(sizes, ["wide"]), "local")
    assert local.decide(sure_debris, piece_sizes)[1].names[0][0] == "debris"


def test_a_broken_size_density_in_the_card_refuses_to_load(tmp_path: Path) -> None:
    x, y = _debris_and_crates(np.random.default_rng(8))
    card = _size_card(SizeDensity.fit(x, y, len(CLASSES), quantile=0.99), ["wide"])
    card["open_set"]["size_density"]["thresholds"] = [1.0, float("nan")]
    save_model(tmp_path, "classifier", ObjectClassifierNet(OUTPUTS, width=8), card)
    with pytest.raises(WeightsError, match=r"classifier\.json: .*open set unusable .*size density"):
        ObjectClassifier.load(tmp_path)
