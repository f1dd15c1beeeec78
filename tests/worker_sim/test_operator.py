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


@pytest.mark.slow
def test_the_operators_phase_follows_its_plan_for_the_task_mode_ground_truth() -> None:
    # peg_in_hole: pick the pencil (approach on the line it stands on, reach, close the
    # gripper until it holds, lift), drive via a waypoint, line up at the holder (the drive
    # to its standoff point is navigation, the slow last stretch the approach), lower,
    # open, rise, stow, back off, wait (the episode may end, the pencil settled, before
    # the backing off). The phases in the order they come, each while the robot does what
    # it names: grasp ends once the gripper holds, release while it opens.
    from team.messages import TaskMode

    spec = load_scenario("peg_in_hole")
    layout = resolve(spec, 0)
    phases: list[TaskMode] = []
    held_in: dict[TaskMode, set[bool]] = {}
    with Site(layout, episode=0) as site:
        operator = ScriptedOperator(spec, layout, site.config.control_hz)
        while not site.judge.done:
            state = site.worker_state()
            site.apply_worker_command(operator.command(state))
            site.step()
            if not phases or phases[-1] is not operator.phase:
                phases.append(operator.phase)
            held_in.setdefault(operator.phase, set()).add(state.holding)
    n, a, m, g, r = (
        TaskMode.NAVIGATION,
        TaskMode.APPROACH,
        TaskMode.MANIPULATION,
        TaskMode.GRASP,
        TaskMode.RELEASE,
    )
    assert phases[:10] == [n, a, m, g, m, n, a, m, r, m], phases
    assert phases[10:] in ([], [n]), phases
    assert held_in[g] == {False}  # the grasp ends as the gripper holds the pencil
    assert True in held_in[r]  # it lets go while releasing
