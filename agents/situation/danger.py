"""Danger levels from θ of collision, the frame's warning, and its expiry (DESIGN §6).

Per object: red if θ_collision ≥ 0.7, yellow if 0.3 ≤ θ < 0.7, green otherwise; a frame takes
the worst. A warning expires: whoever shows it (operator, console) runs a WarningMonitor, which
turns the last warning into `stale` once it is too old. Silence is never green.

Clocks are parameters, never read here: `now` is the caller's wall clock (time.time(), the
clock of the message's `expires_wall`), so tests can step it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Final

from agents.situation.labels import Level
from team.messages import DangerousObject, DangerWarning

RED_THRESHOLD: Final = 0.7
YELLOW_THRESHOLD: Final = 0.3
#: A warning is valid for this long after its frame (s): a few frames at 10-15 Hz, so one
#: dropped frame does not flicker to stale while a lost camera or link shows within 0.5 s.
DEFAULT_VALID_FOR_S: Final = 0.5

# Stale ranks above red: when levels are combined, not knowing must not read as safe.
_SEVERITY: Final[dict[Level, int]] = {
    Level.GREEN: 0,
    Level.YELLOW: 1,
    Level.RED: 2,
    Level.STALE: 3,
}


def danger_level(theta_collision: float) -> Level:
    """DESIGN §6: the level of one object from its θ of collision."""
    if not (math.isfinite(theta_collision) and -1e-9 <= theta_collision <= 1 + 1e-9):
        raise ValueError(f"θ_collision must be a probability, got {theta_collision!r}")
    if theta_collision >= RED_THRESHOLD:
        return Level.RED
    if theta_collision >= YELLOW_THRESHOLD:
        return Level.YELLOW
    return Level.GREEN


def worst_level(levels: Iterable[Level]) -> Level:
    """The most severe level (stale > red > yellow > green); green when there are none."""
    return max(levels, key=_SEVERITY.__getitem__, default=Level.GREEN)


def frame_warning(
    stamp: float,
    objects: Iterable[DangerousObject],
    *,
    now: float,
    valid_for_s: float = DEFAULT_VALID_FOR_S,
    frame_sent_wall: float = 0.0,
) -> DangerWarning:
    """The warning of one frame from every assessed object (DESIGN §6).

    `objects` carry each object's θ_collision and sentence; the warning keeps the yellow and
    red ones, most dangerous first, and says why with the worst one's sentence. A frame
    without objects is green: a fresh frame that saw nothing dangerous.
    """
    if not (math.isfinite(valid_for_s) and valid_for_s > 0):
        raise ValueError(f"valid_for_s must be finite and > 0, got {valid_for_s!r}")
    ranked = sorted(objects, key=lambda o: (-o.theta_collision, o.id))
    levels = [danger_level(o.theta_collision) for o in ranked]
    dangerous = [o for o, level in zip(ranked, levels, strict=True) if level is not Level.GREEN]
    return DangerWarning(
        stamp=stamp,
        level=worst_level(levels),
        theta_danger=ranked[0].theta_collision if ranked else 0.0,
        dangerous=dangerous,
        sentence=dangerous[0].sentence if dangerous else "",
        expires_wall=now + valid_for_s,
        frame_sent_wall=frame_sent_wall,
    )


def stale_warning(
    last: DangerWarning | None, sentence: str, *, expires_wall: float, sent_wall: float = 0.0
) -> DangerWarning:
    """`stale` in place of `last` (or of nothing yet), saying why in `sentence`.

    Both ends build it here: the wide view when its frames stop, a WarningMonitor when
    warnings stop. It keeps what was last known to be dangerous (the operator still needs
    to know what to look at) but answers no frame, so its `frame_sent_wall` is 0 and no
    latency is ever measured on it.
    """
    if last is None:
        return DangerWarning(
            stamp=0.0,
            level=Level.STALE,
            theta_danger=0.0,
            dangerous=[],
            sentence=sentence,
            expires_wall=expires_wall,
            sent_wall=sent_wall,
        )
    return DangerWarning(
        stamp=last.stamp,
        level=Level.STALE,
        theta_danger=last.theta_danger,
        dangerous=list(last.dangerous),
        sentence=sentence,
        expires_wall=expires_wall,
        sent_wall=sent_wall,
    )


class WarningMonitor:
    """The receiving end's view of the warning: the last one while fresh, else `stale`.

    Stale when nothing has arrived yet, when `now` passes the warning's `expires_wall`, or
    when the last warning arrived more than `max_age_s` ago. The second rule alone would trust
    the sender's clock; the third alone would trust nothing the sender says. Either one is
    enough to go stale, so a clock offset between hosts can only make the warning stale early,
    never keep a dead link green.
    """

    def __init__(self, *, max_age_s: float = 1.0):
        if not (math.isfinite(max_age_s) and max_age_s > 0):
            raise ValueError(f"max_age_s must be finite and > 0, got {max_age_s!r}")
        self.max_age_s = max_age_s
        self._last: DangerWarning | None = None
        self._received: float = -math.inf

    def observe(self, warning: DangerWarning, now: float) -> bool:
        """Take a received warning; False when it was ignored as older than the current one.

        An older stamp is taken once the current warning has gone stale: the wide view (or the
        simulator's clock) restarted, and its new warnings must not wait for the old clock.
        """
        if self._last is not None and warning.stamp < self._last.stamp and not self._is_stale(now):
            return False
        self._last = warning
        self._received = now
        return True

    def _is_stale(self, now: float) -> bool:
        return (
            self._last is None
            or now >= self._last.expires_wall
            or now - self._received > self.max_age_s
        )

    def current(self, now: float) -> DangerWarning:
        """The warning to show at wall time `now`."""
        last = self._last
        if last is None:
            return stale_warning(None, "no warning received yet", expires_wall=now)
        if not self._is_stale(now):
            return last
        said = f"; last {last.level.value}: {last.sentence}" if last.sentence else ""
        return stale_warning(
            last,
            f"no fresh warning for {now - self._received:.1f} s{said}",
            expires_wall=last.expires_wall,
            sent_wall=last.sent_wall,
        )

    def level(self, now: float) -> Level:
        return self.current(now).level
