"""The situation labels and warning levels, from the message schema (one source of truth).

`team.messages` is plain dataclasses over msgpack and numpy, so importing it keeps this
package free of Zenoh and torch.
"""

from __future__ import annotations

from typing import Final

from team.messages import Situation
from team.messages import WarningLevel as Level

#: The three situations of DESIGN §6, in topic-initialisation order.
SITUATIONS: Final[tuple[Situation, ...]] = (
    Situation.TRANSPORTATION,
    Situation.AVOIDANCE,
    Situation.COLLISION,
)

__all__ = ["SITUATIONS", "Level", "Situation"]
