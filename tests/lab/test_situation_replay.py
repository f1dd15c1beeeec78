"""Recorded situation episodes (lab.eval.situation_replay): the file round trip and bad files."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.situation import Situation, SituationConfig
from lab.eval.situation_replay import (
    EpisodeRecording,
    RecordedFrame,
    load_recording,
    replay,
    save_recording,
)
from team.messages import (
    NameProbability,
    RelationEntry,
    Relations,
    RobotTrack,
    TrackedObject,
    WideObjects,
)


def _frame(index: int, stamp: float, robot_x: float) -> RecordedFrame:
    box = TrackedObject(
        id=7,
        names=[NameProbability("unknown", 1.0)],
        position=(1.5, 0.0, 0.1),
        velocity=(0.0, 0.0, 0.0),
        size=(0.2, 0.2, 0.2),
        box=(0.0, 0.0, 5.0, 5.0),
    )
    robot = RobotTrack((robot_x, 0.0, 0.2), (0.3, 0.0, 0.0), (0.0, 0.0, 9.0, 9.0), 0.9)
    relation = RelationEntry(7, "unknown", False, 0.5, 0.0, 0.7, 0.0, 0.5)
    return RecordedFrame(
        index=index,
        stamp=stamp,
        objects=WideObjects(stamp, index + 1, [box], robot),
        relations=Relations(stamp, index + 1, 0.4, [relation]),
        roi=frozenset({7}),
        truth_of_track={7: 1},
    )


def test_a_recording_comes_back_as_it_was_saved(tmp_path: Path) -> None:
    recording = EpisodeRecording(
        scenario="collision",
        episode=10000,
        situation=Situation.COLLISION,
        target_id=1,
        object_names={1: "crate"},
        first_contact={1: 3.6},
        motion_started=0.6,
        frames=[
            _frame(0, 0.0, 0.0),
            RecordedFrame(1, 1 / 15, None, None, frozenset(), {}),  # a rejected frame
            _frame(2, 2 / 15, 0.02),
        ],
        fingerprint="abc",
    )
    loaded = load_recording(save_recording(recording, tmp_path))
    assert loaded == recording
    # replayed without a model: documents, no θ; the rejected frame has no objects
    frames = replay(loaded, SituationConfig())
    assert [len(f.objects) for f in frames] == [1, 0, 1]
    assert frames[2].objects[0].truth_id == 1 and frames[2].theta is None
    # the robot drives at 0.3 m/s straight at the box (tracked velocities): approaching
    assert frames[2].objects[0].document.sentence.closing_speed == pytest.approx(0.3)


def test_a_file_that_is_no_recording_is_refused_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "collision-1.msgpack"
    path.write_bytes(b"\x93not a recording")
    with pytest.raises(ValueError, match="collision-1.msgpack: not a situation recording"):
        load_recording(path)
