"""Per-object histories, documents and the frame assessment (agents.situation.tracker)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.situation import (
    GestaltSample,
    Level,
    ObjectDocument,
    Situation,
    SituationConfig,
    SituationModel,
    SituationTracker,
    assess_frame,
    build_sentence,
)

T, A, C = Situation.TRANSPORTATION, Situation.AVOIDANCE, Situation.COLLISION


def sample(stamp: float, distance: float, *, cf: bool = False, e: float = 0.5) -> GestaltSample:
    return GestaltSample(
        stamp=stamp,
        robot_speed=0.3,
        distance=distance,
        common_fate=cf,
        continuity=0.0,
        relation_value=e,
    )


def test_a_carried_object_marks_every_object_of_the_frame() -> None:
    tracker = SituationTracker()
    docs = tracker.update(0.0, {1: sample(0.0, 0.35, cf=True), 2: sample(0.0, 1.0)})
    assert docs[1].tokens == ("robot_moving", "robot_carrying", "has")
    assert docs[2].tokens == ("robot_moving", "robot_carrying", "carrying_on_path_mid")


def test_a_pushed_object_does_not_make_the_robot_a_carrier() -> None:
    tracker = SituationTracker()
    pushed = GestaltSample(0.0, 0.3, 0.45, True, 0.0, 0.5, object_height=0.14)
    docs = tracker.update(0.0, {1: pushed, 2: sample(0.0, 1.0)})
    assert docs[1].tokens == ("robot_moving", "pushes")
    assert docs[2].tokens == ("robot_moving", "on_path_mid")


def test_documents_are_the_recent_sentences() -> None:
    config = SituationConfig(document_max_sentences=3)
    tracker = SituationTracker(config)
    sentences = []
    for k in range(12):
        stamp = k / 10
        docs = tracker.update(stamp, {5: sample(stamp, 1.5 - 0.3 * stamp)}, {5: "valve"})
        sentences.append(docs[5].sentence)
    assert docs[5].name == "valve"
    assert docs[5].tokens == tuple(t for s in sentences[-3:] for t in s.tokens)


def test_a_set_off_starts_a_document_and_a_stop_keeps_the_last_motion_for_a_while() -> None:
    config = SituationConfig(stop_memory_s=1.0, stop_memory_sentences=4)
    tracker = SituationTracker(config)
    docs: list[ObjectDocument] = []

    def at(stamp: float, speed: float) -> ObjectDocument:
        s = GestaltSample(stamp, speed, 1.0, False, 0.0, 0.5)
        docs.append(tracker.update(stamp, {1: s})[1])
        return docs[-1]

    for k in range(5):  # 0.0-0.4 s standing, 0.5-1.4 s moving
        at(k / 10, 0.0)
    for k in range(5, 15):
        at(k / 10, 0.3)
    # the set-off: a moving robot's document holds no standing word
    set_off = next(d for d in docs if d.sentence.robot_moving)
    assert set_off.tokens == set_off.sentence.tokens
    assert "robot_standing" not in docs[-1].tokens
    # the stop: once the sentence says standing, the last 4 moving sentences come first
    stamp = 1.5
    while at(stamp, 0.0).sentence.robot_moving:
        stamp = round(stamp + 0.1, 3)
    moved = [d for d in docs if d.sentence.robot_moving]
    memory = tuple(t for d in moved[-4:] for t in d.sentence.tokens)
    assert docs[-1].tokens == memory + docs[-1].sentence.tokens
    # up to stop_memory_s after the last motion it is still there; then standing words alone
    last_motion = moved[-1].sentence.stamp
    assert at(round(last_motion + 1.0, 3), 0.0).tokens[: len(memory)] == memory
    late = at(round(last_motion + 1.1, 3), 0.0)
    assert not any(d.sentence.tokens[0] in late.tokens for d in moved)  # no "robot_moving"


def test_document_window_in_sim_time() -> None:
    tracker = SituationTracker(SituationConfig(document_window_s=0.5))
    for stamp in (0.0, 0.1, 0.2, 0.8):  # a gap: the first three are more than 0.5 s old
        docs = tracker.update(stamp, {1: sample(stamp, 1.0)})
    assert docs[1].tokens == docs[1].sentence.tokens


def test_unnamed_objects_are_unknown() -> None:
    docs = SituationTracker().update(0.0, {3: sample(0.0, 1.0)}, {})
    assert docs[3].name == "unknown"


def test_objects_out_of_sight_are_forgotten() -> None:
    tracker = SituationTracker(SituationConfig(forget_after_s=2.0))
    tracker.update(0.0, {1: sample(0.0, 1.0), 2: sample(0.0, 1.0)})
    tracker.update(1.5, {2: sample(1.5, 1.0)})
    assert tracker.object_ids == (1, 2)
    tracker.update(2.5, {2: sample(2.5, 1.0)})
    assert tracker.object_ids == (2,)
    # A restarted simulator (clock back at 0) forgets what it saw before.
    tracker.update(0.0, {})
    assert tracker.object_ids == ()


def keyword_model() -> SituationModel:
    """Transportation on "has", avoidance on the off-path word, collision on "ttc_short"."""
    vocabulary = ["has", "steady_off_path_mid", "ttc_short"]
    return SituationModel(
        vocabulary=vocabulary,
        topic_word=np.full((3, 3), 0.1) + np.eye(3) * 100.0,
        alpha=[0.5, 0.5, 0.5],
        topics={T: 0, A: 1, C: 2},
        config=SituationConfig(),
    )


def document(object_id: int, tokens: list[str], e: float, name: str = "box") -> ObjectDocument:
    sentence = build_sentence([sample(1.0, 1.0)], name)
    return ObjectDocument(object_id, name, sentence, tuple(tokens), e)


def test_assess_frame_levels_warning_and_frame_theta() -> None:
    model = keyword_model()
    docs = {
        1: document(1, ["has"] * 10, e=0.75, name="pipe"),
        2: document(2, ["ttc_short"] * 10, e=0.6, name="unknown"),
        3: document(3, ["steady_off_path_mid"] * 10, e=0.1),
    }
    frame = assess_frame(model, docs, stamp=4.0, now=50.0, valid_for_s=0.5)
    assert frame.objects[1].level is Level.GREEN
    assert frame.objects[2].level is Level.RED
    assert frame.objects[3].level is Level.GREEN
    assert frame.warning.level is Level.RED
    assert [o.id for o in frame.warning.dangerous] == [2]
    assert frame.warning.dangerous[0].name == "unknown"
    assert frame.warning.sentence == docs[2].sentence.text
    assert frame.warning.expires_wall == 50.5 and frame.warning.stamp == 4.0
    assert frame.theta is not None
    assert frame.theta[C] == pytest.approx(
        (
            0.75 * frame.objects[1].theta[C]
            + 0.6 * frame.objects[2].theta[C]
            + 0.1 * frame.objects[3].theta[C]
        )
        / 1.45
    )
    # Weighted by ROI membership instead: the frame is the collision object's.
    roi = assess_frame(model, docs, stamp=4.0, now=50.0, weights={2: 1.0})
    assert roi.theta == frame.objects[2].theta
    entries = frame.entries()
    assert [e.id for e in entries] == [1, 2, 3]
    assert set(entries[0].theta) == {"transportation", "avoidance", "collision"}


def test_the_package_imports_without_zenoh_torch_or_gensim() -> None:
    # The wide view loads a model and infers without gensim; nothing pulls in the bus or torch.
    code = (
        "import sys, agents.situation; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('zenoh', 'torch', 'gensim')); "
        "assert not bad, bad"
    )
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60, cwd=root)
