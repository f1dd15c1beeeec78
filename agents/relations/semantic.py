"""Semantic similarity of object names over WordNet 3.0 nouns, and E_s (DESIGN §5).

Similarities are cached per pair of names: the classifier's vocabulary is small, and the wide
view asks for the same pairs every frame.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from typing import Final

from agents.relations.wordnet import WordNet, load_wordnet

#: The name the classifier gives objects it does not know; they have no semantic relation.
UNKNOWN: Final = "unknown"
#: DESIGN §5: D_wn = deepest noun + 1, R_s = ln(2 D_wn) / 2.
D_WN: Final = 20
R_S: Final = math.log(2 * D_WN) / 2.0
#: Path lengths of (sorted, normalised) name pairs known without loading WordNet:
#: `path_table.warm_path_lengths` fills it from its table on disk before a loop starts.
KNOWN_PATH_LENGTHS: dict[tuple[str, str], int | None] = {}


def normalise_name(name: str) -> str:
    """WordNet spelling of an object name: lower case, words joined by underscores."""
    return "_".join(name.strip().lower().split())


def similarity_from_path_length(length: int | None) -> float:
    """sim from len (DESIGN §5): 1 at 0, falling to 0 at 2 D_wn; 0 without a path."""
    if length is None or length >= 2 * D_WN:
        return 0.0
    if length < 0:
        raise ValueError(f"a path length cannot be negative, got {length}")
    if length == 0:
        return 1.0
    # DESIGN §5, semantic similarity.
    return 1.0 - math.exp(-((math.log(length / (2 * D_WN)) / R_S) ** 2))


def wordnet_path_length(word_a: str, word_b: str, *, wordnet: WordNet | None = None) -> int | None:
    """Fewest edges between any noun sense of word_a and any of word_b; None if unconnected.

    The edges are WordNet's is-a links (hypernyms, instance hypernyms), as nltk's
    shortest_path_distance counts them, without a simulated root (nouns share entity.n.01).
    """
    a, b = sorted((normalise_name(word_a), normalise_name(word_b)))
    if wordnet is None and (a, b) in KNOWN_PATH_LENGTHS:
        return KNOWN_PATH_LENGTHS[(a, b)]
    return _path_length(a, b, wordnet if wordnet is not None else load_wordnet())


def semantic_similarity(word_a: str, word_b: str, *, wordnet: WordNet | None = None) -> float:
    """sim(a, b) in [0, 1] over WordNet 3.0 noun senses; 0 when either is `unknown`.

    A name WordNet does not know has no sense, so no path, so 0; `names_missing_from_wordnet`
    lets configuration catch such names at start-up.
    """
    a, b = sorted((normalise_name(word_a), normalise_name(word_b)))
    if UNKNOWN in (a, b) or not a or not b:
        return 0.0
    if wordnet is None and (a, b) in KNOWN_PATH_LENGTHS:
        return similarity_from_path_length(KNOWN_PATH_LENGTHS[(a, b)])
    return _similarity(a, b, wordnet if wordnet is not None else load_wordnet())


def expected_semantic_relation(
    candidates: Sequence[tuple[str, float]],
    tool_names: Iterable[str],
    *,
    wordnet: WordNet | None = None,
) -> float:
    """E_s = Σ_k p_k max_w sim(n_k, n_w) / Σ_k p_k over the classifier's top-k (DESIGN §5).

    The best tool is chosen per candidate: an object that is either of two handled things is
    fully related, whichever it is. No candidates, no tools or Σ p_k = 0 → 0.
    """
    tools = tuple(tool_names)
    weighted = 0.0
    total = 0.0
    for name, probability in candidates:
        p = float(probability)
        if not (math.isfinite(p) and p >= 0.0):
            raise ValueError(f"candidate {name!r} has probability {probability!r}")
        total += p
        if p > 0.0 and tools:
            weighted += p * max(semantic_similarity(name, tool, wordnet=wordnet) for tool in tools)
    return weighted / total if total > 0.0 else 0.0


def names_missing_from_wordnet(
    names: Iterable[str], *, wordnet: WordNet | None = None
) -> list[str]:
    """The names (other than `unknown`) that have no WordNet noun sense."""
    wordnet = wordnet if wordnet is not None else load_wordnet()
    return [
        name
        for name in names
        if normalise_name(name) != UNKNOWN and not wordnet.noun_synsets(normalise_name(name))
    ]


@functools.lru_cache(maxsize=65536)
def _similarity(a: str, b: str, wordnet: WordNet) -> float:
    return similarity_from_path_length(_path_length(a, b, wordnet))


@functools.lru_cache(maxsize=65536)
def _path_length(a: str, b: str, wordnet: WordNet) -> int | None:
    senses_a = wordnet.noun_synsets(a) if a else []
    senses_b = wordnet.noun_synsets(b) if b else []
    lengths = [
        length
        for sense_a in senses_a
        for sense_b in senses_b
        if (length := sense_a.shortest_path_distance(sense_b, simulate_root=False)) is not None
    ]
    return min(lengths) if lengths else None
