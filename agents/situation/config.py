"""Thresholds of the situation sentences and documents (DESIGN §6).

One frozen dataclass, read once. A trained model records the config its documents were built
with (in its model card), so the wide view builds its runtime documents the same way: a model
trained on 1 s documents and fed 0.3 s ones would see shorter bags and a flatter θ.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class SituationConfig:
    """Every threshold of the sentence builder and the document window, with its reason."""

    # DESIGN §5 v_min: below this robot speed (m/s) the robot stands; velocities are noise.
    v_min: float = 0.05
    # DESIGN §6: the sentence describes about this much recent history (s, sim time).
    window_s: float = 1.0
    # The "current" state (speed, distance, Φ) is the median over this tail (s), so one bad
    # frame of tracking does not flip a word.
    recent_s: float = 0.25
    # A trend (slope) needs at least this many samples ...
    min_trend_samples: int = 4
    # ... spanning at least this long (s); a slope over 2 frames is mostly noise.
    min_trend_span_s: float = 0.3
    # |d distance / dt| (m/s) at or above this is a clear approach / moving away: about 4 σ of
    # the Theil-Sen slope over 1 s of 15 Hz distances with 2 cm tracking noise.
    trend_speed: float = 0.05
    # Closer than this (m, centre to centre) and without a clear trend: "near". Roughly the
    # working robot's half footprint plus a small object: contact range.
    near_m: float = 0.5
    # Closeness buckets (m): below close_m "close", from far_m on "far", "mid" between. They
    # let the model tell an obstacle about to be hit from one merely ahead.
    close_m: float = 0.8
    far_m: float = 1.5
    # An object ahead whose offset from the robot's line of travel is under this (m) is "on the
    # robot's path": half the working robot's width plus a small object's radius.
    path_half_width_m: float = 0.45
    # DESIGN §5 continuity: Φ below this is on the path at any distance (bearing within ~32°).
    phi_on_path: float = 0.5
    # Φ rising at least this fast (1/s) while the robot moves: the object is leaving the
    # path (the robot steers away or passes it), the mark of avoidance.
    leaving_path_rate: float = 1.0
    # Approaching with distance / closing speed below this (s): "ttc_short", otherwise the
    # approach is "approach_slow". Centre distance, so the true time to contact is shorter; the
    # margin serves the 1 s warning lead (§9). 4 s: in the scripted episodes a robot rammed at
    # 0.3 m/s is on it from about 1.2 m (2 s before contact), while the careful 0.15 m/s
    # approach to a pick or a destination stays above it (team train situation, model card).
    ttc_short_s: float = 4.0
    # ... and only while closing in at least this fast (m/s). An operator inches up to what
    # the robot is to handle (the scripted pick creeps in at 0.1-0.15 m/s, 0.45 m from the
    # pipe's centre: 3 s "to contact"), and drives at an obstacle it does not see at speed.
    fast_approach_speed: float = 0.2
    # From the working robot's centre (the detector's position) to its front bumper (m): half
    # the cart's 0.6 m plus the bumper. The wide view knows the robot it watches; the time to
    # contact it reports counts from there to the object's face.
    robot_front_m: float = 0.33
    # A track whose centre lies this close to the robot's (m) is inside the cart's 0.6 x 0.4 m
    # footprint: a piece of the robot or its arm that perception split off, not an object.
    # Taken for a carried object it would prefix every word of the frame with "carrying_".
    robot_body_m: float = 0.2
    # An object moving with the robot (common fate) whose centre stands at least this high
    # (m) is in the gripper: the arm carries at 0.4-0.55 m. Lower, the robot pushes it along
    # the floor with its body, as after it ran into it ("pushes", a collision word).
    carried_min_height_m: float = 0.35
    # ... and only within this gap (m) of the robot's front (centre distance less
    # robot_front_m and the object's radius): common fate with an object farther off is a
    # coincidence of velocities, not a push.
    push_gap_m: float = 0.15
    # Robot speed falling at least this fast (m/s²): "robot_slowing". An operator slows for a
    # destination and does not for an obstacle it is about to hit.
    slowing: float = 0.15
    # DESIGN §6: an object's document is the words of its sentences over this window (s) ...
    document_window_s: float = 1.0
    # ... and at most this many sentences, so documents keep one length whatever the frame
    # rate (θ sharpens with document length; training and run time must match).
    document_max_sentences: int = 15
    # While the robot stands, its document keeps the words of its last motion if that ended
    # at most this long ago (s) ...
    stop_memory_s: float = 3.0
    # ... at most this many of its sentences (agents.situation.tracker.document_tokens).
    stop_memory_sentences: int = 8
    # An object unseen for this long (s, sim time) loses its history; a re-detection starts
    # fresh instead of trending against a stale position.
    forget_after_s: float = 2.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type == "int":
                if not _is_int(value) or value < 1:
                    raise ValueError(
                        f"SituationConfig.{field.name} must be an integer >= 1, got {value!r}"
                    )
            elif not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"SituationConfig.{field.name} must be a finite number > 0, got {value!r}"
                )
        if not self.near_m <= self.close_m < self.far_m:
            raise ValueError(
                "SituationConfig needs near_m <= close_m < far_m, got "
                f"{self.near_m}, {self.close_m}, {self.far_m}"
            )
        if self.recent_s > self.window_s or self.min_trend_span_s > self.window_s:
            raise ValueError(
                "SituationConfig.recent_s and min_trend_span_s must not exceed window_s"
            )

    def to_dict(self) -> dict[str, float | int]:
        """Plain values for the model card JSON."""
        return {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, source: str = "config") -> SituationConfig:
        """Build from a TOML table or a model card; unknown keys and bad values name the key."""
        known = {field.name: field for field in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"{source}: unknown situation config keys {unknown}")
        kwargs: dict[str, Any] = {}
        for key, value in values.items():
            if known[key].type == "int":
                if not _is_int(value):
                    raise ValueError(f"{source}: situation config key {key!r} must be an integer")
                kwargs[key] = value
            else:
                if not _is_number(value):
                    raise ValueError(f"{source}: situation config key {key!r} must be a number")
                kwargs[key] = float(value)
        try:
            return cls(**kwargs)
        except ValueError as error:
            raise ValueError(f"{source}: {error}") from None


def _is_int(value: object) -> bool:
    # bool is an int subclass; `true` in a TOML file is not a count.
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
