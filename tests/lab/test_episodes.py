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
    records = list(run.frames())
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


def test_the_loop_runs_the_local_view_at_the_team_files_rate() -> None:
    """One second of an episode, the local view at 20 Hz (the team file's default) on the
    reference proposal: 20 ticks against 30 control steps, the local camera at 15 Hz, and
    what the team file says for the site (depth noise 1, as `team up` runs)."""
    from agents.local_view.core import LocalViewCore
    from lab.episodes import TeamSetup

    setup = TeamSetup.load(None, ["agents.local_view.settings.own_perception=false"])
    assert setup.local.rate_hz == 20.0 and setup.site.cameras["wide"].model.depth_noise == 1.0
    core = LocalViewCore(setup.local, None)
    run = EpisodeRun(
        "avoidance", 20_000, setup=setup, local=core, proposal="reference", time_limit_s=1.0
    )
    ticks = list(run)
    assert len(ticks) == 30  # the control rate
    assert sum(t.local_tick is not None for t in ticks) == 20
    assert 14 <= sum(t.local_image is not None for t in ticks) <= 16
    assert all(set(t.truth.reference_panel) == {"near", "task", "plan"} for t in ticks if t.truth)
    assert all(t.wide is None for t in ticks)  # no wide pipeline: no wide view's records
