"""Situations and danger warnings from gestalt time series (DESIGN §6).

Pure algorithms: numpy, scipy and (for training only) gensim. Never Zenoh, torch or a clock
read: sim time comes in the samples, wall time as a parameter. The wide view runs
SituationTracker → assess_frame each frame with a SituationModel loaded from disk; the operator
and the console run a WarningMonitor over the warnings they receive; `team train situation`
calls train_situation_model; `team eval` uses the scores.
"""

from agents.situation.config import SituationConfig
from agents.situation.danger import (
    DEFAULT_VALID_FOR_S,
    RED_THRESHOLD,
    YELLOW_THRESHOLD,
    WarningMonitor,
    danger_level,
    frame_warning,
    stale_warning,
    worst_level,
)
from agents.situation.labels import SITUATIONS, Level, Situation
from agents.situation.model import (
    SituationModel,
    SituationModelError,
    TopicTieError,
    tie_topics,
    train_situation_model,
)
from agents.situation.scores import (
    collision_lead_time,
    frame_theta,
    red_fraction,
    situation_scores,
    warned_fraction,
)
from agents.situation.sentence import VOCABULARY, Sentence, Trend, build_sentence
from agents.situation.series import GestaltSample, SeriesWindow, distance_from_proximity
from agents.situation.tracker import (
    FrameAssessment,
    ObjectDocument,
    ObjectSituation,
    SituationTracker,
    assess_frame,
    document_tokens,
)

__all__ = [
    "DEFAULT_VALID_FOR_S",
    "RED_THRESHOLD",
    "SITUATIONS",
    "VOCABULARY",
    "YELLOW_THRESHOLD",
    "FrameAssessment",
    "GestaltSample",
    "Level",
    "ObjectDocument",
    "ObjectSituation",
    "SeriesWindow",
    "Sentence",
    "Situation",
    "SituationConfig",
    "SituationModel",
    "SituationModelError",
    "SituationTracker",
    "TopicTieError",
    "Trend",
    "WarningMonitor",
    "assess_frame",
    "build_sentence",
    "collision_lead_time",
    "danger_level",
    "distance_from_proximity",
    "document_tokens",
    "frame_theta",
    "frame_warning",
    "stale_warning",
    "red_fraction",
    "situation_scores",
    "tie_topics",
    "train_situation_model",
    "warned_fraction",
    "worst_level",
]
