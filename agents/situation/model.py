"""The LDA situation model: K = 3 topics tied to transportation, avoidance, collision (DESIGN §6).

Training uses gensim's LdaModel. Inference does not need gensim: the model keeps the topics'
variational parameters λ (K × V) and α, and runs the same per-document variational E-step as
gensim's `LdaModel.inference` (Hoffman's online VB), vectorised over a frame's documents and
started from a fixed γ instead of a random draw. So θ depends only on the bag of words:
deterministic, cacheable, and a few hundred µs for a frame of 20 objects.

Files (`save` / `load`): `situation_lda.npz` holds λ and α (plain float arrays, loaded with
allow_pickle=False; never a pickle) and `situation_model.json` is the model card: vocabulary,
topic of each situation, the sentence config the documents were built with, seed, training
parameters, data size, scores, and the SHA-256 of the arrays file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections import Counter, OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment
from scipy.special import psi

from agents.model_files import SITUATION_ARRAYS_FILE, SITUATION_CARD_FILE
from agents.situation.config import SituationConfig
from agents.situation.labels import SITUATIONS, Situation
from agents.situation.scores import situation_scores

FloatArray = npt.NDArray[np.float64]

NUM_TOPICS: Final = 3
ETA_FLOOR: Final = 0.001  # η of a word a situation never used, under eta_from_labels

CARD_FILE: Final = SITUATION_CARD_FILE
ARRAYS_FILE: Final = SITUATION_ARRAYS_FILE
CARD_SCHEMA: Final = "gestalt-team/situation-model"
CARD_VERSION: Final = 1
_MAKE_HINT: Final = "`team train situation` makes it"

# The E-step stops when γ changes by less than this on average, or after this many
# iterations. gensim's default is 1e-3; 1e-4 keeps θ within ~1e-4 of a fully converged E-step
# (tests compare with gensim at 1e-10), far finer than the 0.3 / 0.7 level thresholds, and
# 1e-6 would double the time.
_GAMMA_THRESHOLD: Final = 1e-4
_MAX_ITERATIONS: Final = 200
_CACHE_SIZE: Final = 4096


class SituationModelError(RuntimeError):
    """A model file is missing, unreadable or inconsistent; the message names the path."""

    def __init__(self, path: Path, problem: str):
        super().__init__(f"situation model {path}: {problem}; {_MAKE_HINT}")
        self.path = path


class TopicTieError(ValueError):
    """The labelled documents do not tie the K topics one-to-one to the situations."""


def tie_topics(
    mean_theta: Mapping[Situation, Sequence[float]],
    *,
    num_topics: int = NUM_TOPICS,
    min_margin: float = 0.1,
) -> dict[Situation, int]:
    """Tie topics to situations from the mean topic distribution of each situation's documents.

    The Hungarian assignment (scipy's linear_sum_assignment) maximises the total mean θ of the
    tied pairs. It always finds a bijection, so it is then checked: a situation's topic must
    be more probable than chance (1/K) for that situation's documents, and more probable by
    `min_margin` than for any other situation's. Otherwise the topics did not learn the
    situations (two situations share a topic, or a topic means something else) and the model
    would silently swap them; TopicTieError shows the matrix.
    """
    missing = [s for s in SITUATIONS if s not in mean_theta]
    if missing:
        raise TopicTieError(
            f"no labelled documents for {', '.join(missing)}; every situation needs some"
        )
    matrix = np.array([list(mean_theta[s]) for s in SITUATIONS], dtype=np.float64)
    if matrix.shape != (len(SITUATIONS), num_topics) or not np.isfinite(matrix).all():
        raise TopicTieError(
            f"mean θ must be {len(SITUATIONS)} finite rows of {num_topics}, got {matrix.tolist()}"
        )
    rows, cols = linear_sum_assignment(matrix, maximize=True)
    ties = {SITUATIONS[int(r)]: int(c) for r, c in zip(rows, cols, strict=True)}
    table = _format_matrix(matrix)
    for row, situation in enumerate(SITUATIONS):
        topic = ties[situation]
        others = np.delete(matrix[:, topic], row)
        if matrix[row, topic] <= 1.0 / num_topics or matrix[row, topic] - others.max() < min_margin:
            raise TopicTieError(
                f"topic {topic} does not stand for {situation}: mean θ of each situation's "
                f"documents over topics 0..{num_topics - 1} is\n{table}"
            )
    return ties


def _format_matrix(matrix: FloatArray) -> str:
    return "\n".join(
        f"  {s:>14}: " + " ".join(f"{v:.3f}" for v in row)
        for s, row in zip(SITUATIONS, matrix, strict=True)
    )


class SituationModel:
    """θ per situation for an object's document (a bag of tokens).

    Not thread-safe (the θ cache); the wide view calls it from its one loop.
    """

    def __init__(
        self,
        *,
        vocabulary: Sequence[str],
        topic_word: npt.ArrayLike,
        alpha: npt.ArrayLike,
        topics: Mapping[Situation, int],
        config: SituationConfig,
        card: Mapping[str, Any] | None = None,
    ):
        self.vocabulary: tuple[str, ...] = tuple(vocabulary)
        self._index = {token: i for i, token in enumerate(self.vocabulary)}
        if len(self._index) != len(self.vocabulary) or not self.vocabulary:
            raise ValueError("the vocabulary must be non-empty and without duplicates")
        lam = np.array(topic_word, dtype=np.float64)
        self.alpha: FloatArray = np.array(alpha, dtype=np.float64)
        if lam.shape != (NUM_TOPICS, len(self.vocabulary)):
            raise ValueError(f"topic_word must be {NUM_TOPICS} x {len(self.vocabulary)}")
        if self.alpha.shape != (NUM_TOPICS,):
            raise ValueError(f"alpha must have {NUM_TOPICS} entries")
        if not (np.isfinite(lam).all() and (lam > 0).all()):
            raise ValueError("topic_word (λ) must be finite and > 0")
        if not (np.isfinite(self.alpha).all() and (self.alpha > 0).all()):
            raise ValueError("alpha must be finite and > 0")
        if sorted(topics.get(s, -1) for s in SITUATIONS) != list(range(NUM_TOPICS)):
            raise ValueError(f"topics must tie {list(SITUATIONS)} one-to-one to 0..2: {topics}")
        self.topic_word: FloatArray = lam
        self.topics: dict[Situation, int] = {s: int(topics[s]) for s in SITUATIONS}
        self.config = config
        self.card: dict[str, Any] = dict(card or {})
        # E[log β] under q(β | λ): the E-step's only view of the topics (gensim's expElogbeta).
        self._exp_elog_beta: FloatArray = np.exp(psi(lam) - psi(lam.sum(axis=1, keepdims=True)))
        self._cache: OrderedDict[bytes, FloatArray] = OrderedDict()

    # --- inference -----------------------------------------------------------------

    def counts(self, tokens: Iterable[str]) -> FloatArray:
        """The bag of words over the model's vocabulary; unknown tokens are ignored."""
        row = np.zeros(len(self.vocabulary), dtype=np.float64)
        for token in tokens:
            index = self._index.get(token)
            if index is not None:
                row[index] += 1.0
        return row

    def topic_theta(self, documents: Sequence[Iterable[str]]) -> FloatArray:
        """θ over the K topics (rows sum to 1), one row per document, in topic order."""
        rows = np.array([self.counts(doc) for doc in documents], dtype=np.float64)
        rows = rows.reshape(len(documents), len(self.vocabulary))
        theta = np.empty((len(documents), NUM_TOPICS), dtype=np.float64)
        todo: list[int] = []
        for d, row in enumerate(rows):
            hit = self._cache.get(row.tobytes())
            if hit is None:
                todo.append(d)
            else:
                self._cache.move_to_end(row.tobytes())
                theta[d] = hit
        if todo:
            gamma = self._e_step(rows[todo])
            fresh = gamma / gamma.sum(axis=1, keepdims=True)
            for d, value in zip(todo, fresh, strict=True):
                theta[d] = value
                self._remember(rows[d].tobytes(), value)
        return theta

    def theta(self, tokens: Iterable[str]) -> dict[Situation, float]:
        """Probability of each situation for one document; sums to 1.

        A document with no known token gets the prior mean α / Σα (1/3 each for a symmetric α).
        """
        return self.theta_many([list(tokens)])[0]

    def theta_many(self, documents: Sequence[Iterable[str]]) -> list[dict[Situation, float]]:
        """theta() for a frame's documents at once (one vectorised E-step)."""
        topic_theta = self.topic_theta(documents)
        return [{s: float(row[self.topics[s]]) for s in SITUATIONS} for row in topic_theta]

    def _remember(self, key: bytes, value: FloatArray) -> None:
        self._cache[key] = value.copy()
        if len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)

    def _e_step(self, counts: FloatArray) -> FloatArray:
        """Variational γ per document: gensim's LdaModel.inference update, batched.

        γ starts at 1 (the mean of gensim's random Gamma(100, 1/100) start) for determinism.
        Converged documents stop updating, and every sum runs per document, so a document's γ
        is the same to the last bit whichever documents share the batch.
        """
        n_docs = counts.shape[0]
        eps = np.finfo(np.float64).eps
        beta = self._exp_elog_beta  # K × V
        gamma = np.ones((n_docs, NUM_TOPICS), dtype=np.float64)
        exp_elog_theta = np.exp(psi(gamma) - psi(gamma.sum(axis=1, keepdims=True)))
        active = np.flatnonzero(counts.sum(axis=1) > 0)
        gamma[counts.sum(axis=1) == 0] = self.alpha  # no evidence: the prior
        for _ in range(_MAX_ITERATIONS):
            if active.size == 0:
                break
            cts = counts[active]
            et = exp_elog_theta[active]
            # Broadcast sums, not matmul: BLAS picks kernels by matrix shape, so a document's
            # θ would change in its last bits with the number of documents in the batch.
            phinorm = (et[:, :, None] * beta[None, :, :]).sum(axis=1) + eps
            ratio = cts / phinorm
            new_gamma = self.alpha + et * (ratio[:, None, :] * beta[None, :, :]).sum(axis=2)
            change = np.abs(new_gamma - gamma[active]).mean(axis=1)
            gamma[active] = new_gamma
            exp_elog_theta[active] = np.exp(
                psi(new_gamma) - psi(new_gamma.sum(axis=1, keepdims=True))
            )
            active = active[change >= _GAMMA_THRESHOLD]
        return gamma

    # --- files -------------------------------------------------------------------

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write the arrays and the model card into `directory`; returns the card's path.

        Each file is written to a temporary name and renamed, so a crash leaves the old model
        or the new one, never half of one.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays_path = directory / ARRAYS_FILE
        with tempfile.NamedTemporaryFile(dir=directory, suffix=".npz", delete=False) as handle:
            np.savez(handle, topic_word=self.topic_word, alpha=self.alpha)
            tmp_arrays = Path(handle.name)
        digest = hashlib.sha256(tmp_arrays.read_bytes()).hexdigest()
        card = dict(self.card)
        card.update(
            {
                "schema": CARD_SCHEMA,
                "version": CARD_VERSION,
                "num_topics": NUM_TOPICS,
                "vocabulary": list(self.vocabulary),
                "topics": {s.value: self.topics[s] for s in SITUATIONS},
                "sentence_config": self.config.to_dict(),
                "arrays": {"file": ARRAYS_FILE, "sha256": digest},
            }
        )
        card_path = directory / CARD_FILE
        with tempfile.NamedTemporaryFile(
            "w", dir=directory, suffix=".json", delete=False, encoding="utf-8"
        ) as text:
            json.dump(card, text, indent=2, sort_keys=True)
            text.write("\n")
            tmp_card = Path(text.name)
        os.replace(tmp_arrays, arrays_path)
        os.replace(tmp_card, card_path)
        self.card = card
        return card_path

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> SituationModel:
        """Read a model written by save(); any problem raises SituationModelError."""
        directory = Path(directory)
        card_path = directory / CARD_FILE
        if not card_path.is_file():
            raise SituationModelError(card_path, "model card is missing")
        try:
            card = json.loads(card_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise SituationModelError(card_path, f"model card is unreadable ({error})") from None
        if not isinstance(card, dict):
            raise SituationModelError(card_path, "model card is not a JSON object")
        if card.get("schema") != CARD_SCHEMA or card.get("version") != CARD_VERSION:
            raise SituationModelError(
                card_path,
                f"model card has schema {card.get('schema')!r} version {card.get('version')!r}, "
                f"expected {CARD_SCHEMA!r} version {CARD_VERSION}",
            )
        try:
            vocabulary = card["vocabulary"]
            topics = {Situation(k): v for k, v in card["topics"].items()}
            config = SituationConfig.from_mapping(card["sentence_config"], source=str(card_path))
            expected_digest = card["arrays"]["sha256"]
            if not (isinstance(vocabulary, list) and all(isinstance(t, str) for t in vocabulary)):
                raise TypeError("vocabulary must be a list of strings")
            if not all(isinstance(v, int) for v in topics.values()):
                raise TypeError("topics must map situations to topic numbers")
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise SituationModelError(card_path, f"model card is incomplete ({error})") from None

        arrays_path = directory / ARRAYS_FILE
        if not arrays_path.is_file():
            raise SituationModelError(arrays_path, "topic arrays are missing")
        raw = arrays_path.read_bytes()
        if hashlib.sha256(raw).hexdigest() != expected_digest:
            raise SituationModelError(
                arrays_path, f"topic arrays do not match the SHA-256 in {card_path.name} (corrupt)"
            )
        try:
            with np.load(arrays_path, allow_pickle=False) as arrays:
                topic_word = np.array(arrays["topic_word"], dtype=np.float64)
                alpha = np.array(arrays["alpha"], dtype=np.float64)
            return cls(
                vocabulary=vocabulary,
                topic_word=topic_word,
                alpha=alpha,
                topics=topics,
                config=config,
                card=card,
            )
        except (OSError, KeyError, ValueError) as error:
            raise SituationModelError(arrays_path, f"topic arrays are unusable ({error})") from None


def train_situation_model(
    labelled_docs: Sequence[tuple[Sequence[str], Situation]],
    *,
    seed: int,
    config: SituationConfig | None = None,
    alpha: float = 0.5,
    eta: float = 0.1,
    passes: int = 10,
    iterations: int = 100,
    chunksize: int = 2000,
    learn_priors: bool = False,
    init_from_labels: bool = True,
    eta_from_labels: float = 0.0,
) -> SituationModel:
    """Fit gensim's LdaModel with K = 3 on labelled documents and tie topics to situations.

    `labelled_docs`: (tokens of one object's document in one frame, its label), built by a
    SituationTracker with `config` (recorded in the card; the wide view must build its
    documents the same way). The label says what the robot does relative to that object: the
    scenario's situation for the objects that take part in it, but in a collision episode
    only the obstacle that is hit is "collision"; the robot moves past the others, so label
    them avoidance (or leave them out). Labelled "collision", a box the robot never comes near
    teaches the model that far, off-path objects are collisions, and they turn the warning red.
    Adjacent frames give near-identical documents: every 2nd or 3rd frame is plenty.
    DESIGN §6: initial α = 0.5, η = 0.1; `learn_priors` lets gensim optimise both from there.

    `init_from_labels`: start each topic's word statistics from the word counts of one
    situation's documents instead of gensim's random start. EM then refines topics that begin
    as the situations, rather than finding some other three-way split of the words (say "near"
    vs "far") that the labels cannot tie. The tie is still checked afterwards.

    `eta_from_labels` > 0: η per topic, ETA_FLOOR + eta_from_labels · p(word | situation),
    p from the word counts of that situation's documents (a labelled-LDA prior; `eta` is then
    only recorded). Large, it holds each topic at its situation's words: measured on cached
    episodes, EM otherwise let slow approaches and set-offs drift between topics.
    """
    # gensim is imported here so that the wide view, which only loads a model, never pays for it.
    from gensim.models import LdaModel

    config = config or SituationConfig()
    if not labelled_docs:
        raise ValueError("train_situation_model needs labelled documents")
    for _, label in labelled_docs:
        if not isinstance(label, Situation):
            raise TypeError(f"labels must be Situation values, got {label!r}")
    per_situation = Counter(label for _, label in labelled_docs)
    missing = [s.value for s in SITUATIONS if per_situation[s] == 0]
    if missing:
        raise TopicTieError(f"no labelled documents for {', '.join(missing)}")
    if not (math.isfinite(alpha) and alpha > 0 and math.isfinite(eta) and eta > 0):
        raise ValueError(f"alpha and eta must be finite and > 0, got {alpha!r}, {eta!r}")

    vocabulary = sorted({token for tokens, _ in labelled_docs for token in tokens})
    if not vocabulary:
        raise ValueError("the labelled documents contain no tokens")
    index = {token: i for i, token in enumerate(vocabulary)}
    corpus = [sorted(Counter(index[t] for t in tokens).items()) for tokens, _ in labelled_docs]
    counts = np.zeros((NUM_TOPICS, len(vocabulary)), dtype=np.float64)
    for tokens, label in labelled_docs:
        row = SITUATIONS.index(label)
        for token in tokens:
            counts[row, index[token]] += 1.0
    word_given_situation = counts / counts.sum(axis=1, keepdims=True)
    prior: float | np.ndarray = float(eta)
    if eta_from_labels > 0:
        prior = ETA_FLOOR + eta_from_labels * word_given_situation

    lda = LdaModel(
        num_topics=NUM_TOPICS,
        id2word=dict(enumerate(vocabulary)),
        alpha=np.full(NUM_TOPICS, alpha, dtype=np.float64),
        eta=prior,
        chunksize=chunksize,
        iterations=iterations,
        random_state=seed,
        eval_every=None,
        dtype=np.float64,
    )
    lda.optimize_alpha = learn_priors
    lda.optimize_eta = learn_priors
    if init_from_labels:
        # Each topic starts as its situation's word distribution, scaled to a common total
        # so a situation with more documents does not start as the bigger topic.
        sstats = word_given_situation * (counts.sum() / NUM_TOPICS)
        lda.state.sstats[...] = sstats + lda.random_state.gamma(100.0, 1.0 / 100.0, sstats.shape)
        lda.sync_state()
    lda.update(corpus, passes=passes)

    raw = SituationModel(
        vocabulary=vocabulary,
        topic_word=lda.state.get_lambda(),
        alpha=np.asarray(lda.alpha, dtype=np.float64),
        topics={s: i for i, s in enumerate(SITUATIONS)},  # identity until tied below
        config=config,
    )
    topic_theta = raw.topic_theta([tokens for tokens, _ in labelled_docs])
    labels = [label for _, label in labelled_docs]
    mean_theta = {
        s: topic_theta[[i for i, label in enumerate(labels) if label is s]].mean(axis=0).tolist()
        for s in SITUATIONS
    }
    topics = tie_topics(mean_theta)

    model = SituationModel(
        vocabulary=vocabulary,
        topic_word=raw.topic_word,
        alpha=raw.alpha,
        topics=topics,
        config=config,
    )
    thetas = model.theta_many([tokens for tokens, _ in labelled_docs])
    model.card = {
        "seed": seed,
        "params": {
            "alpha_init": alpha,
            "eta_init": eta,
            "alpha": model.alpha.tolist(),
            "eta": np.asarray(lda.eta, dtype=np.float64).tolist() if learn_priors else float(eta),
            "eta_from_labels": (
                f"per topic {ETA_FLOOR} + {eta_from_labels:g} p(word | situation)"
                if eta_from_labels > 0
                else None
            ),
            "passes": passes,
            "iterations": iterations,
            "chunksize": chunksize,
            "learn_priors": learn_priors,
            "init_from_labels": init_from_labels,
        },
        "data": {
            "documents": len(labelled_docs),
            "tokens": int(sum(len(tokens) for tokens, _ in labelled_docs)),
            "documents_per_situation": {s.value: per_situation[s] for s in SITUATIONS},
        },
        "mean_topic_theta": {s.value: mean_theta[s] for s in SITUATIONS},
        "scores": {
            "train_documents": {
                s.value: v for s, v in situation_scores(zip(labels, thetas, strict=True)).items()
            }
        },
        "gensim_version": _gensim_version(),
    }
    return model


def _gensim_version() -> str:
    import gensim

    return str(gensim.__version__)
