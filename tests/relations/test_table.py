"""The vectorised relations agree with the scalar ones, and are fast enough for a frame."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from agents.relations import (
    RelationParams,
    common_fate,
    common_fate_array,
    continuity,
    continuity_array,
    geometric_relation,
    geometric_relation_array,
    proximity,
    proximity_array,
    relation_value,
    relation_value_array,
    relations_for_objects,
)

coordinate = st.floats(-10.0, 10.0, allow_nan=False, width=64)
speed_component = st.floats(-2.0, 2.0, allow_nan=False, width=64)
robot_xy = st.tuples(coordinate, coordinate)
robot_v = st.one_of(
    st.tuples(speed_component, speed_component),
    # Standing and around v_min, where the branches switch.
    st.sampled_from([(0.0, 0.0), (0.04, 0.0), (0.05, 0.0), (0.0, -0.0500001), (0.03, 0.04)]),
)


def objects(n_min: int = 0, n_max: int = 50) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(
        np.float64,
        st.tuples(st.integers(n_min, n_max), st.just(2)),
        elements=st.floats(-10.0, 10.0, allow_nan=False, width=64),
    )


@given(robot_xy, robot_v, objects(), st.data())
def test_vector_equals_scalar(
    robot: tuple[float, float], v: tuple[float, float], xy: np.ndarray, data: st.DataObject
) -> None:
    n = xy.shape[0]
    # Object velocities near the robot's, so that common fate is sometimes true.
    jitter = data.draw(
        hnp.arrays(np.float64, (n, 2), elements=st.floats(-0.2, 0.2, allow_nan=False))
    )
    object_v = np.asarray(v) + jitter
    # Put a few objects exactly on the robot and exactly ahead of it: the edge cases.
    if n >= 2:
        xy[0] = robot
        xy[1] = (robot[0] + 2.0 * v[0], robot[1] + 2.0 * v[1])
    e_s = data.draw(hnp.arrays(np.float64, (n,), elements=st.floats(0.0, 1.0)))
    table = relations_for_objects(robot, v, xy, object_v, None, e_s)

    for i in range(n):
        cf = common_fate(v, object_v[i])
        d = math.sqrt((xy[i, 0] - robot[0]) ** 2 + (xy[i, 1] - robot[1]) ** 2)
        D = proximity(d)
        Phi = continuity(robot, v, xy[i])
        e_g = geometric_relation(cf, D, Phi)
        assert bool(table.cf[i]) is cf
        assert table.D[i] == pytest.approx(D, rel=1e-12, abs=1e-15)
        assert table.phi[i] == pytest.approx(Phi, abs=1e-9)
        assert table.e_g[i] == pytest.approx(e_g, rel=1e-9, abs=1e-12)
        assert table.e[i] == pytest.approx(relation_value(e_g, e_s[i]), rel=1e-9, abs=1e-12)
    assert len(table) == n


@given(robot_xy, robot_v, objects(1))
def test_continuity_array_equals_scalar(
    robot: tuple[float, float], v: tuple[float, float], xy: np.ndarray
) -> None:
    got = continuity_array(robot, v, xy)
    expected = [continuity(robot, v, point) for point in xy]
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-9)


@given(robot_v, objects(1))
def test_common_fate_array_equals_scalar(v: tuple[float, float], object_v: np.ndarray) -> None:
    object_v = object_v / 5.0  # ±2 m/s, the scale of the robot's speed
    got = common_fate_array(v, object_v)
    assert got.tolist() == [common_fate(v, ov) for ov in object_v]


@given(hnp.arrays(np.float64, st.integers(0, 50), elements=st.floats(0.0, 20.0)))
def test_proximity_array_equals_scalar_and_grows(distances: np.ndarray) -> None:
    got = proximity_array(distances)
    np.testing.assert_array_equal(got, [proximity(float(d)) for d in distances])
    order = np.argsort(distances, kind="stable")
    assert (np.diff(got[order]) >= 0.0).all()


@given(
    hnp.arrays(np.bool_, 8),
    hnp.arrays(np.float64, 8, elements=st.floats(0.0, 16.0)),
    hnp.arrays(np.float64, 8, elements=st.floats(0.0, 4.0)),
    hnp.arrays(np.float64, 8, elements=st.floats(0.0, 1.0)),
)
def test_combination_arrays_equal_scalar_and_stay_in_range(
    cf: np.ndarray, D: np.ndarray, Phi: np.ndarray, e_s: np.ndarray
) -> None:
    e_g = geometric_relation_array(cf, D, Phi)
    e = relation_value_array(e_g, e_s)
    for i in range(8):
        expected = geometric_relation(bool(cf[i]), float(D[i]), float(Phi[i]))
        assert e_g[i] == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert ((e_g > 0.0) & (e_g <= 1.0)).all()
    assert ((e >= 0.0) & (e <= 1.0)).all()


@given(robot_xy, robot_v, objects())
def test_table_values_in_range(
    robot: tuple[float, float], v: tuple[float, float], xy: np.ndarray
) -> None:
    n = xy.shape[0]
    table = relations_for_objects(robot, v, xy, np.zeros((n, 2)), None, np.full(n, 0.5))
    assert ((table.D >= 0.0) & np.isfinite(table.D)).all()
    assert ((table.phi >= 0.0) & (table.phi <= 4.0)).all()
    assert ((table.e_g >= 0.0) & (table.e_g <= 1.0)).all()
    assert ((table.e >= 0.0) & (table.e <= 1.0)).all()


def test_table_hand_worked_frame() -> None:
    # Robot at the origin heading +x at 0.5 m/s. Objects:
    #   0 (1.75, 0), standing: D = (1.75/1.75)² = 1, Φ = 0 → E_g = exp(−0.7) = 0.4966
    #   1 (−1, 0), standing: behind, D = (1/1.75)² = 0.3265, Φ = 4 → exp(−(0.2286 + 1.2))
    #   2 (0.3, 0.1), latched CF (carried) → E_g = 1 whatever D and Φ
    # E_s = (0.2, 0, 0.8) → E = 0.75 E_g + 0.25 E_s.
    xy = np.array([[1.75, 0.0], [-1.0, 0.0], [0.3, 0.1]])
    table = relations_for_objects(
        (0.0, 0.0),
        (0.5, 0.0),
        xy,
        np.zeros((3, 2)),
        np.array([False, False, True]),
        np.array([0.2, 0.0, 0.8]),
    )
    D1 = (1.0 / 1.75) ** 2
    np.testing.assert_allclose(table.D, [1.0, D1, (0.3**2 + 0.1**2) / 1.75**2])
    np.testing.assert_allclose(table.phi[:2], [0.0, 4.0])
    e_g = [math.exp(-0.7), math.exp(-(0.7 * D1 + 0.3 * 4.0)), 1.0]
    np.testing.assert_allclose(table.e_g, e_g)
    np.testing.assert_allclose(table.e, 0.75 * np.array(e_g) + 0.25 * np.array([0.2, 0.0, 0.8]))
    assert table.cf.tolist() == [False, False, True]


def test_table_accepts_no_objects() -> None:
    table = relations_for_objects((0.0, 0.0), (0.5, 0.0), np.empty((0, 2)), [], None, [])
    assert len(table) == 0


def test_table_rejects_bad_shapes_and_values() -> None:
    xy = np.zeros((3, 2))
    with pytest.raises(ValueError, match="object_xy"):
        relations_for_objects((0.0, 0.0), (0.5, 0.0), np.zeros((3, 3)), xy, None, np.zeros(3))
    with pytest.raises(ValueError, match="e_s"):
        relations_for_objects((0.0, 0.0), (0.5, 0.0), xy, xy, None, np.zeros(2))
    with pytest.raises(ValueError, match="common_fate"):
        relations_for_objects((0.0, 0.0), (0.5, 0.0), xy, xy, [True], np.zeros(3))
    bad = xy.copy()
    bad[1, 0] = math.nan
    with pytest.raises(ValueError, match="finite"):
        relations_for_objects((0.0, 0.0), (0.5, 0.0), bad, xy, None, np.zeros(3))


def test_params_reach_every_factor() -> None:
    # d_max = 7 → R_d = 3.5: an object at 1.75 m has D = 0.25 instead of 1; δ = 0.5 lets a
    # 40 % slower object share the robot's fate; λ = 1 drops E_s from E.
    params = RelationParams(d_max=7.0, delta=0.5, lam=1.0)
    table = relations_for_objects(
        (0.0, 0.0), (0.5, 0.0), [[1.75, 0.0]], [[0.3, 0.0]], None, [1.0], params
    )
    assert table.D[0] == pytest.approx(0.25)
    assert table.cf[0]
    assert table.e[0] == pytest.approx(1.0)


def test_fifty_objects_fit_the_frame_budget() -> None:
    # DESIGN §9: a whole frame in 33 ms; the relations must be a small slice of it. Measured
    # about 50 µs here; the bound is loose so that a loaded machine does not fail it.
    rng = np.random.default_rng(7)
    xy, v, e_s = rng.uniform(-2, 2, (50, 2)), rng.normal(0, 0.2, (50, 2)), rng.uniform(0, 1, 50)
    timings = []
    for _ in range(50):
        started = time.perf_counter()
        relations_for_objects((0.0, 0.0), (0.3, 0.1), xy, v, None, e_s)
        timings.append(time.perf_counter() - started)
    assert float(np.median(timings)) < 2e-3
