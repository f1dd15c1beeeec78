"""Scores of the situation model and the collision warning (DESIGN §6, §9).

Pure functions over what an evaluation collected; `team eval` prints their results as JSON.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from agents.situation.labels import SITUATIONS, Level, Situation


def situation_scores(
    frames: Iterable[tuple[Situation, Mapping[Situation, float]]],
) -> dict[Situation, dict[str, float]]:
    """CR and AP per true situation over (true situation, θ) frames (DESIGN §6).

    CR = frames whose most probable situation is the true one / all frames of that situation;
    a tie for the top is not a hit (a model that says 1/3 each has recognised nothing).
    AP = the mean θ of the true situation. Situations without frames are left out.
    """
    hits: dict[Situation, int] = dict.fromkeys(SITUATIONS, 0)
    mass: dict[Situation, float] = dict.fromkeys(SITUATIONS, 0.0)
    count: dict[Situation, int] = dict.fromkeys(SITUATIONS, 0)
    for truth, theta in frames:
        values = {s: float(theta.get(s, 0.0)) for s in SITUATIONS}
        if not all(math.isfinite(v) for v in values.values()):
            raise ValueError(f"θ must be finite, got {dict(theta)}")
        count[truth] += 1
        mass[truth] += values[truth]
        if all(values[truth] > values[s] for s in SITUATIONS if s is not truth):
            hits[truth] += 1
    return {s: {"CR": hits[s] / count[s], "AP": mass[s] / count[s]} for s in SITUATIONS if count[s]}


def frame_theta(
    objects: Iterable[tuple[Mapping[Situation, float], float]],
) -> dict[Situation, float] | None:
    """A frame's situation: the mean of its objects' θ, weighted by relation value E.

    E (DESIGN §5) says how much an object takes part in what the robot does, so the carried
    pipe and the obstacle ahead count and a box far off to the side hardly does. When every
    weight is 0 the plain mean is used. None for a frame without objects.
    """
    total = dict.fromkeys(SITUATIONS, 0.0)
    plain = dict.fromkeys(SITUATIONS, 0.0)
    weight_sum = 0.0
    n = 0
    for theta, weight in objects:
        if not (math.isfinite(weight) and weight >= 0):
            raise ValueError(f"object weights must be finite and >= 0, got {weight!r}")
        n += 1
        weight_sum += weight
        for s in SITUATIONS:
            value = float(theta.get(s, 0.0))
            total[s] += weight * value
            plain[s] += value
    if n == 0:
        return None
    if weight_sum > 0:
        return {s: total[s] / weight_sum for s in SITUATIONS}
    return {s: plain[s] / n for s in SITUATIONS}


def collision_lead_time(
    levels: Iterable[tuple[float, Level]], contact_stamp: float
) -> float | None:
    """Seconds from the first red frame to the contact, for one collision episode.

    `levels` are (stamp, frame level) pairs in any order; frames after the contact do not
    count. None when no frame was red before the contact: the collision was not warned.
    """
    red_stamps = [stamp for stamp, level in levels if level is Level.RED and stamp <= contact_stamp]
    if not red_stamps:
        return None
    return contact_stamp - min(red_stamps)


@dataclass(frozen=True, slots=True)
class CollisionWarning:
    """How one collision episode was warned (DESIGN §9)."""

    warned: int | None  # the object the last red before contact named first; None: no red
    lead_s: float | None  # s from the red that names the hit object, held to contact; None: none


def collision_warning(
    frames: Iterable[tuple[float, Sequence[int]]], contact_stamp: float, hit: int
) -> CollisionWarning:
    """The warning of a collision episode as the operator needed it.

    `frames`: (stamp, the objects red in that frame's warning, most dangerous first), every
    frame of the episode in any order, a frame without a warning with none red. The warning
    counts from the first frame of the last unbroken run of frames, up to the contact, whose
    red names the object that is then hit: a red that named another object, or that let go
    before the contact, did not warn of this collision. Frames after the contact do not count.
    """
    before = sorted(
        ((stamp, tuple(red)) for stamp, red in frames if stamp <= contact_stamp),
        key=lambda frame: frame[0],
    )
    warned = next((red[0] for _, red in reversed(before) if red), None)
    start: float | None = None
    for stamp, red in reversed(before):
        if hit not in red:
            break
        start = stamp
    lead = None if start is None else contact_stamp - start
    return CollisionWarning(hit if lead is not None else warned, lead)


def warned_fraction(lead_times: Iterable[float | None], *, min_lead_s: float = 1.0) -> float:
    """Share of collision episodes warned red at least `min_lead_s` before contact (§9)."""
    leads = list(lead_times)
    if not leads:
        raise ValueError("warned_fraction needs at least one collision episode")
    return sum(1 for lead in leads if lead is not None and lead >= min_lead_s) / len(leads)


def red_fraction(levels: Iterable[Level]) -> float:
    """Share of frames that are red; DESIGN §9 wants at most 5 % over transport episodes."""
    seen = list(levels)
    if not seen:
        raise ValueError("red_fraction needs at least one frame")
    return sum(1 for level in seen if level is Level.RED) / len(seen)
