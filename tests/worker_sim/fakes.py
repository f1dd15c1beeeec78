"""A stand-in for the wide view in the simulator's lock-step test. Not product code.

SlowWide takes `delay_s` of wall time over each wide frame, then publishes
P/wide/objects with that frame's seq: the acknowledgement lock-step waits for.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from team import keys
from team.agent import Agent
from team.messages import WideObjects


@dataclass(frozen=True, slots=True)
class SlowWideConfig:
    # Wall seconds spent on each frame before answering it.
    delay_s: float = 0.25


class SlowWide(Agent[SlowWideConfig]):
    Config = SlowWideConfig

    def setup(self) -> None:
        self.frames = self.bus.subscribe(keys.CAM_WIDE, mode="latest")
        self.pub = self.bus.publisher(keys.WIDE_OBJECTS)

    def step(self) -> None:
        frame = self.frames.take()
        if frame is None:
            return
        time.sleep(self.config.delay_s)
        self.pub.put(WideObjects(stamp=frame.stamp, frame_seq=frame.seq, objects=[], robot=None))
