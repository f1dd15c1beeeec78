"""The scripted operator drives every scenario to its end, in-process and headless."""

from __future__ import annotations

import math

import pytest

from agents.worker_sim.operator import ScriptedOperator
from agents.worker_sim.scenario import SCENARIOS, load_scenario, resolve
from agents.worker_sim.site import Site


def _run(name: str, episode: int = 0) -> tuple[Site, ScriptedOperator, dict[str, object]]:
    spec = load_scenario(name)
    layout = resolve(spec, episode)
    site = Site(layout, episode=episode)
    operator = ScriptedOperator(spec, layout, site.config.control_hz)
    log: dict[str, object] = {"contacts": set(), "grasped": set(), "roi": set()}
    while not site.judge.done:
        site.apply_worker_command(operator.command(site.worker_state()))
        site.step()
        log["contacts"] |= set(site.contacts())  # type: ignore[operator]
        log["grasped"] |= set(site.grasped())  # type: ignore[operator]
        if site.step_count % 10 == 0:
            log["roi"] |= set(site.truth().reference_roi)  # type: ignore[operator]
    return site, operator, log


@pytest.mark.parametrize("name", SCENARIOS)
def test_scripted_operator_reaches_the_end(name: str) -> None:
    site, operator, _ = _run(name)
    with site:
        assert site.judge.success, f"{name}: ended at {site.time:.1f} s without success"
        assert not operator.failed
        assert site.time < load_scenario(name).task.time_limit_s


def test_transportation_carries_the_pipe_past_the_debris_to_the_valve() -> None:
    site, _, log = _run("transportation")
    with site:
        layout = site.layout
        pipe, debris, valve = (layout.object_id(n) for n in ("pipe", "debris", "valve"))
        truth = site.truth()
        assert pipe in log["grasped"]  # type: ignore[operator]
        assert debris not in log["contacts"]  # type: ignore[operator]
        assert debris in log["roi"]  # type: ignore[operator]  # it came near the carried pipe
        by_id = {o.id: o for o in truth.objects}
        p, v = by_id[pipe].position, by_id[valve].position
        assert math.hypot(p[0] - v[0], p[1] - v[1]) <= layout.task.goal_radius
        assert truth.grasped == [] and truth.episode_done and truth.episode_success


@pytest.mark.parametrize("name", ["collision", "unlearned"])
def test_collision_scenarios_touch_their_target(name: str) -> None:
    site, _, log = _run(name)
    with site:
        target = site.layout.object_id(site.layout.task.target)
        assert target in log["contacts"]  # type: ignore[operator]
        assert site.judge.first_contact is not None


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("episode", [1, 2, 3])
def test_scripted_operator_copes_with_other_seeds(name: str, episode: int) -> None:
    site, operator, _ = _run(name, episode)
    with site:
        assert site.judge.success and not operator.failed
