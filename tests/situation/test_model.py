"""The LDA situation model: tying topics, inference, training, files (agents.situation.model)."""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.situation import (
    SITUATIONS,
    Situation,
    SituationConfig,
    SituationModel,
    SituationModelError,
    TopicTieError,
    tie_topics,
    train_situation_model,
)
from agents.situation.model import ARRAYS_FILE, CARD_FILE

T, A, C = Situation.TRANSPORTATION, Situation.AVOIDANCE, Situation.COLLISION


def hand_model(topics: dict[Situation, int] | None = None) -> SituationModel:
    """Topic k puts almost all its mass on word k: a document of word k is topic k."""
    return SituationModel(
        vocabulary=["w0", "w1", "w2"],
        topic_word=np.full((3, 3), 0.1) + np.eye(3) * 100.0,
        alpha=[0.5, 0.5, 0.5],
        topics=topics or {T: 0, A: 1, C: 2},
        config=SituationConfig(),
    )


def separable_docs(
    rng: np.random.Generator, per_situation: int = 40
) -> list[tuple[list[str], Situation]]:
    """Each situation has words of its own plus a shared one: trivially separable."""
    words = {T: ["has", "carry"], A: ["off", "away"], C: ["on", "close"]}
    docs = []
    for _ in range(per_situation):
        for situation, own in words.items():
            tokens = [str(rng.choice(own)) for _ in range(8)] + ["moving"] * 3
            docs.append((tokens, situation))
    return docs


# --- tying topics to situations -------------------------------------------------------


def test_tie_identity() -> None:
    mean = {T: [0.8, 0.1, 0.1], A: [0.1, 0.8, 0.1], C: [0.1, 0.1, 0.8]}
    assert tie_topics(mean) == {T: 0, A: 1, C: 2}


def test_tie_permuted_topics() -> None:
    # LDA numbers its topics arbitrarily: here transportation came out as topic 2.
    mean = {T: [0.1, 0.1, 0.8], A: [0.7, 0.2, 0.1], C: [0.15, 0.75, 0.1]}
    assert tie_topics(mean) == {T: 2, A: 0, C: 1}


def test_tie_refuses_a_narrow_lead() -> None:
    # The best assignment is T→0, A→2, C→1 (0.6 + 0.45 + 0.55). But topic 1 is 0.55 for
    # collision documents and 0.5 for avoidance ones: a lead of 0.05 < min_margin 0.1.
    mean = {T: [0.6, 0.3, 0.1], A: [0.05, 0.5, 0.45], C: [0.25, 0.55, 0.2]}
    with pytest.raises(TopicTieError, match="topic 1 does not stand for collision"):
        tie_topics(mean)
    mean[C] = [0.2, 0.7, 0.1]  # now a lead of 0.2
    assert tie_topics(mean) == {T: 0, A: 2, C: 1}


def test_tie_refuses_two_situations_on_one_topic() -> None:
    mean = {T: [0.8, 0.1, 0.1], A: [0.75, 0.15, 0.1], C: [0.1, 0.1, 0.8]}
    with pytest.raises(TopicTieError, match="does not stand for"):
        tie_topics(mean)


def test_tie_needs_every_situation() -> None:
    with pytest.raises(TopicTieError, match="collision"):
        tie_topics({T: [0.8, 0.1, 0.1], A: [0.1, 0.8, 0.1]})


def test_training_ties_arbitrary_topic_numbers_to_the_right_situations() -> None:
    """With gensim's random start the topics come out in any order; the tie must follow.

    A random start may also split the words some other way (that is why training starts from
    the labels by default); then the tie must refuse, never guess.
    """
    docs = separable_docs(np.random.default_rng(0))
    tied = permuted = 0
    for seed in range(10):
        try:
            model = train_situation_model(docs, seed=seed, init_from_labels=False, passes=10)
        except TopicTieError:
            continue
        tied += 1
        permuted += model.topics != {T: 0, A: 1, C: 2}
        for situation, own in {T: "has", A: "off", C: "close"}.items():
            theta = model.theta([own] * 8 + ["moving"] * 3)
            assert max(theta, key=theta.__getitem__) is situation, (seed, model.topics)
    assert tied >= 3, f"only {tied} of 10 random starts found the situations"
    assert permuted > 0, "no seed permuted the topics: the permuted case was not exercised"


def test_training_refuses_labels_that_do_not_separate() -> None:
    rng = np.random.default_rng(1)

    def doc(words: list[str]) -> list[str]:
        return [str(rng.choice(words)) for _ in range(8)] + ["moving"] * 3

    # Transportation and avoidance documents drawn from one distribution: no topic can
    # stand for one and not the other.
    docs = [(doc(["off", "away"]), label) for label in (T, A) for _ in range(40)]
    docs += [(doc(["on", "close"]), C) for _ in range(40)]
    with pytest.raises(TopicTieError):
        train_situation_model(docs, seed=0)


def test_training_needs_every_situation_and_real_labels() -> None:
    docs = separable_docs(np.random.default_rng(0))
    with pytest.raises(TopicTieError, match="collision"):
        train_situation_model([d for d in docs if d[1] is not C], seed=0)
    with pytest.raises(TypeError):
        train_situation_model([(["on"], "collision")], seed=0)  # type: ignore[list-item]
    with pytest.raises(ValueError):
        train_situation_model([], seed=0)


# --- inference ---------------------------------------------------------------------


def test_theta_is_a_distribution_over_situations_through_the_tie() -> None:
    model = hand_model({T: 2, A: 0, C: 1})
    theta = model.theta(["w1"] * 10)  # topic 1, tied to collision
    assert set(theta) == set(SITUATIONS)
    assert sum(theta.values()) == pytest.approx(1.0)
    assert theta[C] > 0.9


def test_theta_is_deterministic_and_the_cache_changes_nothing() -> None:
    model = hand_model()
    doc = ["w0", "w1", "w1", "w2", "w2", "w2"]
    first = model.theta(doc)
    assert model.theta(doc) == first  # from the cache
    model._cache.clear()
    assert model.theta(list(reversed(doc))) == first  # a bag: order does not matter
    assert model.theta_many([doc, ["w0"], doc])[2] == first


def test_empty_or_unknown_documents_get_the_prior() -> None:
    model = hand_model()
    for doc in ([], ["never_seen"]):
        assert model.theta(doc) == pytest.approx({T: 1 / 3, A: 1 / 3, C: 1 / 3})


@settings(max_examples=50, deadline=None)
@given(st.lists(st.sampled_from(["w0", "w1", "w2", "other"]), max_size=60))
def test_theta_sums_to_one(doc: list[str]) -> None:
    theta = hand_model().theta(doc)
    assert sum(theta.values()) == pytest.approx(1.0)
    assert all(0.0 <= v <= 1.0 for v in theta.values())


def test_inference_matches_gensim() -> None:
    """The numpy E-step is gensim's LdaModel.inference, minus the random start."""
    from gensim.models import LdaModel

    rng = np.random.default_rng(2)
    vocabulary = [f"w{i}" for i in range(6)]
    corpus = [sorted(Counter(int(i) for i in rng.integers(0, 6, 12)).items()) for _ in range(60)]
    lda = LdaModel(
        corpus,
        num_topics=3,
        id2word=dict(enumerate(vocabulary)),
        alpha=np.full(3, 0.5),
        eta=0.1,
        random_state=0,
        passes=3,
        dtype=np.float64,
        eval_every=None,
    )
    lda.gamma_threshold = 1e-10
    lda.iterations = 5000
    model = SituationModel(
        vocabulary=vocabulary,
        topic_word=lda.state.get_lambda(),
        alpha=lda.alpha,
        topics={T: 0, A: 1, C: 2},
        config=SituationConfig(),
    )
    for bow in corpus[:10]:
        gamma, _ = lda.inference([bow])
        expected = gamma[0] / gamma[0].sum()
        tokens = [vocabulary[i] for i, n in bow for _ in range(n)]
        assert model.topic_theta([tokens])[0] == pytest.approx(expected, abs=1e-3)


# --- training and files ------------------------------------------------------------


def test_training_is_deterministic_for_a_seed() -> None:
    docs = separable_docs(np.random.default_rng(3))
    one = train_situation_model(docs, seed=7, passes=3)
    two = train_situation_model(docs, seed=7, passes=3)
    assert np.array_equal(one.topic_word, two.topic_word)
    assert one.topics == two.topics
    assert one.card == two.card


def test_card_records_how_the_model_was_made() -> None:
    config = SituationConfig(document_max_sentences=10)
    docs = separable_docs(np.random.default_rng(3))
    model = train_situation_model(docs, seed=7, passes=3, config=config)
    card = model.card
    assert card["seed"] == 7
    assert card["params"]["alpha_init"] == 0.5 and card["params"]["eta_init"] == 0.1
    assert card["data"]["documents"] == len(docs)
    assert card["data"]["documents_per_situation"] == {s.value: 40 for s in SITUATIONS}
    train = card["scores"]["train_documents"]
    assert all(train[s.value]["CR"] == 1.0 for s in SITUATIONS)
    assert model.config == config


def test_learned_priors_start_from_design_values() -> None:
    docs = separable_docs(np.random.default_rng(3))
    model = train_situation_model(docs, seed=7, passes=3, learn_priors=True)
    assert model.card["params"]["learn_priors"] is True
    assert not np.allclose(model.alpha, 0.5)  # gensim moved α away from its start
    assert len(model.card["params"]["eta"]) == len(model.vocabulary)


def test_save_load_round_trip(tmp_path: Path) -> None:
    docs = separable_docs(np.random.default_rng(3))
    model = train_situation_model(
        docs, seed=7, passes=3, config=SituationConfig(document_window_s=0.8)
    )
    card_path = model.save(tmp_path / "situation")
    assert card_path == tmp_path / "situation" / CARD_FILE
    loaded = SituationModel.load(tmp_path / "situation")
    assert loaded.vocabulary == model.vocabulary
    assert loaded.topics == model.topics
    assert loaded.config == model.config
    assert np.array_equal(loaded.topic_word, model.topic_word)
    for tokens, _ in docs[:20]:
        assert loaded.theta(tokens) == model.theta(tokens)
    card = json.loads(card_path.read_text())
    assert card["seed"] == 7 and card["num_topics"] == 3
    assert sorted(p.name for p in (tmp_path / "situation").iterdir()) == [ARRAYS_FILE, CARD_FILE]


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    hand_model().save(tmp_path)
    return tmp_path


def expect_error(directory: Path, culprit: Path, match: str) -> None:
    with pytest.raises(SituationModelError, match=match) as info:
        SituationModel.load(directory)
    message = str(info.value)
    assert str(culprit) in message
    assert "`team train situation` makes it" in message
    assert info.value.path == culprit


def test_missing_model_names_the_path_and_the_fix(tmp_path: Path) -> None:
    expect_error(tmp_path / "nowhere", tmp_path / "nowhere" / CARD_FILE, "missing")


def test_corrupt_card(saved: Path) -> None:
    (saved / CARD_FILE).write_text("{ not json")
    expect_error(saved, saved / CARD_FILE, "unreadable")


def test_card_of_another_schema(saved: Path) -> None:
    card = json.loads((saved / CARD_FILE).read_text())
    card["version"] = 99
    (saved / CARD_FILE).write_text(json.dumps(card))
    expect_error(saved, saved / CARD_FILE, "version 99")


def test_incomplete_card(saved: Path) -> None:
    card = json.loads((saved / CARD_FILE).read_text())
    del card["topics"]
    (saved / CARD_FILE).write_text(json.dumps(card))
    expect_error(saved, saved / CARD_FILE, "incomplete")


def test_missing_arrays(saved: Path) -> None:
    (saved / ARRAYS_FILE).unlink()
    expect_error(saved, saved / ARRAYS_FILE, "missing")


def test_damaged_arrays(saved: Path) -> None:
    raw = bytearray((saved / ARRAYS_FILE).read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (saved / ARRAYS_FILE).write_bytes(bytes(raw))
    expect_error(saved, saved / ARRAYS_FILE, "corrupt")


def rewrite_arrays(directory: Path, **arrays: np.ndarray) -> None:
    """Replace the arrays and fix the card's digest, as a confused tool might."""
    with (directory / ARRAYS_FILE).open("wb") as handle:
        np.savez(handle, **arrays)  # type: ignore[arg-type]
    card = json.loads((directory / CARD_FILE).read_text())
    card["arrays"]["sha256"] = hashlib.sha256((directory / ARRAYS_FILE).read_bytes()).hexdigest()
    (directory / CARD_FILE).write_text(json.dumps(card))


def test_arrays_of_the_wrong_shape(saved: Path) -> None:
    rewrite_arrays(saved, topic_word=np.ones((3, 5)), alpha=np.ones(3))
    expect_error(saved, saved / ARRAYS_FILE, "unusable")


def test_arrays_never_unpickle(saved: Path) -> None:
    rewrite_arrays(saved, topic_word=np.array([{"evil": 1}], dtype=object), alpha=np.ones(3))
    expect_error(saved, saved / ARRAYS_FILE, "unusable")


def test_eta_from_labels_holds_each_topic_at_its_situations_words() -> None:
    docs = separable_docs(np.random.default_rng(5))
    # documents whose words two situations share: EM would move them between topics
    docs += [(["moving", "on", "has"] * 3, T), (["moving", "off", "on"] * 3, A)] * 10
    held = train_situation_model(docs, seed=0, eta_from_labels=1e6, passes=3)
    free = train_situation_model(docs, seed=0, passes=3)
    for model in (held, free):
        assert set(model.topics) == {T, A, C}
    index = {w: i for i, w in enumerate(held.vocabulary)}

    def frequencies(situation: Situation) -> np.ndarray:
        counts = np.zeros(len(index))
        for tokens, label in docs:
            if label is situation:
                for t in tokens:
                    counts[index[t]] += 1
        return counts / counts.sum()

    def topic_of(model: SituationModel, situation: Situation) -> np.ndarray:
        row = model.topic_word[model.topics[situation]]
        return row / row.sum()

    for situation in (T, A, C):
        want = frequencies(situation)
        assert np.abs(topic_of(held, situation) - want).max() < 1e-3
    drift = max(np.abs(topic_of(free, s) - frequencies(s)).max() for s in (T, A, C))
    assert drift > 1e-2, "without the prior the topics move off the labels' words"
    assert "p(word | situation)" in held.card["params"]["eta_from_labels"]
