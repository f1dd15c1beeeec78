"""`team bench local`: the scenes it times are the scenarios' own, and the figures are real."""

from __future__ import annotations

import pytest

from agents.local_view.config import LocalViewConfig
from lab.bench.local import INSTANTS_S, bench, scenes


def test_the_scenes_are_the_reference_roi_of_the_scenario() -> None:
    pytest.importorskip("pybullet")
    found = scenes("transportation", LocalViewConfig())
    assert 1 <= len(found) <= len(INSTANTS_S)
    for scene in found:
        assert scene.members and scene.robot is not None
        ids = {m.id for m in scene.members}
        assert not ids & {o.id for o in scene.others}
        assert {o.id for o in scene.watch} <= {o.id for o in scene.others}


def test_bench_times_a_choice_and_a_motion_step() -> None:
    pytest.importorskip("pybullet")
    result = bench(repeat=3, scenarios=("avoidance",))
    assert result["scenes"] >= 1
    assert result["choice_median_ms"] > 0.0 and result["motion_step_median_ms"] > 0.0
    assert result["choice_p90_ms"] >= result["choice_median_ms"]
    assert result["tick_budget_ms"] == 50.0
