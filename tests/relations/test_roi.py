"""The Otsu ROI threshold of DESIGN §5 on hand-worked cases and against a brute-force oracle."""

from __future__ import annotations

import math
import statistics

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.relations import select_roi


def test_no_objects_gives_an_empty_roi() -> None:
    roi, threshold = select_roi({})
    assert roi == frozenset()
    assert threshold == 0.5


def test_one_object_is_in_the_roi_when_e_is_at_least_half() -> None:
    assert select_roi({"valve": 0.7}) == (frozenset({"valve"}), 0.5)
    assert select_roi({"valve": 0.5}) == (frozenset({"valve"}), 0.5)
    assert select_roi({"valve": 0.3}) == (frozenset(), 0.5)


def test_two_objects_split_at_the_midpoint() -> None:
    # One split only: β = {0.2}, α = {0.9}; T = (0.2 + 0.9)/2 = 0.55.
    roi, threshold = select_roi({"debris": 0.2, "pipe": 0.9})
    assert roi == frozenset({"pipe"})
    assert threshold == pytest.approx(0.55)


def test_values_all_alike_fall_back_to_one_half() -> None:
    # Spread 0.53 − 0.5 = 0.03 ≤ 0.05: no split; both have E ≥ 0.5.
    assert select_roi({"a": 0.5, "b": 0.53, "c": 0.52}) == (frozenset({"a", "b", "c"}), 0.5)
    # Spread 0.04, all below 0.5: nothing is interesting.
    assert select_roi({"a": 0.45, "b": 0.49}) == (frozenset(), 0.5)
    # Spread exactly 0.05 (0.55 − 0.5 rounds to 0.050000000000000044) still counts as alike.
    assert select_roi({"a": 0.5, "b": 0.55}) == (frozenset({"a", "b"}), 0.5)
    # Alike straddling 0.5: 0.48 out, 0.51 in.
    assert select_roi({"a": 0.48, "b": 0.51}) == (frozenset({"b"}), 0.5)
    # Identical values.
    assert select_roi({i: 0.9 for i in range(5)}) == (frozenset(range(5)), 0.5)


def test_just_beyond_alike_is_split() -> None:
    # Spread 0.06 > 0.05: Otsu splits even though both values are ≥ 0.5.
    roi, threshold = select_roi({"a": 0.5, "b": 0.56})
    assert roi == frozenset({"b"})
    assert threshold == pytest.approx(0.53)


def test_two_clusters() -> None:
    # E = 0.1 0.15 0.2 | 0.8 0.85 0.9. Split between 0.2 and 0.8: Ē = 0.5, Ē_β = 0.15,
    # Ē_α = 0.85, σ_B² = (3·0.35² + 3·0.35²)/6 = 0.1225; σ_β² = σ_α² = (0.05² + 0 + 0.05²)/3
    # = 0.001667, σ_W² = 0.001667; ratio 73.5. Any other split mixes the clusters (e.g. after
    # 0.15: σ_B² = (2·0.375² + 4·0.1875²)/6 = 0.0703, far smaller). T = 0.5.
    values = {"a": 0.1, "b": 0.15, "c": 0.2, "d": 0.8, "e": 0.85, "f": 0.9}
    roi, threshold = select_roi(values)
    assert roi == frozenset({"d", "e", "f"})
    assert threshold == pytest.approx(0.5)


def test_otsu_can_leave_objects_above_one_half_out() -> None:
    # E = 0.6 0.65 0.7 0.95 (Ē = 0.725). The three splits:
    #   after 0.6:  σ_B² = (0.125² + 3·0.0417²)/4 = 0.00521, σ_W² = 3·0.01722/4 = 0.01292 → 0.40
    #   after 0.65: σ_B² = (2·0.1² + 2·0.1²)/4 = 0.01, σ_W² = (2·0.025² + 2·0.125²)/4 = 0.008125
    #               → 1.23
    #   after 0.7:  σ_B² = (3·0.075² + 0.225²)/4 = 0.016875, σ_W² = 3·0.001667/4 = 0.00125
    #               → 13.5, the winner: T = (0.7 + 0.95)/2 = 0.825.
    roi, threshold = select_roi({"a": 0.6, "b": 0.65, "c": 0.7, "d": 0.95})
    assert roi == frozenset({"d"})
    assert threshold == pytest.approx(0.825)


def test_one_outlier_among_many() -> None:
    # Four low values and one high one: the split isolates the outlier,
    # T = (0.15 + 0.95)/2 = 0.55.
    roi, threshold = select_roi({"a": 0.05, "b": 0.1, "c": 0.12, "d": 0.15, "e": 0.95})
    assert roi == frozenset({"e"})
    assert threshold == pytest.approx(0.55)


def test_tie_goes_to_the_lower_split() -> None:
    # E = 0, 0.5, 1 (Ē = 0.5). After 0: σ_B² = (1·0.5² + 2·0.25²)/3 = 0.125,
    # σ_W² = (0 + 2·0.0625)/3 = 0.0417, ratio 3. After 0.5: the mirror image, ratio 3, σ_B² 0.125.
    # A full tie (σ_B² too; σ_T² = σ_B² + σ_W² makes the ratio grow with σ_B², so equal ratios
    # mean equal σ_B²): the lower split wins, the larger ROI. T = 0.25.
    roi, threshold = select_roi({"a": 0.0, "b": 0.5, "c": 1.0})
    assert roi == frozenset({"b", "c"})
    assert threshold == pytest.approx(0.25)


def test_duplicates_stay_together() -> None:
    # Two distinct values, one split; each side has zero variance, so σ_W² is floored and the
    # ratio is huge but finite. All copies of 0.8 are in, all copies of 0.2 out.
    roi, threshold = select_roi({"a": 0.2, "b": 0.8, "c": 0.2, "d": 0.8, "e": 0.8})
    assert roi == frozenset({"b", "d", "e"})
    assert threshold == pytest.approx(0.5)


def test_rejects_non_finite_values() -> None:
    with pytest.raises(ValueError):
        select_roi({"a": 0.2, "b": math.nan})


def _brute_force(values: dict[int, float]) -> tuple[frozenset[int], float]:
    """DESIGN §5 written out naively with the statistics module."""
    keys = list(values)
    n = len(keys)
    if n == 0:
        return frozenset(), 0.5
    if n == 1 or max(values.values()) - min(values.values()) <= 0.05 + 1e-9:
        return frozenset(k for k in keys if values[k] >= 0.5), 0.5
    distinct = sorted(set(values.values()))
    mean = statistics.fmean(values.values())
    best: tuple[float, float, int] | None = None
    for j in range(len(distinct) - 1):
        beta = [v for v in values.values() if v <= distinct[j]]
        alpha = [v for v in values.values() if v > distinct[j]]
        sigma_w = max(
            (len(alpha) * statistics.pvariance(alpha) + len(beta) * statistics.pvariance(beta)) / n,
            1e-12,
        )
        sigma_b = (
            len(alpha) * (mean - statistics.fmean(alpha)) ** 2
            + len(beta) * (mean - statistics.fmean(beta)) ** 2
        ) / n
        ratio = sigma_b / sigma_w
        if best is None or ratio > best[0] * (1 + 1e-9):
            best = (ratio, sigma_b, j)
        elif ratio >= best[0] * (1 - 1e-9) and sigma_b > best[1] * (1 + 1e-9):
            best = (max(ratio, best[0]), sigma_b, j)
    assert best is not None
    j = best[2]
    members = frozenset(k for k in keys if values[k] >= distinct[j + 1])
    return members, (distinct[j] + distinct[j + 1]) / 2


# Values on a 0.01 grid make duplicates and exact ties common.
grid_values = st.dictionaries(
    st.integers(0, 1000), st.integers(0, 100).map(lambda i: i / 100), max_size=30
)
real_values = st.dictionaries(st.integers(0, 1000), st.floats(0.0, 1.0), max_size=50)


@given(st.one_of(grid_values, real_values))
def test_matches_brute_force(values: dict[int, float]) -> None:
    roi, threshold = select_roi(values)
    expected_roi, expected_threshold = _brute_force(values)
    assert roi == expected_roi
    assert threshold == pytest.approx(expected_threshold, abs=1e-12)


@given(real_values)
def test_split_separates_the_values(values: dict[int, float]) -> None:
    roi, threshold = select_roi(values)
    assert roi <= set(values)
    spread = max(values.values()) - min(values.values()) if values else 0.0
    if len(values) >= 2 and spread > 0.05 + 1e-9:
        # A real split: neither side empty, the members are the top values, T between the
        # sides (≥/≤ only because the midpoint of two adjacent floats rounds onto one).
        rest = set(values) - roi
        assert roi and rest
        assert min(values[k] for k in roi) > max(values[k] for k in rest)
        assert all(values[k] >= threshold for k in roi)
        assert all(values[k] <= threshold for k in rest)
    else:
        assert threshold == 0.5
        assert roi == {k for k, v in values.items() if v >= 0.5}
