"""The sentence that describes one object relative to the working robot (DESIGN §6).

`build_sentence` is a pure function of an object's recent gestalt series and its name. It
gives a human sentence for the operator ("robot approaches valve; robot is moving") and the
tokens the LDA model reads. The name is in the text but never in the tokens: objects the
classifier does not know are `unknown`, and a collision with one must still be recognised from
geometry alone. Tokens are a closed vocabulary (VOCABULARY), so a trained model knows every
word it can be shown.

Every threshold lives in SituationConfig. The words:

- Robot words. robot_moving / robot_standing: median robot speed over the recent tail vs
  v_min. robot_carrying: the robot carries some object this frame (any common fate).
  robot_slowing: robot speed falls (Theil-Sen slope <= -slowing); an operator brakes for a
  destination, not for an obstacle about to be hit.
- has: common fate, the robot carries this object. A carried object gets no other relation
  word: it sits in the gripper, on the path and close, and would read as a collision.
- pushes: common fate low over the floor (the centre under carried_min_height_m) and at the
  robot's front (push_gap_m): the robot shoves the object with its body, as after running
  into it. Read as "has", the frames after
  a collision's contact were transportation; it gets no other relation word either, and its
  time to contact is 0.
- The relation word, one compound per sentence, `<trend>_<zone>`, e.g.
  `approach_on_path_close`. Trend: approach / away (Theil-Sen slope of distance over the
  window beyond ±trend_speed), else near (closer than near_m) or steady; while the series is
  too short for a slope (and the object is not near) the word is the zone alone. Zone: while
  the robot moves, on_path / off_path joined with the distance bucket close / mid / far;
  while it stands, the bucket alone (Φ is 0 at standstill, DESIGN §5). On the path: ahead and
  either Φ < phi_on_path or the offset from the line of travel under path_half_width_m (see
  _on_path). Compound, because what marks a collision is a conjunction, "approaching, on the
  path, close": avoidance also comes close (off the path) and also starts with an obstacle on
  the path (still far). A bag of separate words loses which of them came together.
- leaving_path: Φ rises fast while the robot moves: it steers away from or passes the object.
- ttc_short: approaching at fast_approach_speed or more and distance / closing speed <
  ttc_short_s. The closing speed comes from the tracked velocities (GestaltSample), so the
  word comes as soon as the robot is fast, not half a window later. An approach without a
  short time to contact is a word of its own, `approach_slow_<zone>`: an operator brings the
  robot slowly to what it is about to handle, and an obstacle it does not see is approached
  at speed. LDA explains each word by one topic, so a shared `approach_on_path_close` would
  go to whichever situation has the most concentrated words (collision), and every careful
  approach to a pick or a destination would read as one.
- While the robot carries something, every relation word but `has` is prefixed `carrying_`.
  LDA explains a document as a mixture of topics word by word, so a loaded robot approaching
  its destination, written in the words of a collision plus "robot_carrying", came out as
  mostly collision (red in transport). Words of their own make that approach transportation.
  The price: a collision while carrying is only recognised if training has such episodes.
"""

from __future__ import annotations

import functools
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np
import numpy.typing as npt

from agents.situation.config import SituationConfig
from agents.situation.series import GestaltSample

UNKNOWN_NAME: Final = "unknown"

ROBOT_MOVING: Final = "robot_moving"
ROBOT_STANDING: Final = "robot_standing"
ROBOT_CARRYING: Final = "robot_carrying"
ROBOT_SLOWING: Final = "robot_slowing"
ON_PATH: Final = "on_path"
OFF_PATH: Final = "off_path"
LEAVING_PATH: Final = "leaving_path"
CLOSE: Final = "close"
MID: Final = "mid"
FAR: Final = "far"
TTC_SHORT: Final = "ttc_short"


class Trend(StrEnum):
    """How the relation between the robot and the object develops; the value is its token."""

    HAS = "has"
    PUSHES = "pushes"
    APPROACH = "approach"
    AWAY = "away"
    NEAR = "near"
    STEADY = "steady"
    UNKNOWN = "trend_unknown"  # too little history for a slope; emits no token


#: Relation words while the robot carries something get this prefix.
CARRYING_PREFIX: Final = "carrying_"

_ZONES: Final[tuple[str, ...]] = (
    *(f"{path}_{bucket}" for path in (ON_PATH, OFF_PATH) for bucket in (CLOSE, MID, FAR)),
    CLOSE,
    MID,
    FAR,
)
_TRENDS: Final[tuple[Trend, ...]] = (Trend.APPROACH, Trend.AWAY, Trend.NEAR, Trend.STEADY)
#: The trend word of an approach whose time to contact is not short (see the docstring).
APPROACH_SLOW: Final = "approach_slow"
_RELATION_WORDS: Final[tuple[str, ...]] = (
    *(f"{trend.value}_{zone}" for trend in _TRENDS for zone in _ZONES),
    *(f"{APPROACH_SLOW}_{zone}" for zone in _ZONES),
    *_ZONES,
    LEAVING_PATH,
    TTC_SHORT,
)

#: Every token build_sentence can emit.
VOCABULARY: Final[tuple[str, ...]] = (
    ROBOT_MOVING,
    ROBOT_STANDING,
    ROBOT_CARRYING,
    ROBOT_SLOWING,
    Trend.HAS.value,
    Trend.PUSHES.value,
    *_RELATION_WORDS,
    *(CARRYING_PREFIX + word for word in _RELATION_WORDS),
)


@dataclass(frozen=True, slots=True)
class Sentence:
    """One object's description in one frame: the words and the numbers behind them."""

    stamp: float  # sim time of the newest sample described
    name: str  # the object's name, or "unknown"
    text: str  # for the operator
    tokens: tuple[str, ...]  # for the LDA model; never the name
    trend: Trend
    robot_moving: bool
    on_path: bool | None  # None while the robot stands or carries the object
    distance: float  # median recent distance (m)
    closing_speed: float | None  # m/s, see _closing_speed; None without enough history
    # s until the robot's front reaches the object's face at the closing speed, while
    # approaching (else None): the gap, centre distance less robot_front_m and the object's
    # radius, over the closing speed
    time_to_contact: float | None


def robust_slope(times: Sequence[float], values: Sequence[float]) -> float:
    """Theil-Sen slope: the median of the slopes between all pairs of samples.

    A tracking glitch in one frame moves a least-squares slope a lot and this one hardly at
    all (breakdown point ~29 %). O(n²) pairs, fine for the ~15-30 samples of a 1 s window.
    """
    return robust_slopes(times, values)[0]


def robust_slopes(times: Sequence[float], *series: Sequence[float]) -> tuple[float, ...]:
    """robust_slope of several series sampled at the same times, in one pass."""
    t = np.asarray(times, dtype=np.float64)
    y = np.asarray(series, dtype=np.float64)
    if t.ndim != 1 or t.size < 2 or y.ndim != 2 or y.shape[1] != t.size:
        raise ValueError("robust_slope needs equally long 1-D series of >= 2 samples")
    i, j = _pairs(t.size)
    dt = t[j] - t[i]
    keep = dt > 1e-9
    if not keep.any():
        raise ValueError("robust_slope needs samples at two different times")
    slopes = (y[:, j[keep]] - y[:, i[keep]]) / dt[keep]
    return tuple(float(v) for v in _median_rows(slopes))


@functools.lru_cache(maxsize=256)
def _pairs(n: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    i, j = np.triu_indices(n, k=1)
    return i, j


def _median_rows(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    # np.median costs ~25 µs of overhead per call; partition does the same work in ~3 µs,
    # and the wide view builds three slopes per object per frame.
    m = values.shape[1]
    half = m // 2
    if m % 2:
        return np.partition(values, half, axis=1)[:, half]
    part = np.partition(values, (half - 1, half), axis=1)
    return 0.5 * (part[:, half - 1] + part[:, half])


def display_name(name: str | None) -> str:
    """The canonical object name: stripped, `unknown` when there is none."""
    if name is None or not name.strip():
        return UNKNOWN_NAME
    return name.strip()


def build_sentence(
    series: Sequence[GestaltSample],
    name: str | None,
    config: SituationConfig | None = None,
) -> Sentence:
    """Describe an object from its recent series (oldest first, as SeriesWindow keeps it)."""
    config = config or SituationConfig()
    if not series:
        raise ValueError("build_sentence needs at least one sample")
    latest = series[-1]
    end = latest.stamp
    window = [s for s in series if s.stamp >= end - config.window_s]
    recent = [s for s in window if s.stamp >= end - config.recent_s]
    name = display_name(name)

    robot_speed = statistics.median(s.robot_speed for s in recent)
    distance = statistics.median(s.distance for s in recent)
    robot_moving = robot_speed >= config.v_min
    carried = latest.carried(config.carried_min_height_m)
    carrying = latest.robot_carrying or carried
    # a standing robot pushes nothing: common fate at standstill is no relation of its own
    front_gap = latest.distance - config.robot_front_m - latest.object_radius
    pushed = (
        robot_moving
        and latest.pushed(config.carried_min_height_m)
        and front_gap <= config.push_gap_m
    )

    has_trend = (
        len(window) >= config.min_trend_samples
        and window[-1].stamp - window[0].stamp >= config.min_trend_span_s
    )
    times = [s.stamp for s in window]
    distance_slope: float | None = None
    speed_slope: float | None = None
    if has_trend:
        distance_slope, speed_slope = robust_slopes(
            times, [s.distance for s in window], [s.robot_speed for s in window]
        )

    closing_speed = _closing_speed(recent, distance_slope)
    if carried:
        trend = Trend.HAS
    elif pushed:
        trend = Trend.PUSHES
    elif closing_speed is not None and closing_speed >= config.trend_speed:
        trend = Trend.APPROACH
    elif distance_slope is not None and distance_slope >= config.trend_speed:
        trend = Trend.AWAY
    elif distance < config.near_m:
        trend = Trend.NEAR
    elif distance_slope is not None:
        trend = Trend.STEADY
    else:
        trend = Trend.UNKNOWN

    tokens = [ROBOT_MOVING if robot_moving else ROBOT_STANDING]
    if carrying:
        tokens.append(ROBOT_CARRYING)
    slowing = speed_slope is not None and speed_slope <= -config.slowing
    if slowing:
        tokens.append(ROBOT_SLOWING)

    relation: list[str] = []
    on_path: bool | None = None
    leaving_path = False
    time_to_contact: float | None = None
    if trend in (Trend.HAS, Trend.PUSHES):
        time_to_contact = 0.0 if trend is Trend.PUSHES else None
    else:
        bucket = CLOSE if distance < config.close_m else MID if distance < config.far_m else FAR
        zone = bucket
        if robot_moving:
            # DESIGN §5: Φ is 0 at standstill by definition, so path words need motion.
            on_path = _on_path(statistics.median(s.continuity for s in recent), distance, config)
            zone = f"{ON_PATH if on_path else OFF_PATH}_{bucket}"
            leaving_path = _leaving_path(window, config)
        ttc_short = False
        if trend is Trend.APPROACH and closing_speed is not None and closing_speed > 0:
            # The word keeps to centre distances (what the thresholds were set on); the
            # operator is told the time until the robot's front reaches the object's face.
            ttc_short = (
                distance / closing_speed < config.ttc_short_s
                and closing_speed >= config.fast_approach_speed
            )
            radius = statistics.median(s.object_radius for s in recent)
            gap = max(distance - config.robot_front_m - radius, 0.0)
            time_to_contact = gap / closing_speed
        trend_word = APPROACH_SLOW if trend is Trend.APPROACH and not ttc_short else trend.value
        relation.append(zone if trend is Trend.UNKNOWN else f"{trend_word}_{zone}")
        if leaving_path:
            relation.append(LEAVING_PATH)
        if ttc_short:
            relation.append(TTC_SHORT)
    if trend in (Trend.HAS, Trend.PUSHES):
        tokens.append(trend.value)
    # A loaded robot's relations are words of their own: see the module docstring.
    prefix = CARRYING_PREFIX if carrying else ""
    tokens.extend(prefix + word for word in relation)

    text = _text(
        name=name,
        trend=trend,
        robot_moving=robot_moving,
        carrying=carrying,
        slowing=slowing,
        on_path=on_path,
        leaving_path=leaving_path,
        time_to_contact=time_to_contact if TTC_SHORT in relation else None,
    )
    return Sentence(
        stamp=end,
        name=name,
        text=text,
        tokens=tuple(tokens),
        trend=trend,
        robot_moving=robot_moving,
        on_path=on_path,
        distance=distance,
        closing_speed=closing_speed,
        time_to_contact=time_to_contact,
    )


def _closing_speed(recent: Sequence[GestaltSample], distance_slope: float | None) -> float | None:
    """How fast the robot closes in on the object (m/s), None without enough history.

    The tracked velocities' closing speed (GestaltSample.closing_speed), the median over the
    recent tail, when every recent sample has one; else the slope of the distances over the
    window. The slope says the same about half a window late: a robot that sets off at an
    obstacle was "steady" for its first half second.
    """
    now = [s.closing_speed for s in recent]
    if all(v is not None for v in now):
        return statistics.median(v for v in now if v is not None)
    return -distance_slope if distance_slope is not None else None


def _on_path(continuity: float, distance: float, config: SituationConfig) -> bool:
    """Whether the object lies in the robot's way if it keeps its heading.

    DESIGN §5: the tangent circle's central angle φ is twice the bearing β of the object from
    the heading (tangent-chord angle), φ = (π/2)·√Φ; Φ = 4 (φ = π) also means "behind". The
    object is in the way when it is ahead and its offset from the line of travel, d·sin β, is
    under path_half_width_m. Φ alone is scale-free: 30° off the heading is in the way at
    0.5 m and a metre beside the path at 2 m.
    """
    bearing = math.pi / 4.0 * math.sqrt(max(0.0, continuity))
    if bearing >= math.pi / 2.0:
        return False
    return (
        continuity < config.phi_on_path or distance * math.sin(bearing) < config.path_half_width_m
    )


def _leaving_path(window: Sequence[GestaltSample], config: SituationConfig) -> bool:
    """Φ rising fast over the moving part of the window (Φ is 0 while standing)."""
    moving = [s for s in window if s.robot_speed >= config.v_min]
    if len(moving) < config.min_trend_samples or (
        moving[-1].stamp - moving[0].stamp < config.min_trend_span_s
    ):
        return False
    phi_slope = robust_slope([s.stamp for s in moving], [s.continuity for s in moving])
    return phi_slope >= config.leaving_path_rate


_TREND_TEXT: Final[dict[Trend, str]] = {
    Trend.HAS: "robot has {name}",
    Trend.PUSHES: "robot pushes {name}",
    Trend.APPROACH: "robot approaches {name}",
    Trend.AWAY: "robot moves away from {name}",
    Trend.NEAR: "robot is near {name}",
    Trend.STEADY: "robot keeps its distance from {name}",
    Trend.UNKNOWN: "robot sees {name}",
}


def _text(
    *,
    name: str,
    trend: Trend,
    robot_moving: bool,
    carrying: bool,
    slowing: bool,
    on_path: bool | None,
    leaving_path: bool,
    time_to_contact: float | None,
) -> str:
    spoken = name.replace("_", " ")
    clauses = [_TREND_TEXT[trend].format(name=spoken)]
    robot = "robot is moving" if robot_moving else "robot is standing"
    if carrying and trend not in (Trend.HAS, Trend.PUSHES):
        robot += ", carrying"
    if slowing:
        robot += ", slowing down"
    clauses.append(robot)
    if on_path is not None:
        path = (
            f"{spoken} is on the robot's path" if on_path else f"{spoken} is off the robot's path"
        )
        if leaving_path:
            path += " and leaving it"
        clauses.append(path)
    if time_to_contact is not None and math.isfinite(time_to_contact):
        clauses.append(f"contact in about {time_to_contact:.1f} s")
    return "; ".join(clauses)
