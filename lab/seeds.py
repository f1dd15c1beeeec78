"""The one seed policy: which episodes (and render seeds) each use of the simulator draws from.

Three ranges that never overlap (DESIGN §9): `TRAIN` for training, `TUNE` for every choice of
a setting (a parameter search, a training's own held-out check), `EVAL` for what `team eval`
reports. An episode number e of a scenario gives the layout seed `scenario.seed + 1000 e`
(agents.worker_sim.scenario.resolve); a render seed seeds one stream of random scenes
(lab.dataset). Every train, tune, eval and bench entry takes its numbers from here
(lab.entries names them and the range each stays in); `--seed S` shifts the start within a
range, and a request that leaves its range is refused with one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

RANGE_SIZE: Final = 10_000


class SeedError(ValueError):
    """Episodes asked for outside the range their use may draw from."""


@dataclass(frozen=True, slots=True)
class SeedRange:
    name: str
    first: int
    size: int = RANGE_SIZE

    def __contains__(self, number: object) -> bool:
        return isinstance(number, int) and self.first <= number < self.first + self.size

    def episodes(self, count: int, offset: int | None = None) -> list[int]:
        """`count` episode numbers of this range, starting `offset` (default 0) into it."""
        start = 0 if offset is None else int(offset)
        if count < 0 or start < 0 or start + count > self.size:
            raise SeedError(
                f"episodes {start}..{start + count - 1} of the {self.name} range do not fit in "
                f"its {self.size} episodes (--seed must be 0..{self.size - max(count, 1)})"
            )
        return [self.first + start + i for i in range(count)]

    def seed(self, offset: int | None = None) -> int:
        """One render seed of this range (a stream of random scenes)."""
        return self.episodes(1, offset)[0]


TRAIN: Final = SeedRange("train", 0)
TUNE: Final = SeedRange("tune", RANGE_SIZE)
EVAL: Final = SeedRange("eval", 2 * RANGE_SIZE)
RANGES: Final = (TRAIN, TUNE, EVAL)


def range_of(number: int) -> SeedRange | None:
    """The range an episode or render seed belongs to, or None (outside the policy)."""
    return next((r for r in RANGES if number in r), None)


def evaluation_range(args: object) -> SeedRange:
    """The range an evaluation draws from: the eval range, or the tune range when it runs
    as `team tune` (a parameter search must never see the episodes `team eval` reports)."""
    return TUNE if getattr(args, "purpose", "eval") == "tune" else EVAL
