"""The best a base of the local robot's speed could do, with foresight: a ceiling for #7.

`team eval viewpoint --ceiling` asks whether some pose sees the whole reference ROI at each
instant, wherever that pose is. Here the base must also get there: the scenario runs with
its scripted operator (the local robot parked off the site, so that it hides nothing), and
every `period_s` the local camera is rendered from every cell of a floor grid (facing the
reference ROI's centroid, clear of objects and the working robot by the safety distance,
the centroid within the depth range) and judged as the evaluation judges it. The best path
through the grid, starting at the scenario's start pose and moving at most `speed` ×
`period_s` per sample, then says what share of the samples any controller could have seen
whole, knowing the whole episode in advance. It is an upper bound: the base turns and
accelerates at once, and the grid's diagonal steps are a little longer than the speed
allows.

    python -m agents.local_view.reachable [--scenario NAME] [--episodes N] [--speed M/S]

prints one JSON object: {"reachable_frac", "anywhere_frac", "samples", "episodes": {...}}.
A sample takes about 10 s of rendering (some 450 cells); an episode of 18 s about 6 min.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.local_view.config import LocalViewConfig
from agents.local_view.evaluation import EVAL_FIRST_EPISODE
from agents.local_view.visibility import VisibilityParams, why_not_visible

#: Cells nearer the ROI's centroid than this do not fit it in the image (m).
NEAREST_M = 0.8


@dataclass(frozen=True, slots=True)
class VisibilityGrid:
    """Per sample, which cells see the whole reference ROI and which the base may stand on."""

    cells: NDArray[np.float64]  # (N, 2) x, y
    start: tuple[float, float]  # the local robot's start position
    times: list[float]  # sample instants (s); samples without a reference ROI are left out
    seen: list[NDArray[np.bool_]]  # per sample (N,)
    free: list[NDArray[np.bool_]]  # per sample (N,)


def best_path_share(grid: VisibilityGrid, step_m: float) -> float:
    """The share of the samples seen whole along the best path from the start cell, moving
    at most step_m before each sample (the first too) and only over free cells (dynamic
    programming)."""
    if not grid.times:
        return 0.0
    cells = grid.cells
    reach = np.linalg.norm(cells[:, None, :] - cells[None, :, :], axis=2) <= step_m + 1e-9
    here = int(np.argmin(np.linalg.norm(cells - np.asarray(grid.start), axis=1)))
    best = np.full(len(cells), -np.inf)
    best[here] = 0.0
    for seen, free in zip(grid.seen, grid.free, strict=True):
        came = np.where(reach, best[None, :], -np.inf).max(axis=1)
        nxt = np.where(free, came + seen, -np.inf)
        # A base that starts inside the safety distance may still leave it.
        best = nxt if np.isfinite(nxt).any() else came + seen
    return float(best.max()) / len(grid.times)


def anywhere_share(grid: VisibilityGrid) -> float:
    """The share of the samples that some free cell sees whole (no travel needed)."""
    if not grid.times:
        return 0.0
    return sum(bool((s & f).any()) for s, f in zip(grid.seen, grid.free, strict=True)) / len(
        grid.times
    )


def sample_grid(
    scenario: str,
    episode: int,
    *,
    period_s: float = 0.5,
    cell_m: float = 0.2,
    max_seconds: float | None = None,
    config: LocalViewConfig | None = None,
) -> VisibilityGrid:
    """Run one episode and judge the local camera from every grid cell at each sample.

    The floor, the base's footprint and its safety distance are the local view's (config)."""
    import pybullet as p

    from agents.worker_sim import robots as rb
    from agents.worker_sim.camera import Renderer
    from agents.worker_sim.operator import ScriptedOperator
    from agents.worker_sim.scenario import load_scenario, resolve
    from agents.worker_sim.site import LOCAL, Site

    spec = load_scenario(scenario)
    layout = resolve(spec, episode)
    c = config or LocalViewConfig()
    x0, y0, x1, y1 = c.viewpoint.site
    inset = c.footprint_radius
    keep = c.footprint_radius + c.safety_distance_m
    xs = np.arange(x0 + inset, x1 - inset + 1e-9, cell_m)
    ys = np.arange(y0 + inset, y1 - inset + 1e-9, cell_m)
    cells = np.array([(x, y) for x in xs for y in ys], dtype=np.float64)
    judge = VisibilityParams()
    limit = (
        spec.task.time_limit_s if max_seconds is None else min(max_seconds, spec.task.time_limit_s)
    )
    times: list[float] = []
    seen_all: list[NDArray[np.bool_]] = []
    free_all: list[NDArray[np.bool_]] = []
    with Site(layout, episode=episode) as site:
        start = (float(site.local.pose[0]), float(site.local.pose[1]))
        operator = ScriptedOperator(spec, layout, site.config.control_hz)
        local = site.renderers[LOCAL]
        renderer = Renderer(site.client, local.model, local.floor)
        lo, hi = local.model.min_range, local.model.max_range
        uid_of = {o.id: o.uid for o in site.objects}
        next_sample = 0.0
        while not site.judge.done and site.time < limit:
            site.apply_worker_command(operator.command(site.worker_state()))
            site.step()
            # Parked off the site, the local robot hides nothing (as for the baselines).
            p.resetBasePositionAndOrientation(
                site.local_uid, [100.0, 100.0, 0.0], [0, 0, 0, 1], physicsClientId=site.client
            )
            if site.time + 1e-9 < next_sample:
                continue
            next_sample += period_s
            truth = site.truth()
            roi = [o for o in truth.objects if o.id in truth.reference_roi and o.id in uid_of]
            if not roi:
                continue
            held = {uid_of[i] for i in truth.grasped if i in uid_of}
            centroid = np.mean([o.position[:2] for o in roi], axis=0)
            free = np.ones(len(cells), dtype=bool)
            for o in truth.objects:
                reach = 0.5 * math.hypot(o.size[0], o.size[1]) + keep
                free &= np.linalg.norm(cells - np.asarray(o.position[:2]), axis=1) > reach
            robot_reach = c.robot_body_radius + keep
            free &= np.linalg.norm(cells - np.asarray(truth.robot_pose[:2]), axis=1) > robot_reach
            distance = np.linalg.norm(cells - centroid, axis=1)
            seen = np.zeros(len(cells), dtype=bool)
            for k in np.nonzero(free & (distance >= max(NEAREST_M, lo)) & (distance <= hi))[0]:
                x, y = (float(v) for v in cells[k])
                yaw = math.atan2(centroid[1] - y, centroid[0] - x)
                image = renderer.render(
                    "reachable",
                    site.time,
                    rb.local_camera_pose((x, y, yaw)),
                    site.config.lighting,
                    None,
                )
                seen[k] = all(
                    why_not_visible(
                        image.seg,
                        image.depth,
                        uid_of[o.id],
                        judge,
                        not_occluders=(site.robot_uid,) if uid_of[o.id] in held else (),
                    )
                    is None
                    for o in roi
                )
            times.append(site.time)
            seen_all.append(seen)
            free_all.append(free)
    return VisibilityGrid(cells, start, times, seen_all, free_all)


def main(argv: Sequence[str] | None = None) -> int:
    from agents.worker_sim.scenario import SCENARIOS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--scenario", action="append", choices=sorted(SCENARIOS))
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--speed", type=float, default=0.4, help="the base's cruise (m/s)")
    parser.add_argument("--period", type=float, default=0.5, help="between samples (s)")
    parser.add_argument("--cell", type=float, default=0.2, help="grid spacing (m)")
    parser.add_argument("--seconds", type=float, help="cut each episode at this sim time")
    args = parser.parse_args(argv)
    if not (args.speed > 0 and args.period > 0 and args.cell > 0 and args.episodes >= 1):
        parser.error("--speed, --period, --cell and --episodes must be positive")
    episodes: dict[str, dict[str, float]] = {}
    reached = anywhere = samples = 0.0
    for scenario in args.scenario or SCENARIOS:
        for k in range(args.episodes):
            episode = EVAL_FIRST_EPISODE + args.seed + k
            t0 = time.monotonic()
            grid = sample_grid(
                scenario, episode, period_s=args.period, cell_m=args.cell, max_seconds=args.seconds
            )
            n = len(grid.times)
            share = best_path_share(grid, args.speed * args.period)
            somewhere = anywhere_share(grid)
            episodes[f"{scenario}/{episode}"] = {
                "samples": n,
                "reachable_frac": round(share, 3),
                "anywhere_frac": round(somewhere, 3),
            }
            reached += share * n
            anywhere += somewhere * n
            samples += n
            print(
                f"reachable: {scenario}/{episode}: {n} samples, reachable {share:.2f}, "
                f"anywhere {somewhere:.2f} ({time.monotonic() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    result = {
        "reachable_frac": round(reached / samples, 3) if samples else 0.0,
        "anywhere_frac": round(anywhere / samples, 3) if samples else 0.0,
        "samples": int(samples),
        "speed_mps": args.speed,
        "episodes": episodes,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
