"""WordNet similarity and the expected semantic relation E_s (DESIGN §5)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.relations import (
    expected_semantic_relation,
    names_missing_from_wordnet,
    semantic_similarity,
    similarity_from_path_length,
    wordnet_path_length,
)
from agents.relations.semantic import R_S
from agents.relations.wordnet import WordNet

# --- the formula, without WordNet -------------------------------------------------------------


def test_constants() -> None:
    # R_s = ln(2 D_wn) / 2 = ln 40 / 2 = 3.6889 / 2 = 1.8444
    assert abs(R_S - 1.8444) < 5e-5


@pytest.mark.parametrize(
    ("length", "expected"),
    [
        (None, 0.0),  # no path
        (0, 1.0),  # the same sense
        # ln(1/40) = −3.6889 = −2 R_s exactly → 1 − exp(−4) = 0.98168
        (1, 1.0 - math.exp(-4.0)),
        # ln(5/40) = −2.0794; / 1.8444 = −1.1274; ² = 1.2711; 1 − exp(−1.2711) = 0.7195
        (5, 0.7195),
        # ln(16/40) = −0.9163; / 1.8444 = −0.4968; ² = 0.2468; 1 − exp(−0.2468) = 0.2187
        (16, 0.2187),
        (40, 0.0),  # len ≥ 2 D_wn
        (41, 0.0),
    ],
)
def test_similarity_from_path_length(length: int | None, expected: float) -> None:
    assert similarity_from_path_length(length) == pytest.approx(expected, abs=5e-5)


@given(st.integers(0, 39), st.integers(0, 39))
def test_similarity_falls_with_path_length(a: int, b: int) -> None:
    short, long = sorted((a, b))
    assert 1.0 >= similarity_from_path_length(short) >= similarity_from_path_length(long) > 0.0


# --- over WordNet 3.0 -------------------------------------------------------------------------


def test_hand_tool_and_valve(wordnet: WordNet) -> None:
    # hand_tool.n.01 → tool.n.01 → implement.n.01 → instrumentality.n.03 ← device.n.01 ←
    # valve.n.02 (the valve of a brass instrument, a device): 5 edges; the flow-control valve
    # (valve.n.03) is 7 away. sim(5) = 0.7195 ≈ 0.72 (DESIGN's worked example).
    assert wordnet_path_length("hand_tool", "valve", wordnet=wordnet) == 5
    assert semantic_similarity("hand_tool", "valve", wordnet=wordnet) == pytest.approx(
        0.72, abs=0.005
    )


def test_a_word_with_itself_is_one(wordnet: WordNet) -> None:
    for word in ("valve", "pipe", "hand_tool", "spray_can"):
        assert wordnet_path_length(word, word, wordnet=wordnet) == 0
        assert semantic_similarity(word, word, wordnet=wordnet) == 1.0


def test_unrelated_words_are_far_apart(wordnet: WordNet) -> None:
    # hand_tool ↔ tuesday: 16 edges (an artefact and a time unit meet near entity.n.01);
    # sim(16) = 0.2187, well below a tool's 0.98 (wrench: 1 edge, hand_tool is its parent).
    assert wordnet_path_length("hand_tool", "tuesday", wordnet=wordnet) == 16
    unrelated = semantic_similarity("hand_tool", "tuesday", wordnet=wordnet)
    assert unrelated == pytest.approx(0.2187, abs=5e-4)
    related = semantic_similarity("hand_tool", "wrench", wordnet=wordnet)
    assert related == pytest.approx(1.0 - math.exp(-4.0))
    assert unrelated < semantic_similarity("hand_tool", "valve", wordnet=wordnet) < related


def test_similarity_is_symmetric_and_spelling_tolerant(wordnet: WordNet) -> None:
    a = semantic_similarity("valve", "pipe", wordnet=wordnet)
    assert semantic_similarity("pipe", "valve", wordnet=wordnet) == a
    assert semantic_similarity("Hand Tool", "VALVE", wordnet=wordnet) == semantic_similarity(
        "hand_tool", "valve", wordnet=wordnet
    )


def test_unknown_and_unheard_of_words_are_zero(wordnet: WordNet) -> None:
    # "unknown" is a WordNet noun (9 edges from hand_tool), but as the classifier's open-set
    # label it carries no meaning.
    assert semantic_similarity("unknown", "hand_tool", wordnet=wordnet) == 0.0
    assert semantic_similarity("valve", "Unknown", wordnet=wordnet) == 0.0
    assert semantic_similarity("unknown", "unknown", wordnet=wordnet) == 0.0
    # A name WordNet lacks has no sense and so no path.
    assert wordnet_path_length("xyzzy", "valve", wordnet=wordnet) is None
    assert semantic_similarity("xyzzy", "valve", wordnet=wordnet) == 0.0
    assert semantic_similarity("", "valve", wordnet=wordnet) == 0.0
    assert names_missing_from_wordnet(
        ["valve", "xyzzy", "unknown", "spray can"], wordnet=wordnet
    ) == ["xyzzy"]


# --- E_s --------------------------------------------------------------------------------------


def test_expected_semantic_relation_weights_the_candidates(wordnet: WordNet) -> None:
    # top-3: valve 0.6, wrench 0.3, unknown 0.1; tool hand_tool.
    # E_s = (0.6·0.7195 + 0.3·0.9817 + 0.1·0) / 1.0 = 0.4317 + 0.2945 = 0.7262
    candidates = [("valve", 0.6), ("wrench", 0.3), ("unknown", 0.1)]
    assert expected_semantic_relation(candidates, ["hand_tool"], wordnet=wordnet) == pytest.approx(
        0.7262, abs=5e-4
    )


def test_expected_semantic_relation_normalises_by_the_probability_mass(wordnet: WordNet) -> None:
    # Σ p = 0.4: (0.3·0.7195 + 0.1·0) / 0.4 = 0.5396
    candidates = [("valve", 0.3), ("unknown", 0.1)]
    assert expected_semantic_relation(candidates, ["hand_tool"], wordnet=wordnet) == pytest.approx(
        0.5396, abs=5e-4
    )


def test_expected_semantic_relation_takes_the_best_tool_per_candidate(wordnet: WordNet) -> None:
    # Tools hand_tool and valve: the valve candidate matches the tool valve (1), the wrench
    # matches hand_tool (0.9817): E_s = 0.5·1 + 0.5·0.9817 = 0.9908.
    candidates = [("valve", 0.5), ("wrench", 0.5)]
    tools = ["hand_tool", "valve"]
    expected = 0.5 + 0.5 * (1.0 - math.exp(-4.0))
    assert expected_semantic_relation(candidates, tools, wordnet=wordnet) == pytest.approx(expected)


def test_expected_semantic_relation_of_nothing_is_zero(wordnet: WordNet) -> None:
    assert expected_semantic_relation([("unknown", 1.0)], ["hand_tool"], wordnet=wordnet) == 0.0
    assert expected_semantic_relation([], ["hand_tool"], wordnet=wordnet) == 0.0
    assert expected_semantic_relation([("valve", 1.0)], [], wordnet=wordnet) == 0.0
    assert expected_semantic_relation([("valve", 0.0)], ["hand_tool"], wordnet=wordnet) == 0.0
    with pytest.raises(ValueError):
        expected_semantic_relation([("valve", -0.1)], ["hand_tool"], wordnet=wordnet)


@given(
    st.lists(
        st.tuples(
            st.sampled_from(["valve", "pipe", "debris", "pencil", "unknown", "xyzzy"]),
            st.floats(0.0, 1.0),
        ),
        max_size=3,
    )
)
def test_expected_semantic_relation_in_range(
    wordnet: WordNet, candidates: list[tuple[str, float]]
) -> None:
    e_s = expected_semantic_relation(candidates, ["hand_tool", "pipe"], wordnet=wordnet)
    assert 0.0 <= e_s <= 1.0
