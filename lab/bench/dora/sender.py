"""dora-rs sender node: a numpy buffer of an RGB-D frame's size per timer tick, its send time
in the metadata. Runs in the comparison's own venv (dora-rs 1.1.0), never in the project's."""

import os
import time

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, import-not-found, unused-ignore]
from dora import Node  # type: ignore[import-not-found, unused-ignore]

size = int(os.environ["FRAME_BYTES"])
total = int(os.environ["FRAMES"])
frames = [np.random.default_rng(i).integers(0, 255, size, dtype=np.uint8) for i in range(4)]
node = Node()
sent = 0
for event in node:
    if event["type"] != "INPUT":
        continue
    if sent >= total:
        break
    node.send_output("frame", pa.array(frames[sent % 4]), {"sent_wall": time.time(), "seq": sent})
    sent += 1
