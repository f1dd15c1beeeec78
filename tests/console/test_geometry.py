"""Projection into a camera and the E chart's layout, on numbers worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.console import geometry
from tests.console.synthetic import look_at

K = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]])


def test_projection_through_a_camera_at_the_origin() -> None:
    # Identity pose: camera axes are world axes. (0.1, 0.2, 1) -> u = 100*0.1 + 50 = 60,
    # v = 100*0.2 + 40 = 60, z = 1; a point behind (z = -1) keeps its negative depth.
    out = geometry.project(K, np.eye(4), np.array([[0.1, 0.2, 1.0], [0.0, 0.0, -1.0]]))
    np.testing.assert_allclose(out[0], [60.0, 60.0, 1.0])
    assert out[1, 2] == pytest.approx(-1.0)


def test_a_box_straight_ahead_projects_around_the_principal_point() -> None:
    # A 0.2 m cube 2 m ahead: corners at depth 1.9..2.1, x, y = ±0.1, so u spans
    # 50 ± 100*0.1/1.9 = 44.74..55.26 (the near face is the widest), likewise v around 40.
    box = geometry.box_in_image(K, np.eye(4), (0.0, 0.0, 2.0), (0.2, 0.2, 0.2), 100, 80)
    assert box is not None
    assert box == pytest.approx((50 - 10 / 1.9, 40 - 10 / 1.9, 50 + 10 / 1.9, 40 + 10 / 1.9))


def test_boxes_behind_or_outside_the_camera_are_not_drawn() -> None:
    assert geometry.box_in_image(K, np.eye(4), (0.0, 0.0, -2.0), (0.2, 0.2, 0.2), 100, 80) is None
    assert geometry.box_in_image(K, np.eye(4), (5.0, 0.0, 1.0), (0.2, 0.2, 0.2), 100, 80) is None


def test_a_box_partly_outside_is_clipped_to_the_image() -> None:
    box = geometry.box_in_image(K, np.eye(4), (0.5, 0.0, 1.0), (0.2, 0.2, 0.2), 100, 80)
    assert box is not None and box[2] == 100.0 and box[0] < 100.0


@given(x=st.floats(1.0, 3.0), y=st.floats(-1.0, 1.0), height=st.floats(1.0, 3.0))
def test_the_point_a_camera_looks_at_lands_on_its_principal_point(
    x: float, y: float, height: float
) -> None:
    pose = look_at((0.0, 0.0, height), (x, y, 0.0))
    u, v, z = geometry.project(K, pose, np.array([[x, y, 0.0]]))[0]
    assert (u, v) == pytest.approx((50.0, 40.0), abs=1e-6)
    assert z == pytest.approx(math.hypot(x, y, height))


def test_heading_arrow_points_along_the_yaw() -> None:
    origin, vector = geometry.heading((1.0, 2.0, math.pi / 2), 0.5)
    assert origin == (1.0, 2.0, 0.0)
    assert vector == pytest.approx((0.0, 0.5, 0.0))


def test_chart_bars_grow_upwards_with_e_and_the_threshold_crosses_them() -> None:
    # Pitch 12, bar 9: bar i spans x = 12 i + 1.5 .. 12 i + 10.5; height E * 100 drawn up
    # (negative y, rerun's 2-D views grow y downwards). Values outside [0, 1] are clipped.
    layout = geometry.chart_layout([0.2, 1.0, 1.5], threshold=0.5)
    assert layout.bars[0] == pytest.approx((1.5, -20.0, 10.5, 0.0))
    assert layout.bars[1] == pytest.approx((13.5, -100.0, 22.5, 0.0))
    assert layout.bars[2][1] == pytest.approx(-100.0)
    assert layout.width == 36.0
    assert layout.threshold == [(-2.0, -50.0), (38.0, -50.0)]
    assert [line[0][1] for line in geometry.chart_grid(layout.width)] == [0.0, -50.0, -100.0]


def test_an_empty_chart_still_has_a_threshold_line() -> None:
    layout = geometry.chart_layout([], threshold=0.0)
    assert layout.bars == [] and layout.width == geometry.BAR_PITCH
