"""Factor ablation: E from a subset of the four gestalt factors, dropped ones weightless."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.relations import (
    ALL_FACTORS,
    FACTORS,
    Factor,
    check_factors,
    factor_weights,
    geometric_relation,
    relation_value,
    relation_value_with_factors,
    relations_for_objects,
)

SUBSETS: list[frozenset[Factor]] = [
    frozenset(combo) for r in range(1, 5) for combo in itertools.combinations(FACTORS, r)
]


def test_factor_names() -> None:
    assert FACTORS == ("common_fate", "proximity", "continuity", "similarity")
    assert len(SUBSETS) == 15


def test_all_factors_are_design_exactly() -> None:
    weights = factor_weights(ALL_FACTORS, lambda_g=0.7, lam=0.75)
    assert (weights.w_proximity, weights.w_continuity) == (0.7, 1.0 - 0.7)
    assert (weights.w_geometric, weights.w_semantic) == (0.75, 1.0 - 0.75)
    assert weights.use_common_fate and weights.use_distance
    # D = 1, Φ = 1, E_s = 0.4: E_g = exp(−1) = 0.3679, E = 0.75·0.3679 + 0.25·0.4 = 0.3759
    e_g, e = relation_value_with_factors(False, 1.0, 1.0, 0.4)
    assert e_g == geometric_relation(False, 1.0, 1.0)
    assert e == relation_value(e_g, 0.4)
    assert e == pytest.approx(0.75 * math.exp(-1.0) + 0.1)


def test_proximity_alone() -> None:
    # Continuity's weight goes to proximity (1), similarity's to geometry (1): E = exp(−D).
    # D = 2, Φ = 4 ignored, E_s = 1 ignored → exp(−2) = 0.1353.
    e_g, e = relation_value_with_factors(False, 2.0, 4.0, 1.0, kept={"proximity"})
    assert e_g == pytest.approx(math.exp(-2.0))
    assert e == pytest.approx(math.exp(-2.0))


def test_continuity_and_similarity() -> None:
    # E_g = exp(−Φ) = exp(−0.5) = 0.6065; E = 0.75·0.6065 + 0.25·0.8 = 0.6549.
    e_g, e = relation_value_with_factors(False, 3.0, 0.5, 0.8, kept={"continuity", "similarity"})
    assert e_g == pytest.approx(math.exp(-0.5))
    assert e == pytest.approx(0.75 * math.exp(-0.5) + 0.25 * 0.8)


def test_similarity_alone_is_e_s() -> None:
    # No geometric factor: E_g has no weight (reported as 0), E = E_s even when carried.
    assert relation_value_with_factors(True, 0.0, 0.0, 0.3, kept={"similarity"}) == (0.0, 0.3)


def test_common_fate_alone_is_carried_or_not() -> None:
    # E_g = 1 if carried, else 0 (no distance factor to grade the others); E = E_g.
    assert relation_value_with_factors(True, 3.0, 4.0, 0.9, kept={"common_fate"}) == (1.0, 1.0)
    assert relation_value_with_factors(False, 0.0, 0.0, 0.9, kept={"common_fate"}) == (0.0, 0.0)
    # With similarity: carried → 0.75 + 0.25·0.9 = 0.975; not → 0.25·0.9 = 0.225.
    kept: set[Factor] = {"common_fate", "similarity"}
    assert relation_value_with_factors(True, 3.0, 4.0, 0.9, kept=kept)[1] == pytest.approx(0.975)
    assert relation_value_with_factors(False, 3.0, 4.0, 0.9, kept=kept)[1] == pytest.approx(0.225)


def test_dropping_common_fate_removes_the_override() -> None:
    # A carried object 1.75 m away on the path: D = 1, Φ = 0. Without CF it is graded by
    # distance like any other: E_g = exp(−0.7) = 0.4966 instead of 1.
    kept: set[Factor] = {"proximity", "continuity", "similarity"}
    e_g, _ = relation_value_with_factors(True, 1.0, 0.0, 0.0, kept=kept)
    assert e_g == pytest.approx(math.exp(-0.7))


def test_bad_factor_sets_are_rejected() -> None:
    with pytest.raises(ValueError, match="at least one"):
        check_factors(set())
    with pytest.raises(ValueError, match="unknown gestalt factors"):
        check_factors({"proximity", "closure"})
    assert check_factors(["similarity", "proximity"]) == {"proximity", "similarity"}


@given(
    st.sampled_from(SUBSETS),
    st.lists(
        st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.booleans(), st.floats(0.0, 1.0)),
        min_size=1,
        max_size=20,
    ),
)
def test_table_ablation_equals_scalar(
    kept: frozenset[Factor], rows: list[tuple[float, float, bool, float]]
) -> None:
    xy = np.array([(x, y) for x, y, _, _ in rows])
    cf = np.array([carried for _, _, carried, _ in rows])
    e_s = np.array([s for _, _, _, s in rows])
    table = relations_for_objects((0.0, 0.0), (0.4, 0.1), xy, np.zeros_like(xy), cf, e_s, kept=kept)
    for i in range(len(rows)):
        e_g, e = relation_value_with_factors(
            bool(cf[i]), float(table.D[i]), float(table.phi[i]), float(e_s[i]), kept=kept
        )
        assert table.e_g[i] == pytest.approx(e_g, rel=1e-12, abs=1e-15)
        assert table.e[i] == pytest.approx(e, rel=1e-12, abs=1e-15)
        assert 0.0 <= e <= 1.0
