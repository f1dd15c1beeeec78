"""The upper bound's path search on hand-made grids where the best path is known."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lab.eval.upper_bound import accelerating_reach, best_path


def line(n: int) -> np.ndarray:
    return np.array([(float(i), 0.0) for i in range(n)])


def rows(n: int, seen_at: list[int | None]) -> list[np.ndarray]:
    out = []
    for at in seen_at:
        row = np.zeros(n)
        if at is not None:
            row[at] = 1.0
        out.append(row)
    return out


def test_a_base_that_must_drive_there_first_sees_only_once_it_arrived() -> None:
    # Cells 1 m apart; only cell 3 sees, at samples 0.5 s apart from t = 0.5 s. At 2 m/s and
    # no acceleration limit the base covers 1 m per sample: cell 1, 2, 3 -> seen at the
    # third and fourth samples (2 of 4); the bound must be exactly that (no grid slack).
    cells, times = line(4), [0.5, 1.0, 1.5, 2.0]
    free = [np.ones(4, dtype=bool)] * 4
    total, path = best_path(cells, (0.0, 0.0), times, rows(4, [3] * 4), free, 2.0, 1e9, 0.0)
    assert total == 2.0 and path[2:] == [3, 3]
    # Accelerating at 1 m/s² from rest it is at most 1.125 m out at 1.5 s and 2 m at 2 s:
    # cell 2 (which at full speed it would reach by 1 s, seen 3 of 4) only at the last.
    assert accelerating_reach(1.5, 2.0, 1.0) == pytest.approx(1.125)
    assert accelerating_reach(2.0, 2.0, 1.0) == pytest.approx(2.0)
    total, _ = best_path(cells, (0.0, 0.0), times, rows(4, [2] * 4), free, 2.0, 1e9, 0.0)
    assert total == 3.0
    total, _ = best_path(cells, (0.0, 0.0), times, rows(4, [2] * 4), free, 2.0, 1.0, 0.0)
    assert total == 1.0
    # A cell in the way that nobody may stand on: the base cannot pass (1 m per sample).
    blocked = [np.array([True, True, False, True])] * 4
    total, _ = best_path(cells, (0.0, 0.0), times, rows(4, [3] * 4), blocked, 2.0, 1e9, 0.0)
    assert total == 0.0


def test_the_bound_is_never_below_the_best_feasible_path() -> None:
    # Small random grids: every path a base of 1 m/s and 2 m/s² could drive between five
    # cells (exact motion, enumerated), against the relaxed search over the same cells.
    rng = np.random.default_rng(7)
    for _ in range(20):
        cells = rng.uniform(-1.5, 1.5, size=(5, 2))
        start = (float(cells[0, 0]), float(cells[0, 1]))
        times = [0.5, 1.0, 1.5, 2.0]
        values = [(rng.random(5) < 0.4).astype(float) for _ in times]
        free = [rng.random(5) < 0.9 for _ in times]
        free = [f | (np.arange(5) == 0) for f in free]
        speed, acceleration = 1.0, 2.0
        best = 0.0
        for path in itertools.product(range(5), repeat=len(times)):
            feasible = True
            previous, previous_t = np.asarray(start), 0.0
            for k, (cell, t) in enumerate(zip(path, times, strict=True)):
                here = cells[cell]
                if not free[k][cell]:
                    feasible = False
                if np.linalg.norm(here - start) > accelerating_reach(t, speed, acceleration):
                    feasible = False
                if np.linalg.norm(here - previous) > speed * (t - previous_t):
                    feasible = False
                previous, previous_t = here, t
            if feasible:
                best = max(best, sum(values[k][c] for k, c in enumerate(path)))
        bound, _ = best_path(cells, start, times, values, free, speed, acceleration, 0.1)
        assert bound >= best


class FakeSite:
    """What the bound's cheap tests read of a Site: the local camera model, the floor, the
    fingers, and rays against hand-made walls (a ray is blocked where it crosses x = wall_x
    between y_lo and y_hi)."""

    def __init__(self, walls: list[tuple[float, float, float, int]]) -> None:
        from types import SimpleNamespace

        from agents.worker_sim.camera import CameraModel

        self.renderers = {"local": SimpleNamespace(model=CameraModel())}
        self.floor_uid = 0
        self.walls = walls  # (x, y_lo, y_hi, segmentation value)

    def finger_segments(self) -> tuple[int, ...]:
        return (7 + (3 << 24),)

    def first_hits(self, starts: list, ends: list) -> list[int]:  # type: ignore[type-arg]
        out = []
        for a, b in zip(starts, ends, strict=True):
            hit = -1
            for x, y_lo, y_hi, value in self.walls:
                if (a[0] - x) * (b[0] - x) < 0:
                    t = (x - a[0]) / (b[0] - a[0])
                    y = a[1] + t * (b[1] - a[1])
                    if y_lo <= y <= y_hi:
                        hit = value
            out.append(hit)
        return out


def member(x: float, y: float) -> object:
    from types import SimpleNamespace

    return SimpleNamespace(position=(x, y, 0.1), size=(0.2, 0.2, 0.2), yaw=0.0)


def test_the_cheap_tests_turn_down_only_what_the_camera_cannot_show() -> None:
    from lab.eval.upper_bound import UpperBoundJudge

    judge = UpperBoundJudge(_local_config())
    judge.cells = np.array([(0.0, 0.0)])
    site = FakeSite([])
    # A member 2 m straight ahead is in the image and in range; 2 m behind, or 0.2 m ahead
    # (nearer than the 0.5 m range less its half-diagonal 0.14 m), it is not.
    assert judge._projects(site, 0, 0.0, [member(2.0, 0.0)])  # type: ignore[arg-type]
    assert not judge._projects(site, 0, 0.0, [member(-2.0, 0.0)])  # type: ignore[arg-type]
    assert not judge._projects(site, 0, 0.0, [member(0.2, 0.0)])  # type: ignore[arg-type]
    # 45° off the heading: outside the 58° field of view at heading 0, inside at 0.785.
    assert not judge._projects(site, 0, 0.0, [member(2.0, 2.0)])  # type: ignore[arg-type]
    assert judge._projects(site, 0, 0.785, [member(2.0, 2.0)])  # type: ignore[arg-type]


def test_a_member_hidden_at_every_ray_point_is_turned_down_one_point_seen_is_enough() -> None:
    from lab.eval.upper_bound import UpperBoundJudge

    judge = UpperBoundJudge(_local_config())
    judge.cells = np.array([(0.0, 0.0)])
    yaws = np.zeros((1, 1))
    passes = np.ones((1, 1), dtype=bool)
    target = [member(2.0, 0.0)]
    # A wall (body 5) across the whole line of sight at x = 1: hidden.
    wall = FakeSite([(1.0, -1.0, 1.0, 5)])
    assert not judge._unhidden(wall, yaws, passes, target, (9,), frozenset())[0, 0]  # type: ignore[arg-type]
    # A wall covering y ≤ 0.02 at x = 1 hides the centre and the −y points only: the ray to
    # the +y point (0.06 m off the line at the wall) gets through, so it may be seen.
    half = FakeSite([(1.0, -1.0, 0.02, 5)])
    assert judge._unhidden(half, yaws, passes, target, (9,), frozenset())[0, 0]  # type: ignore[arg-type]
    # The member itself, the floor, or a finger holding it never hide it.
    itself = FakeSite([(1.9, -1.0, 1.0, 9)])
    assert judge._unhidden(itself, yaws, passes, target, (9,), frozenset())[0, 0]  # type: ignore[arg-type]
    floor = FakeSite([(1.0, -1.0, 1.0, 0)])
    assert judge._unhidden(floor, yaws, passes, target, (9,), frozenset())[0, 0]  # type: ignore[arg-type]
    finger = 7 + (3 << 24)
    fingers = FakeSite([(1.0, -1.0, 1.0, finger)])
    held = frozenset({9})
    assert judge._unhidden(fingers, yaws, passes, target, (9,), held)[0, 0]  # type: ignore[arg-type]
    assert not judge._unhidden(fingers, yaws, passes, target, (9,), frozenset())[0, 0]  # type: ignore[arg-type]


def _local_config():  # type: ignore[no-untyped-def]
    from agents.local_view.config import LocalViewConfig

    return LocalViewConfig()
