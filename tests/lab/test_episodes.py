"""A short scripted episode through the runner, with the wide view's real pipeline code.

The networks are untrained (tiny, written to a temporary model directory): this checks the
runner's plumbing, not perception's scores. The pipeline is the agent's own, built by
`build_pipeline`; a spy on its perception step checks that it is given RgbdFrames only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from agents.situation import SituationConfig
from agents.wide_view.config import WideViewConfig
from lab.episodes import EpisodeRun, pipeline_factory
from team.messages import RgbdFrame


def untrained_models(directory: Path) -> Path:
    from agents.perception.classifier import CROP, ROBOT_PART, ObjectClassifierNet
    from agents.perception.detector import INPUT_H, INPUT_W, STRIDE, RobotDetectorNet
    from agents.perception.weights import save_model
    from agents.worker_sim.catalog import LEARNED_CLASSES

    classes = list(LEARNED_CLASSES)
    card = {
        "classes": classes,
        "internal_classes": [ROBOT_PART],
        "architecture": {"crop": CROP, "width": 8},
    }
    save_model(directory, "classifier", ObjectClassifierNet(len(classes) + 1, width=8), card)
    arch = {"width": 8, "input_w": INPUT_W, "input_h": INPUT_H, "stride": STRIDE}
    save_model(directory, "detector", RobotDetectorNet(width=8), {"architecture": arch})
    return directory


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return untrained_models(tmp_path_factory.mktemp("models"))


class FramesOnly:
    """Wraps the pipeline's perception: fails if anything but an RgbdFrame comes in."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.frames = 0

    def step(self, frame: Any, teammates: Any = ()) -> Any:
        assert type(frame) is RgbdFrame
        self.frames += 1
        return self.inner.step(frame, teammates)


@pytest.mark.slow  # about 15 s: WordNet and torch load, 30 frames rendered and perceived
def test_a_short_collision_episode_streams_frames_with_truth(model_dir: Path) -> None:
    make = pipeline_factory(WideViewConfig(model_dir=str(model_dir)), situation=SituationConfig())
    pipeline = make()
    spy = FramesOnly(pipeline.perception)
    pipeline.perception = spy
    run = EpisodeRun("collision", 20_000, pipeline, time_limit_s=2.0)
    records = list(run)
    # 2 s of sim time at the wide camera's 15 Hz.
    assert 29 <= len(records) <= 31
    assert spy.frames == len(records) - run.stats.rejected
    assert [r.index for r in records] == list(range(len(records)))
    assert [r.frame.seq for r in records] == list(range(1, len(records) + 1))
    for r in records:
        assert r.truth.stamp == r.frame.stamp
        assert r.truth.scenario == "collision" and r.truth.episode == 20_000
        assert r.frame.rgb.shape == (240, 320, 3) and r.frame.depth.shape == (240, 320)
    stamps = [r.frame.stamp for r in records]
    assert stamps == sorted(stamps) and stamps[-1] <= 2.0 + 1e-6
    stats = run.stats
    assert stats.frames == len(records) and 1.9 <= stats.sim_s <= 2.0 + 1e-6
    assert not stats.success  # cut short before the crate is reached
    assert stats.wall_s > 0 and stats.render_s > 0
