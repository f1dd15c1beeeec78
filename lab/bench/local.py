"""Local view timings on this machine: `team bench local` prints one JSON object.

A viewpoint choice (`ViewpointSelector.select`, the costly part of a tick) and a motion step
(ruckig, the safety filter, the wheels) on the scenes of the scenarios: each scenario runs
with its scripted operator to a few instants, and the true objects, the reference ROI and
the working robot make the scene, as the local view would have it. Medians over the
instants and `repeat` runs, ms, on one core. The agent ticks at 20 Hz (50 ms a tick).
"""

from __future__ import annotations

import dataclasses
import functools
import statistics
from collections.abc import Sequence

from agents.local_view.config import LocalViewConfig
from agents.local_view.motion import MotionController, Obstacle
from agents.local_view.viewpoint import Scene, ViewpointSelector, objects_ahead
from lab import seeds
from lab.bench.sim import times_ms

#: Sim seconds at which each scenario's scene is taken.
INSTANTS_S = (2.0, 5.0, 8.0)


def scenes(scenario: str, config: LocalViewConfig, episode: int = seeds.EVAL.first) -> list[Scene]:
    """The scene of `scenario` (an evaluation episode) at each of INSTANTS_S that has a
    reference ROI."""
    from agents.worker_sim.operator import ScriptedOperator
    from agents.worker_sim.scenario import load_scenario, resolve
    from agents.worker_sim.site import Site
    from lab.reference import truth_scene

    spec = load_scenario(scenario)
    layout = resolve(spec, episode)
    out = []
    with Site(layout, episode=episode) as site:
        operator = ScriptedOperator(spec, layout, site.config.control_hz)
        for instant in INSTANTS_S:
            while site.time < instant and not site.judge.done:
                site.apply_worker_command(operator.command(site.worker_state()))
                site.step()
            scene = truth_scene(site.truth(), config)
            if scene is None or scene.robot is None:
                continue
            watch = objects_ahead(
                scene.others, scene.robot, config.watch_horizon_s, config.watch_gap_m
            )
            out.append(dataclasses.replace(scene, watch=watch))
    return out


def bench(
    repeat: int = 20,
    scenarios: Sequence[str] = ("transportation", "peg_in_hole", "unlearned"),
    episode: int = seeds.EVAL.first,
) -> dict[str, float]:
    config = LocalViewConfig()
    choice: list[float] = []
    motion: list[float] = []
    members = watched = n = 0
    base = (2.0, -1.5, 2.4)
    for scenario in scenarios:
        for scene in scenes(scenario, config, episode):
            n += 1
            members += len(scene.members)
            watched += len(scene.watch)
            selector = ViewpointSelector(config.viewpoint, config.camera, config.safety)
            choice += times_ms(functools.partial(selector.select, scene, base, 0.0), repeat)
            selection = selector.select(scene, base, 0.0)
            if selection is None:
                continue
            planner = MotionController(config.motion, config.base, config.safety, config.dt)
            obstacles = [
                Obstacle(o.position[0], o.position[1], o.footprint_radius)
                for o in [*scene.members, *scene.others]
            ]
            aim = (scene.members[0].position[0], scene.members[0].position[1])
            step = functools.partial(
                planner.step, base, (0.0, 0.0, 0.0), selection.target, aim, obstacles, []
            )
            motion += times_ms(step, repeat)
    n = max(n, 1)
    return {
        "scenes": n,
        "members_mean": round(members / n, 2),
        "watched_mean": round(watched / n, 2),
        "choice_median_ms": round(statistics.median(choice), 2),
        "choice_p90_ms": round(statistics.quantiles(choice, n=10)[-1], 2),
        "motion_step_median_ms": round(statistics.median(motion), 3),
        "tick_budget_ms": round(1000.0 / config.rate_hz, 1),
    }
