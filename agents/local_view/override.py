"""The operator's override of the local robot (DESIGN §7): a lease on P/local/override.

An override holds the base for `lease_s` seconds; while it holds, the operator's twist drives
the base and autonomy waits. It ends when the lease lapses without a renewal (the operator's
tool stopped sending, or the link dropped) or when the operator releases it; then autonomy
resumes. A lapsed lease can never hold the base again, whatever arrives late.

Time: the lease runs from the earlier of the sender's `sent_wall` and the local receipt time,
so neither a sender's clock running ahead nor a slow link can stretch it beyond what the
operator asked for. Pure: the caller hands in the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from team.messages import LocalOverride, Vec3


@dataclass(frozen=True, slots=True)
class OverrideParams:
    """`[agents.local_view.settings.override]`."""

    # The safety filter also clamps the operator's commands during an override.
    keeps_safety: bool = True
    # The longest lease an operator gets, whatever it asks for (s): a lost link must not
    # leave the robot unattended for long.
    max_lease_s: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_lease_s) and self.max_lease_s > 0):
            raise ValueError(f"max_lease_s must be > 0, got {self.max_lease_s!r}")


@dataclass(frozen=True, slots=True)
class Lease:
    operator: str
    seq: int
    expires_wall: float
    twist: Vec3  # body frame, what the operator commands


class OverrideLease:
    """The current override, if any; `update` with each message, `active` every tick."""

    def __init__(self, max_lease_s: float = 5.0) -> None:
        self.max_lease_s = max_lease_s
        self.lease: Lease | None = None
        self._last: dict[str, tuple[int, float]] = {}  # operator -> (seq, sent_wall)
        self.grants = 0

    def update(self, msg: LocalOverride, received_wall: float) -> None:
        """Take an override message (renewal, new lease or release)."""
        last = self._last.get(msg.operator)
        # Older by both seq and send time: overtaken by a newer one (a renewal arriving after
        # the release must not grant again). A lower seq sent later is a restarted tool.
        if last is not None and msg.seq <= last[0] and msg.sent_wall <= last[1]:
            return
        self._last[msg.operator] = (msg.seq, msg.sent_wall)
        if msg.release:
            if self.lease is not None and self.lease.operator == msg.operator:
                self.lease = None
            return
        if not (math.isfinite(msg.lease_s) and msg.lease_s > 0):
            return
        start = min(msg.sent_wall, received_wall)
        expires = start + min(msg.lease_s, self.max_lease_s)
        if expires <= received_wall:
            return  # already lapsed on arrival
        if self.lease is None:
            self.grants += 1
        self.lease = Lease(msg.operator, msg.seq, expires, msg.twist)

    def active(self, now_wall: float) -> Lease | None:
        """The lease holding the base now, or None (autonomy); a lapsed lease is dropped."""
        if self.lease is not None and now_wall >= self.lease.expires_wall:
            self.lease = None
        return self.lease
