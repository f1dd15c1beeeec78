"""Record and replay the team's key space in MCAP (`team record`, `team replay`).

A tool beside `team up`, not offline lab code: the recorder is an agent of the team
(`team up --record-bus FILE.mcap`), and a replay feeds the live agents unchanged.
Nothing here imports torch, pybullet or rerun.
"""

from team.recording.mcap_file import (
    ChannelInfo,
    RecordedSample,
    Recording,
    RecordingError,
    RecordingWriter,
    open_recording,
)

__all__ = [
    "ChannelInfo",
    "RecordedSample",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "open_recording",
]
