"""Which ground-truth object each of the wide view's tracks stands for, frame by frame.

For scoring only: planar nearest neighbour, one-to-one (scipy's linear_sum_assignment on
distances), gated. A track farther than the gate from every object is nobody's: a spurious
track (a piece of the robot, a split object); an object no track comes near is missed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment

from team.messages import SimTruth, TrackedObject, Vec2

#: m, planar: farther apart than this a track and an object are not the same thing. An
#: object's footprint is about 0.1-0.5 m across and tracks sit within a few cm of its centre.
DEFAULT_GATE_M = 0.25
#: px in the wide camera (320x240): fewer and the object does not count as seen.
MIN_VISIBLE_PX = 20
WIDE = "wide"


def associate(
    tracks: Mapping[int, Vec2], objects: Mapping[int, Vec2], gate_m: float = DEFAULT_GATE_M
) -> dict[int, int]:
    """Track id -> object id: the one-to-one matching of least total planar distance among
    the pairs within `gate_m`. Ties in distance go to the lower ids (stable input order)."""
    if not (math.isfinite(gate_m) and gate_m > 0):
        raise ValueError(f"gate_m must be finite and > 0, got {gate_m!r}")
    track_ids = sorted(tracks)
    object_ids = sorted(objects)
    if not track_ids or not object_ids:
        return {}
    a = np.array([tracks[i] for i in track_ids], dtype=np.float64).reshape(-1, 2)
    b = np.array([objects[j] for j in object_ids], dtype=np.float64).reshape(-1, 2)
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("positions must be finite")
    distance = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    # Pairs beyond the gate cost more than any set of gated pairs could save, so the
    # assignment never trades a gated pair for an ungated one; they are dropped after.
    cost = np.where(distance <= gate_m, distance, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return {
        track_ids[r]: object_ids[c]
        for r, c in zip(rows.tolist(), cols.tolist(), strict=True)
        if distance[r, c] <= gate_m
    }


def associate_tracks(
    tracks: Iterable[TrackedObject], truth: SimTruth, gate_m: float = DEFAULT_GATE_M
) -> dict[int, int]:
    """associate() for the wide view's own tracks of a frame (local-only ones left out)."""
    return associate(
        {t.id: (t.position[0], t.position[1]) for t in tracks if t.source != "local"},
        {o.id: (o.position[0], o.position[1]) for o in truth.objects},
        gate_m,
    )


def visible_objects(truth: SimTruth, min_px: int = MIN_VISIBLE_PX) -> set[int]:
    """Ground-truth objects the wide camera sees in this frame."""
    return {o.id for o in truth.objects if o.visible_px.get(WIDE, 0) >= min_px}
