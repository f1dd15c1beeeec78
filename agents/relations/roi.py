"""The ROI threshold of DESIGN §5: Otsu's discriminant analysis over the objects' E values.

A pure function of the values: the caller supplies E per object key and gets the members
back; nothing here knows about messages or tracks.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Final, Generic, NamedTuple, TypeVar

import numpy as np

K = TypeVar("K", bound=Hashable)

#: Threshold reported when Otsu has nothing to split (no objects, one, or all alike): the
#: midpoint of E's range [0, 1], which is also the fixed rule DESIGN gives for those cases.
DEGENERATE_THRESHOLD: Final = 0.5
#: E values within this of each other are "all alike" (DESIGN §5).
ALIKE_SPREAD: Final = 0.05
#: Floor of σ_W², so that a split into two constant groups has a finite (huge) ratio.
SIGMA_W_FLOOR: Final = 1e-12
# Floating tolerance: 0.55 − 0.5 is 0.05000000000000004, and ratios that differ only by
# rounding are a tie, not a winner.
_ROUNDING: Final = 1e-9


class RoiSelection(NamedTuple, Generic[K]):
    """The ROI members (α, the values above the split) and the threshold T."""

    members: frozenset[K]
    threshold: float


def select_roi(values: Mapping[K, float]) -> RoiSelection[K]:
    """Split objects into ROI and the rest by their relation values E (DESIGN §5).

    - No objects → empty ROI, T = 0.5.
    - One object, or every E within 0.05 of the others → the objects with E ≥ 0.5, T = 0.5.
    - Otherwise every split between consecutive distinct sorted values is tried; the one that
      maximises σ_B² / σ_W² wins (σ_W² floored at SIGMA_W_FLOOR); ties go to the larger σ_B²,
      and remaining exact ties to the lower split (the larger ROI: watching one object too
      many costs less than missing one). T is the midpoint of the split.
    """
    keys = list(values)
    e = np.array([float(values[key]) for key in keys], dtype=np.float64)
    if not np.isfinite(e).all():
        raise ValueError("relation values must be finite")
    if e.size == 0:
        return RoiSelection(frozenset(), DEGENERATE_THRESHOLD)
    if e.size == 1 or float(e.max() - e.min()) <= ALIKE_SPREAD + _ROUNDING:
        members = frozenset(key for key, value in zip(keys, e, strict=True) if value >= 0.5)
        return RoiSelection(members, DEGENERATE_THRESHOLD)
    lower, upper = otsu_split(e)
    # Membership by value ≥ the upper side of the split, not by comparing with T: the midpoint
    # of two adjacent floats can round onto either of them.
    members = frozenset(key for key, value in zip(keys, e, strict=True) if value >= upper)
    return RoiSelection(members, 0.5 * (lower + upper))


def otsu_split(values: np.ndarray) -> tuple[float, float]:
    """The best split (last value of β, first value of α) of at least two distinct values."""
    ordered = np.sort(np.asarray(values, dtype=np.float64))
    distinct = np.unique(ordered)
    if distinct.size < 2:
        raise ValueError("Otsu needs at least two distinct values")
    n_total = ordered.size
    mean_total = float(ordered.mean())
    # Centre on the overall mean so that E[x²] − E[x]² below loses nothing to cancellation.
    centred = ordered - mean_total
    cumulative = np.cumsum(centred)
    cumulative_sq = np.cumsum(centred * centred)
    # β ends after the last copy of each distinct value but the largest.
    n_beta = np.searchsorted(ordered, distinct[:-1], side="right")
    n_alpha = n_total - n_beta
    sum_beta = cumulative[n_beta - 1]
    sum_alpha = cumulative[-1] - sum_beta
    sq_beta = cumulative_sq[n_beta - 1]
    sq_alpha = cumulative_sq[-1] - sq_beta
    mean_beta = sum_beta / n_beta  # centred: Ē_β − Ē
    mean_alpha = sum_alpha / n_alpha
    var_beta = np.maximum(sq_beta / n_beta - mean_beta * mean_beta, 0.0)
    var_alpha = np.maximum(sq_alpha / n_alpha - mean_alpha * mean_alpha, 0.0)
    # DESIGN §5, ROI threshold: population variances weighted by group size.
    sigma_w = np.maximum((n_alpha * var_alpha + n_beta * var_beta) / n_total, SIGMA_W_FLOOR)
    sigma_b = (n_alpha * mean_alpha * mean_alpha + n_beta * mean_beta * mean_beta) / n_total
    ratio = sigma_b / sigma_w
    best_ratio = float(ratio.max())
    tied = np.flatnonzero(ratio >= best_ratio * (1.0 - _ROUNDING))
    # Among the tied splits the largest σ_B² wins, then the lowest split.
    best_sigma_b = float(sigma_b[tied].max())
    best = int(tied[sigma_b[tied] >= best_sigma_b * (1.0 - _ROUNDING)][0])
    return float(distinct[best]), float(distinct[best + 1])
