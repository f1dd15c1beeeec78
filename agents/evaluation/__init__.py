"""In-process evaluation and training harness: scripted episodes through the agents' code.

`EpisodeRun` plays a scenario on the simulator's Site, headless and as fast as it goes, and
feeds each wide-camera frame to the wide view's own pipeline (`build_pipeline`); the ground
truth rides along in each FrameRecord for scoring and never reaches the pipeline.
`team train situation`, `team eval situation` and `team eval roi` (team/tasks.py) are
`situation.train_situation`, `situation.eval_situation` and `roi.eval_roi`. Each prints one
JSON object on stdout; progress goes to stderr.
"""

from agents.evaluation.association import associate, associate_tracks, visible_objects
from agents.evaluation.episodes import (
    EpisodeRun,
    EpisodeStats,
    FrameRecord,
    pipeline_factory,
    wide_view_config,
)
from agents.evaluation.roi import FACTOR_SUBSETS, roi_agreement, subset_key

__all__ = [
    "FACTOR_SUBSETS",
    "EpisodeRun",
    "EpisodeStats",
    "FrameRecord",
    "associate",
    "associate_tracks",
    "pipeline_factory",
    "roi_agreement",
    "subset_key",
    "visible_objects",
    "wide_view_config",
]
