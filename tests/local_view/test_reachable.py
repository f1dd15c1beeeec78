"""The motion-limited ceiling: the best path through a hand-made grid, and a short real run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.local_view.config import LocalViewConfig
from agents.local_view.reachable import (
    VisibilityGrid,
    anywhere_share,
    best_path_share,
    sample_grid,
)


def line_grid(
    samples: int, seen_at: int, blocked: int | None = None, cells: int = 4
) -> VisibilityGrid:
    """Cells 1 m apart on a line, the base at the first; only cell `seen_at` sees the ROI."""
    seen = np.zeros(cells, dtype=bool)
    seen[seen_at] = True
    free = np.ones(cells, dtype=bool)
    if blocked is not None:
        free[blocked] = False
    return VisibilityGrid(
        cells=np.array([(float(i), 0.0) for i in range(cells)]),
        start=(0.0, 0.0),
        times=[0.5 * k for k in range(samples)],
        seen=[seen.copy() for _ in range(samples)],
        free=[free.copy() for _ in range(samples)],
    )


def test_the_best_path_pays_for_the_way_to_the_one_cell_that_sees() -> None:
    grid = line_grid(samples=5, seen_at=3)
    # One cell per sample: at the far cell from the third sample on (3 of 5).
    assert best_path_share(grid, step_m=1.0) == pytest.approx(0.6)
    # Twice as fast: there from the second (4 of 5).
    assert best_path_share(grid, step_m=2.0) == pytest.approx(0.8)
    # Too slow to leave the start cell: nothing.
    assert best_path_share(grid, step_m=0.5) == 0.0
    # The way is blocked: the base never gets there, though some cell always sees.
    blocked = line_grid(samples=5, seen_at=3, blocked=2)
    assert best_path_share(blocked, step_m=1.0) == 0.0
    assert anywhere_share(blocked) == 1.0


def test_the_best_path_follows_a_view_that_moves() -> None:
    # The one cell that sees is the start for two samples, then walks off: 2, 4, 5.
    cells = 6
    seen = []
    for at in (0, 0, 2, 4, 5):
        row = np.zeros(cells, dtype=bool)
        row[at] = True
        seen.append(row)
    grid = VisibilityGrid(
        cells=np.array([(float(i), 0.0) for i in range(cells)]),
        start=(0.0, 0.0),
        times=[0.5 * k for k in range(5)],
        seen=seen,
        free=[np.ones(cells, dtype=bool) for _ in range(5)],
    )
    # Two cells per sample keeps up with it: all five. At one, the base either stays for
    # the first two or leaves early to catch it further on (two as well).
    assert best_path_share(grid, step_m=2.0) == pytest.approx(1.0)
    assert best_path_share(grid, step_m=1.0) == pytest.approx(0.4)


def test_a_short_real_run_judges_free_cells_round_the_reference_roi() -> None:
    config = LocalViewConfig()
    grid = sample_grid("collision", 900, period_s=0.5, cell_m=0.6, max_seconds=0.9)
    assert len(grid.times) == 2 and len(grid.seen) == len(grid.free) == 2
    assert grid.start == pytest.approx((0.9, -1.2), abs=0.1)
    x0, y0, x1, y1 = config.viewpoint.site
    assert np.all((grid.cells[:, 0] >= x0) & (grid.cells[:, 0] <= x1))
    assert np.all((grid.cells[:, 1] >= y0) & (grid.cells[:, 1] <= y1))
    for seen, free in zip(grid.seen, grid.free, strict=True):
        assert seen.any(), "some cell of the floor sees the crate and the bucket"
        assert not (seen & ~free).any(), "only cells the base may stand on are judged"
        assert not free.all(), "cells on the objects and the robot are not free"
    # The crate (0.45, -0.3) is an obstacle: no free cell lies on it.
    crate = np.linalg.norm(grid.cells - np.array([0.45, -0.3]), axis=1)
    assert not grid.free[0][crate < config.footprint_radius + config.safety_distance_m].any()
    assert 0.0 <= best_path_share(grid, 0.2) <= anywhere_share(grid) <= 1.0
    assert math.isclose(anywhere_share(grid), 1.0)
