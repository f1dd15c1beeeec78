"""Scenario files: all five load with their labels; a bad file fails naming file and key."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest

from agents.worker_sim.scenario import (
    SCENARIO_DIR,
    SCENARIOS,
    ScenarioError,
    load_scenario,
    parse_scenario,
    resolve,
)
from team.messages import Situation

LABELS = {
    "transportation": Situation.TRANSPORTATION,
    "avoidance": Situation.AVOIDANCE,
    "collision": Situation.COLLISION,
    "peg_in_hole": Situation.TRANSPORTATION,  # carrying the pencil to its destination
    "unlearned": Situation.COLLISION,  # the robot drives into an unknown shape
}


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_loads(name: str) -> None:
    spec = load_scenario(name)
    assert spec.name == name
    assert spec.situation == LABELS[name]
    assert spec.operator
    layout = resolve(spec)
    assert layout.situation == spec.situation
    assert resolve(spec) == layout  # a pure function of the seed
    assert resolve(spec, 1) != layout  # another episode, another draw


def test_unlearned_scenario_has_only_unlearned_obstacles() -> None:
    layout = resolve(load_scenario("unlearned"))
    from agents.worker_sim.catalog import is_learned

    assert not any(is_learned(o.cls) for o in layout.objects)


def _base() -> dict[str, Any]:
    with (SCENARIO_DIR / "transportation.toml").open("rb") as f:
        return tomllib.load(f)


def _error(data: dict[str, Any]) -> str:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.toml")
    return str(info.value)


def test_unknown_key_names_file_and_key() -> None:
    data = _base()
    data["task"]["tolerance"] = 0.3
    msg = _error(data)
    assert msg.startswith("bad.toml: task.tolerance: unknown key")
    data = _base()
    data["colour"] = "red"
    assert _error(data).startswith("bad.toml: colour: unknown key")


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        (("scenario", "seed"), "one", "scenario.seed: expected an integer"),
        (("scenario", "situation"), "panic", "scenario.situation: 'panic' is not one of"),
        (("robot", "start"), [0.0, 1.0], "robot.start: expected a list of 3 numbers"),
        (("task", "kind"), "dance", "task.kind: 'dance' is not one of"),
        (("task", "target"), "anvil", "task.target: no object named 'anvil'"),
        (("randomise", "position_jitter"), 2.0, "randomise.position_jitter: 2.0 is outside"),
    ],
)
def test_wrong_values_name_the_key(path: tuple[str, str], value: Any, expected: str) -> None:
    data = _base()
    data[path[0]][path[1]] = value
    assert expected in _error(data)


def test_bad_objects_and_steps_name_their_index() -> None:
    data = _base()
    data["objects"][1]["cls"] = "anvil"
    assert "objects[1].cls: unknown object class 'anvil'" in _error(data)
    data = _base()
    data["objects"][0]["position"] = [5.0, 0.0]
    assert "objects[0].position" in _error(data)
    data = _base()
    data["operator"][0]["do"] = "juggle"
    assert "operator[0].do: unknown step 'juggle'" in _error(data)
    data = _base()
    data["operator"][0]["points"] = [[0.0, 0.0]]
    assert "operator[0].points: unknown key" in _error(data)
    data = _base()
    del data["operator"][0]["object"]
    assert "operator[0].object: missing" in _error(data)
    data = _base()
    data["objects"].append(copy.deepcopy(data["objects"][0]))
    assert "duplicate object name 'pipe'" in _error(data)


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario("no_such_scenario")
    bad = tmp_path / "broken.toml"
    bad.write_text("[scenario\nname = 1\n")
    with pytest.raises(ScenarioError, match="broken.toml: not valid TOML"):
        load_scenario(bad)
