"""`team tune roi --grid`: the grid's parsing, and a replay that scores what the live run did."""

from __future__ import annotations

import pytest

from lab.eval.roi_tune import parse_grid


def test_the_grid_is_every_combination_of_toml_values() -> None:
    points = parse_grid(["relations.near_margin=0.4,0.5", "stay_threshold=0.3"])
    assert points == [
        {"near_margin": 0.4, "stay_threshold": 0.3},
        {"near_margin": 0.5, "stay_threshold": 0.3},
    ]
    assert parse_grid(["model='paper'"]) == [{"model": "paper"}]


@pytest.mark.parametrize("item", ["near_margin", "no_such_field=1", "near_margin=0.4,@"])
def test_a_bad_grid_item_is_one_clear_error(item: str) -> None:
    with pytest.raises(ValueError, match="--grid"):
        parse_grid([item])


@pytest.mark.slow
def test_a_replay_of_the_perceived_tracks_scores_what_the_live_run_scored() -> None:
    # The same short tune episode, live (`team tune roi`'s own episode scoring) and perceived
    # once then replayed with the team file's settings: the same frames, the same ROI, P.
    from lab import seeds
    from lab.episodes import team_setup
    from lab.eval.roi import RoiJob, roi_episode, score_frames
    from lab.eval.roi_tune import PerceiveJob, perceive_episode, replay

    setup = team_setup(None)
    episode = seeds.TUNE.episodes(1)[0]
    live = roi_episode(RoiJob("collision", episode, setup.wide, 4.0, ablation=False, setup=setup))
    perceived = perceive_episode(PerceiveJob("collision", episode, setup.wide, setup, 4.0))
    pipeline, records = replay(perceived, setup.wide.relations)
    again = score_frames(pipeline, records, "collision", episode)
    assert live.frames == again.frames > 0
    assert live.full.P_by_annotator() == again.full.P_by_annotator()
    assert live.changes.changes == again.changes.changes
    assert live.paper.P == again.paper.P
