"""`team eval all`: the README's table comes from the result, nulls and all."""

from __future__ import annotations

import argparse

import pytest

from lab import seeds
from lab.eval.all import bench_args, plan_all, report_table


def test_the_table_is_written_from_the_figures() -> None:
    result = {
        "classifier": {
            "top1": 0.9312,
            "top3": 0.97,
            "unknown_rejected": 0.81,
            "learned_rejected": 0.04,
        },
        "detector": {
            "mean_iou": 0.93,
            "map50": 0.99,
            "raw_mean_iou": 0.8,
            "raw_map50": 0.97,
            "robot_free_images": 20,
            "n_images": 100,
        },
        "roi": {"P": 0.8, "P_by_annotator": {"near": 0.9, "task": 0.8, "plan": 0.7}},
        "situation": {"transportation": {"CR": 0.9, "AP": 0.8}, "collision": None},
        "viewpoint": {"roi_source": "wide", "local": {"visible_all_frac": 0.5}},
        "monitors": {
            "roi_source": "wide",
            "monitors": {
                "1": {"covered_frac": 0.7, "main_visible_all_frac": 0.7},
                "2": {"covered_frac": 0.85, "main_visible_all_frac": 0.72},
                "3": {
                    "covered_frac": 0.98,
                    "main_visible_all_frac": 0.75,
                    "min_monitor_distance_m": 1.5,
                },
            },
        },
        "task": {"mode_accuracy": {"all": 0.9}, "manipulation_seen_frac": 0.6},
        "end_to_end": {"value": None, "reason": "failed: RuntimeError: no warning"},
        "wall_s": {"total": 1800.0},
    }
    table = report_table(result)
    assert "| classifier top-1 / top-3 (missed objects count as errors) | 0.931 / 0.970 |" in table
    assert "0.80 (0.90 / 0.80 / 0.70)" in table
    assert "20 of 100 images robot-free" in table
    assert "0.90 / — / —" in table  # CR: transportation measured, the rest not
    assert "| 0.70 / 0.85 / 0.98 |" in table  # covered by at least one, N = 1, 2, 3
    assert "0.70 / 0.72 / 0.75; 1.50 m" in table
    assert "| task mode right (transitions within 0.5 s) | 0.90 |" in table
    assert "0.60 (— / —)" in table  # the baselines not in this result
    assert "- `end_to_end`: failed: RuntimeError: no warning" in table
    assert "30 min" in table


def test_every_part_plays_eval_episodes() -> None:
    args = argparse.Namespace(seed=None, quick=False, scenario=None, episodes=None, purpose="eval")
    numbers = plan_all(args)["eval"]
    assert numbers and all(n in seeds.EVAL for n in numbers)


def test_bench_arguments_are_the_clis() -> None:
    bus = bench_args("bus", samples=5)
    assert (bus.samples, bus.repeat, bus.security, bus.no_shm) == (5, 3, "off", False)
    assert bench_args("wide").objects == [5, 20, 50]
    with pytest.raises(AttributeError, match="no option 'sample'"):
        bench_args("bus", sample=5)
