"""dora-rs receiver node: reads each frame as a numpy array, writes one JSON line of
[seq, latency_s] to RESULT_PATH when it has them all (or its input closes)."""

import json
import os
import time

from dora import Node  # type: ignore[import-not-found, unused-ignore]

total = int(os.environ["FRAMES"])
rows = []
node = Node()
for event in node:
    if event["type"] != "INPUT":
        if event["type"] == "STOP":
            break
        continue
    frame = event["value"].to_numpy()  # the receiving side of the comparison
    now = time.time()
    rows.append(
        [
            int(event["metadata"]["seq"]),
            now - float(event["metadata"]["sent_wall"]),
            int(frame.size),
        ]
    )
    if len(rows) >= total:
        break
with open(os.environ["RESULT_PATH"], "w") as out:
    json.dump(rows, out)
