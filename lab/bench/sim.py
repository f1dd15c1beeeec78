"""Simulator timings on this machine: `python -m lab.bench.sim` prints one JSON object.

Renders the transportation site (both cameras) at 320x240 and 640x480, and times a
control tick (physics) and a ground-truth message. Medians over `--repeat` runs, ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable

from agents.worker_sim.camera import CameraModel
from agents.worker_sim.scenario import load_scenario, resolve
from agents.worker_sim.site import LOCAL, WIDE, CameraConfig, Site, SiteConfig
from lab import seeds
from team.messages import WorkerCommand


def times_ms(fn: Callable[[], object], repeat: int) -> list[float]:
    """`repeat` timings of `fn` (ms), after one call to warm it."""
    fn()
    samples = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t) * 1000.0)
    return samples


def _median_ms(fn: Callable[[], object], repeat: int) -> float:
    return round(statistics.median(times_ms(fn, repeat)), 2)


def bench(
    repeat: int = 30, scenario: str = "transportation", episode: int = seeds.EVAL.first
) -> dict[str, float]:
    layout = resolve(load_scenario(scenario), episode)
    out: dict[str, float] = {}
    for w, h in ((320, 240), (640, 480)):
        model = CameraModel(w, h, depth_noise=1.0)
        config = SiteConfig(cameras={WIDE: CameraConfig(model), LOCAL: CameraConfig(model)})
        with Site(layout, config) as site:
            for camera in (WIDE, LOCAL):

                def render(c: str = camera) -> object:
                    return site.render(c)

                out[f"render_{camera}_{w}x{h}_ms"] = _median_ms(render, repeat)
            if w == 320:
                site.apply_worker_command(WorkerCommand(1, 0.0, 0.3, 0.2, [], 0.0))
                out["control_tick_ms"] = _median_ms(site.step, repeat)
                out["truth_ms"] = _median_ms(site.truth, repeat)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--scenario", default="transportation")
    args = parser.parse_args()
    print("rendering...", file=sys.stderr)
    print(json.dumps(bench(args.repeat, args.scenario)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
