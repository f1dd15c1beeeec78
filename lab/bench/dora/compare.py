"""RGB-D frames over the team's bus beside dora-rs 1.1.0 python nodes, in the same run.

`python -m lab.bench.dora.compare [--samples N] [--repeat R]` (from the project's venv) sets
up dora-rs 1.1.0 in a venv of its own (~/.cache/gestalt-team/dora-rs-1.1.0, from PyPI; the
project never depends on it), then, per repetition and frame size, runs a dora dataflow
(`dora run`: a sender that sends a numpy buffer of the frame's size every PACING_S, a
receiver that reads it as an array) and `team bench bus`'s frame cases (raw zenoh shared
memory, the typed bus through Zenoh's shared memory, and through the one-copy ring)
one after the other, so all meet the same load. Latency is one-way, wall clock to wall
clock, as in `team bench bus`. One JSON object on stdout: the p50s of each, the medians
over repetitions, and the typed bus over dora.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from lab.bench.bus import PACING_S, WARMUP, bench_bus

DORA_VERSION = "1.1.0"
HERE = Path(__file__).resolve().parent
VENV = Path.home() / ".cache" / "gestalt-team" / f"dora-rs-{DORA_VERSION}"
CASES = {"rgbd_320x240": 320 * 240 * 3 + 320 * 240 * 4, "rgbd_640x480": 640 * 480 * 7}


def dora_venv() -> Path:
    """The comparison's own venv with dora-rs, its CLI, numpy and pyarrow (made once)."""
    dora = VENV / "bin" / "dora"
    if not dora.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        pip = [str(VENV / "bin" / "python"), "-m", "pip", "install", "-q"]
        subprocess.run(
            [*pip, f"dora-rs=={DORA_VERSION}", f"dora-rs-cli=={DORA_VERSION}", "numpy", "pyarrow"],
            check=True,
        )
    return VENV


def _dataflow(directory: Path, frame_bytes: int, frames: int, result: Path) -> Path:
    python = str(VENV / "bin" / "python")
    env = {"FRAME_BYTES": str(frame_bytes), "FRAMES": str(frames), "RESULT_PATH": str(result)}
    period_ms = max(1, round(PACING_S * 2 * 1000))  # the bus bench's gap between typed frames
    flow = {
        "nodes": [
            {
                "id": "sender",
                "path": python,
                "args": str(HERE / "sender.py"),
                "inputs": {"tick": f"dora/timer/millis/{period_ms}"},
                "outputs": ["frame"],
                "env": env,
            },
            {
                "id": "receiver",
                "path": python,
                "args": str(HERE / "receiver.py"),
                "inputs": {"frame": "sender/frame"},
                "env": env,
            },
        ]
    }
    path = directory / "dataflow.yml"
    path.write_text(json.dumps(flow))  # JSON is YAML
    return path


def run_dora(frame_bytes: int, samples: int) -> dict[str, Any]:
    """One dataflow run; p50/p99 of the frames after the warm-up."""
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        result = directory / "result.json"
        frames = WARMUP + samples
        flow = _dataflow(directory, frame_bytes, frames, result)
        env = dict(os.environ, PATH=f"{VENV / 'bin'}:{os.environ.get('PATH', '')}")
        subprocess.run(
            [str(VENV / "bin" / "dora"), "run", str(flow)],
            cwd=directory,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            timeout=300,
            check=False,
        )
        rows = json.loads(result.read_text()) if result.exists() else []
    latencies = sorted(lat for seq, lat, _ in rows if seq >= WARMUP)
    if not latencies:
        return {"received": len(rows)}
    return {
        "received": len(rows),
        "p50_us": round(statistics.median(latencies) * 1e6, 1),
        "p99_us": round(latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))] * 1e6, 1),
    }


def compare(samples: int = 200, repeat: int = 3) -> dict[str, Any]:
    dora_venv()
    report: dict[str, Any] = {
        "dora_rs": DORA_VERSION,
        "samples": samples,
        "repeat": repeat,
        "load_avg_start": [round(x, 2) for x in os.getloadavg()],
        "cases": {},
    }
    for case, frame_bytes in CASES.items():
        each: dict[str, list[float]] = {
            "dora": [],
            "raw_shm": [],
            "typed_shm": [],
            "typed_ring": [],
        }
        for _ in range(repeat):  # dora and the bus alternate: both meet the same drift in load
            dora = run_dora(frame_bytes, samples)
            bus = bench_bus(samples=samples, repeat=1, cases=(case,), transports=("shm", "ring"))
            runs = bus["cases"][case]
            if "p50_us" in dora:
                each["dora"].append(dora["p50_us"])
            for name, key in (
                ("raw_shm", ("shm", "raw")),
                ("typed_shm", ("shm", "typed")),
                ("typed_ring", ("ring", "typed")),
            ):
                value = runs[key[0]][key[1]].get("p50_us")
                if value is not None:
                    each[name].append(value)
            print(
                f"dora compare {case}: dora {dora.get('p50_us')} us, ring "
                f"{runs['ring']['typed'].get('p50_us')} us",
                file=sys.stderr,
            )
        medians = {name: round(statistics.median(v), 1) for name, v in each.items() if v}
        row: dict[str, Any] = {"p50_us": medians, "p50_us_each": each}
        if "dora" in medians:
            for name in ("typed_shm", "typed_ring"):
                if name in medians and len(each[name]) == len(each["dora"]):
                    pairs = [t / d for t, d in zip(each[name], each["dora"], strict=True)]
                    # the median of paired ratios: both of a pair met the same load
                    row[f"{name}_over_dora"] = round(statistics.median(pairs), 3)
                    row[f"{name}_over_dora_each"] = [round(r, 3) for r in pairs]
        report["cases"][case] = row
    report["load_avg_end"] = [round(x, 2) for x in os.getloadavg()]
    return report


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m lab.bench.dora.compare")
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    started = time.monotonic()
    result = compare(args.samples, args.repeat)
    result["wall_s"] = round(time.monotonic() - started, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
