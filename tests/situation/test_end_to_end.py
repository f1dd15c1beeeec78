"""The situation model end to end on synthetic episodes (tests/situation/synthetic.py).

Train on seeded synthetic episodes, evaluate on others, as `team train situation` and `team
eval` will on simulator episodes. This shows that the sentence tokens separate the three
situations and that the warning targets of DESIGN §9 are reachable; it says nothing about
real episodes, whose numbers `team eval` must measure.

The thresholds sit below what the current code scores (in each comment), so a change that
costs separation fails here. Avoidance scores lowest by construction: its episodes drive
straight at an obstacle for a second or two before swerving, which looks exactly like the
start of a collision.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

from agents.situation import (
    Level,
    Situation,
    SituationModel,
    TopicTieError,
    assess_frame,
    collision_lead_time,
    red_fraction,
    situation_scores,
    train_situation_model,
    warned_fraction,
)
from tests.situation import synthetic

T, A, C = Situation.TRANSPORTATION, Situation.AVOIDANCE, Situation.COLLISION
TRAIN_SEED, TEST_SEED = 1, 2


def labelled_documents(
    episodes: list[synthetic.Episode], every: int = 3
) -> list[tuple[list[str], Situation]]:
    docs = []
    for episode in episodes:
        for k, (_, documents) in enumerate(synthetic.documents(episode)):
            if k % every == 0:
                docs += [(list(d.tokens), episode.labels[i]) for i, d in documents.items()]
    return docs


@dataclass
class Evaluation:
    frame_scores: dict[Situation, dict[str, float]]
    object_scores: dict[Situation, dict[str, float]]
    leads: list[float | None]
    levels: dict[Situation, list[Level]]


def evaluate(model: SituationModel, episodes: list[synthetic.Episode]) -> Evaluation:
    frames: list[tuple[Situation, dict[Situation, float]]] = []
    objects: list[tuple[Situation, dict[Situation, float]]] = []
    leads: list[float | None] = []
    levels: dict[Situation, list[Level]] = defaultdict(list)
    for episode in episodes:
        stamped: list[tuple[float, Level]] = []
        for stamp, documents in synthetic.documents(episode):
            frame = assess_frame(model, documents, stamp=stamp, now=0.0)
            if frame.theta is not None:
                frames.append((episode.situation, frame.theta))
            objects += [(episode.labels[i], o.theta) for i, o in frame.objects.items()]
            stamped.append((stamp, frame.warning.level))
            levels[episode.situation].append(frame.warning.level)
        if episode.contact_stamp is not None:
            leads.append(collision_lead_time(stamped, episode.contact_stamp))
    return Evaluation(situation_scores(frames), situation_scores(objects), leads, levels)


@pytest.fixture(scope="module")
def trained() -> SituationModel:
    # DESIGN §6 asks for at least 20 episodes per situation from the simulator; 12 synthetic
    # ones each are plenty here and keep the test at a few seconds.
    return train_situation_model(
        labelled_documents(synthetic.episodes(TRAIN_SEED, per_situation=12)), seed=0, passes=5
    )


@pytest.fixture(scope="module")
def evaluation(trained: SituationModel) -> Evaluation:
    return evaluate(trained, synthetic.episodes(TEST_SEED, per_situation=10))


def test_topics_are_the_situations(trained: SituationModel) -> None:
    # Label initialisation keeps topic k on situation k; the tie checks it.
    assert trained.topics == {T: 0, A: 1, C: 2}
    mean = trained.card["mean_topic_theta"]
    assert mean["transportation"][0] > 0.9 and mean["collision"][2] > 0.9


def test_held_out_objects_are_recognised(evaluation: Evaluation) -> None:
    # Per object (its own label): CR 1.00 / 0.88 / 1.00, AP 0.97 / 0.84 / 0.96 now.
    scores = evaluation.object_scores
    assert scores[T]["CR"] >= 0.95 and scores[T]["AP"] >= 0.9
    assert scores[A]["CR"] >= 0.8 and scores[A]["AP"] >= 0.75
    assert scores[C]["CR"] >= 0.95 and scores[C]["AP"] >= 0.9


def test_held_out_frames_are_recognised(evaluation: Evaluation) -> None:
    # Per frame (E-weighted θ, the episode's label): CR 1.00 / 0.81 / 0.95 now.
    scores = evaluation.frame_scores
    assert scores[T]["CR"] >= 0.95
    assert scores[A]["CR"] >= 0.75
    assert scores[C]["CR"] >= 0.9


def test_collisions_are_warned_early_and_transport_stays_calm(evaluation: Evaluation) -> None:
    # DESIGN §9: red ≥ 1 s before contact in ≥ 90 % of collision episodes (all 10 now, the
    # shortest lead 4.0 s); ≤ 5 % red frames in transport (none now).
    assert warned_fraction(evaluation.leads) >= 0.9
    assert red_fraction(evaluation.levels[T]) <= 0.05


def test_names_do_not_decide(trained: SituationModel) -> None:
    # Every object renamed "unknown": the same θ, frame by frame.
    episode = synthetic.episodes(TEST_SEED + 1, per_situation=1)[2]
    renamed = synthetic.Episode(
        episode.situation,
        episode.frames,
        dict.fromkeys(episode.names, "unknown"),
        episode.contact_stamp,
        episode.labels,
    )
    for (_, named), (_, unnamed) in zip(
        synthetic.documents(episode), synthetic.documents(renamed), strict=True
    ):
        assert [trained.theta(d.tokens) for d in named.values()] == [
            trained.theta(d.tokens) for d in unnamed.values()
        ]


def test_shuffled_labels_cannot_be_tied() -> None:
    """The end-to-end scores come from the labels: shuffle them and training must refuse."""
    import numpy as np

    docs = labelled_documents(synthetic.episodes(TRAIN_SEED, per_situation=4))
    labels = [label for _, label in docs]
    np.random.default_rng(0).shuffle(labels)
    with pytest.raises(TopicTieError):
        train_situation_model(
            [(tokens, label) for (tokens, _), label in zip(docs, labels, strict=True)],
            seed=0,
            passes=5,
        )


def test_saved_model_scores_the_same(trained: SituationModel, tmp_path: Path) -> None:
    trained.save(tmp_path)
    loaded = SituationModel.load(tmp_path)
    episodes = synthetic.episodes(TEST_SEED, per_situation=2)
    assert evaluate(loaded, episodes).frame_scores == evaluate(trained, episodes).frame_scores
