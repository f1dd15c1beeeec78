"""Which episodes (seeds) each use of the simulator draws from; the ranges never overlap.

An episode number e of a scenario gives the layout seed `scenario.seed + 1000 e`
(agents.worker_sim.scenario.resolve). Training, its held-out check and the evaluations
take disjoint ranges of e, so `team eval` always renders episodes the training never saw
(DESIGN §9). `--seed S` shifts the start within a range.
"""

from __future__ import annotations

from typing import Final

RANGE: Final = 10_000
TRAIN: Final = 0  # team train situation
HELD_OUT: Final = 10_000  # the training's own held-out score
EVAL: Final = 20_000  # team eval


def episodes(base: int, count: int, seed: int | None = None) -> list[int]:
    """`count` episode numbers of one range, starting `seed` (default 0) into it."""
    offset = 0 if seed is None else seed
    if offset < 0 or count < 0 or offset + count > RANGE:
        raise ValueError(
            f"episodes {offset}..{offset + count - 1} do not fit in a range of {RANGE} "
            "(--seed must be >= 0 and leave room for the episodes)"
        )
    return [base + offset + i for i in range(count)]
