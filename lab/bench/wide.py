"""Timing of the wide-view perception pipeline on one core (DESIGN §9: 640x480, 20 objects).

`python -m lab.bench.wide [--objects 5 20 50] [--width 640]` prints one
JSON object: per object count, the median and p90 of a whole `step` and of each
section, in ms. Frames are analytic (lab.synthetic) so the object
count is exact; the networks are the shipped ones when present, else untrained
ones of the same shape (the cost is the same).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch
from numpy.typing import NDArray

from agents.perception.classifier import ObjectClassifier, ObjectClassifierNet
from agents.perception.detector import (
    INPUT_H,
    INPUT_W,
    STRIDE,
    RobotDetector,
    RobotDetectorNet,
)
from agents.perception.pipeline import WidePerception
from agents.perception.weights import WeightsError
from lab.synthetic import StampedFrame, SyntheticBox, render_boxes, wide_camera


def _networks() -> tuple[ObjectClassifier, RobotDetector, str]:
    try:
        return ObjectClassifier.load(), RobotDetector.load(), "shipped"
    except WeightsError:
        classes = [f"class{i}" for i in range(8)]
        clf = ObjectClassifier(ObjectClassifierNet(len(classes) + 1), {"classes": classes})
        arch = {"width": 16, "input_w": INPUT_W, "input_h": INPUT_H, "stride": STRIDE}
        det = RobotDetector(RobotDetectorNet(width=16), {"architecture": arch})
        return clf, det, "untrained (same shapes)"


def scene(n_objects: int, seed: int = 0) -> list[SyntheticBox]:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n_objects)))
    boxes = []
    for i in range(n_objects):
        x = 0.9 + 2.2 * (i // side + 0.5) / side
        y = -1.2 + 2.4 * (i % side + 0.5) / side
        sz = rng.uniform(0.06, 0.18, size=3)
        colour = tuple(int(c) for c in rng.integers(30, 255, size=3))
        boxes.append(SyntheticBox((x, y, sz[2] / 2), tuple(sz), float(rng.uniform(0, 3)), colour))  # type: ignore[arg-type]
    return boxes


def run(counts: list[int], width: int, frames: int) -> dict[str, object]:
    torch.set_num_threads(1)
    clf, det, which = _networks()
    height = width * 3 // 4
    K, T = wide_camera(width, height)
    out: dict[str, object] = {"width": width, "height": height, "networks": which, "threads": 1}
    for n in counts:
        f = render_boxes(K, T, width, height, scene(n))
        perception = WidePerception(clf, det)
        totals: list[float] = []
        cpu: list[float] = []
        sections: dict[str, list[float]] = {}
        for k in range(frames + 3):
            frame = StampedFrame(0.1 * k, K, T, f.rgb, f.depth)
            t0, c0 = time.perf_counter(), time.process_time()
            _, _, per = perception.step(frame)
            dt = (time.perf_counter() - t0) * 1e3
            if k < 3:  # warm-up: first floor fit, lazy allocations
                continue
            totals.append(dt)
            cpu.append((time.process_time() - c0) * 1e3)
            for name, ms in per.timings_ms.items():
                sections.setdefault(name, []).append(ms)
        out[str(n)] = {
            "objects_found": len(per.objects),
            "median_ms": round(float(np.median(totals)), 2),
            "p90_ms": round(float(np.percentile(totals, 90)), 2),
            # CPU time of the process: what the frame costs one core when the machine
            # is shared (wall time then includes waiting for the core)
            "median_cpu_ms": round(float(np.median(cpu)), 2),
            "sections_median_ms": {k: round(float(np.median(v)), 2) for k, v in sections.items()},
        }
    return out


def run_sim(n_scenes: int, width: int, repeats: int) -> dict[str, object]:
    """The same on simulator renders (noisy depth, multi-part objects) of the dataset."""
    from lab.train.perception import render_scenes

    torch.set_num_threads(1)
    clf, det, which = _networks()
    height = width * 3 // 4
    rows = []
    scenes = list(render_scenes(n_scenes, 31_337, width=width, height=height))
    perception = WidePerception(clf, det)
    for k, sc in enumerate(scenes):
        frame = StampedFrame(0.1 * k, sc.K, sc.world_T_camera, sc.rgb, sc.depth)
        perception.step(frame)  # warm-up (and the floor fit on the first)
        times, cpu = [], []
        for r in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            _, _, per = perception.step(StampedFrame(0.1 * k + 0.01 * (r + 1), *_arrays(sc)))
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        rows.append(
            {
                "truth_objects": len(sc.instances),
                "pieces_classified": sum(
                    len(s.pixels) >= perception.params.min_object_pixels
                    for s in per.segmentation.segments
                ),
                "objects_found": len(per.objects),
                "median_ms": round(float(np.median(times)), 2),
                "median_cpu_ms": round(float(np.median(cpu)), 2),
                "sections_ms": {k: round(v, 2) for k, v in per.timings_ms.items()},
            }
        )
    return {"width": width, "height": height, "networks": which, "threads": 1, "frames": rows}


def _arrays(
    sc: object,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.uint8], NDArray[np.float32]]:
    return sc.K, sc.world_T_camera, sc.rgb, sc.depth  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", type=int, nargs="+", default=[5, 20, 50])
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--sim", type=int, default=0, help="bench N simulator renders instead")
    args = ap.parse_args(argv)
    if args.sim:
        print(json.dumps(run_sim(args.sim, args.width, 5)))
    else:
        print(json.dumps(run(args.objects, args.width, args.frames)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
