"""Scenario files (`config/scenarios/<name>.toml`) into typed, frozen specs.

A scenario gives the site's layout, a seed, the randomisation ranges, the task
(what ends the episode) and the scripted operator's plan. Loading is strict: an
unknown key, a missing key or a wrong type fails at once with the file, the
key and what was expected. `resolve(spec, episode)` turns a spec into the
`Layout` the site builds; it is a pure function of the spec and the seed, so
the scripted operator computes the same layout as the simulator.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.worker_sim.catalog import known_class, sample_colour
from agents.worker_sim.layout import SITE_HALF_X, SITE_HALF_Y, Layout, PlacedObject, Task
from team.config import ConfigError
from team.messages import Situation

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "config" / "scenarios"
SCENARIOS = ("transportation", "avoidance", "collision", "peg_in_hole", "unlearned")


class ScenarioError(ConfigError):
    """A scenario file that cannot be used: the text names the file and the key."""


@dataclass(frozen=True, slots=True)
class ObjectSpec:
    name: str
    cls: str
    position: tuple[float, float]
    yaw: float = 0.0
    scale: float | None = None  # None: drawn from the randomisation range
    colour: tuple[float, float, float] | None = None  # None: drawn from the class palette
    upright: bool = False
    jitter: float | None = None  # None: the scenario's position jitter
    yaw_jitter: float | None = None


@dataclass(frozen=True, slots=True)
class Randomise:
    position_jitter: float = 0.05  # m, uniform in a square around each object
    yaw_jitter: float = 0.2  # rad
    scale: tuple[float, float] = (0.92, 1.08)
    robot_jitter: float = 0.03  # m
    robot_yaw_jitter: float = 0.05  # rad


@dataclass(frozen=True, slots=True)
class Step:
    """One step of the scripted operator's plan (see operator.py for the verbs)."""

    do: str
    object: str = ""
    points: tuple[tuple[float, float], ...] = ()
    offset: tuple[float, float] = (0.0, 0.0)
    speed: float = 0.0  # 0: the operator's default for this verb
    seconds: float = 0.0
    distance: float = 0.0
    overshoot: float = 0.3


STEP_KEYS: dict[str, frozenset[str]] = {
    "pick": frozenset({"object", "speed"}),
    "place": frozenset({"object", "offset", "speed"}),
    "peg": frozenset({"object", "speed"}),
    "via": frozenset({"points", "speed"}),
    "ram": frozenset({"object", "speed", "overshoot"}),
    "wait": frozenset({"seconds"}),
    "back": frozenset({"distance", "speed"}),
}
STEP_NEEDS: dict[str, frozenset[str]] = {
    "pick": frozenset({"object"}),
    "place": frozenset({"object"}),
    "peg": frozenset({"object"}),
    "via": frozenset({"points"}),
    "ram": frozenset({"object"}),
    "wait": frozenset({"seconds"}),
    "back": frozenset({"distance"}),
}


@dataclass(frozen=True, slots=True)
class ScenarioSpec:
    name: str
    situation: Situation
    seed: int
    description: str
    task: Task
    randomise: Randomise
    robot_start: tuple[float, float, float]
    local_start: tuple[float, float, float]
    objects: tuple[ObjectSpec, ...]
    operator: tuple[Step, ...]
    source: str = ""
    local_robot: bool = True
    extra: dict[str, Any] = field(default_factory=dict)


# --- strict TOML reading ---------------------------------------------------------


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {message}")

    def table(
        self, data: Mapping[str, Any], key: str, allowed: set[str], required: set[str]
    ) -> None:
        for k in data:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key (allowed: {', '.join(sorted(allowed))})",
                )
        for k in required:
            if k not in data:
                raise self.fail(f"{key}.{k}" if key else k, "missing")

    def number(self, value: Any, key: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.fail(key, f"expected a finite number, got {value!r}")
        if not lo <= float(value) <= hi:
            raise self.fail(key, f"{value!r} is outside [{lo}, {hi}]")
        return float(value)

    def integer(self, value: Any, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {value!r}")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {value!r}")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {value!r}")
        return value

    def vector(self, value: Any, key: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(key, f"expected a list of {n} numbers, got {value!r}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def mapping(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table, got {value!r}")
        return value


def _vec2(r: _Reader, value: Any, key: str) -> tuple[float, float]:
    x, y = r.vector(value, key, 2)
    return (x, y)


def _vec3(r: _Reader, value: Any, key: str) -> tuple[float, float, float]:
    x, y, z = r.vector(value, key, 3)
    return (x, y, z)


def _read_object(r: _Reader, data: Any, key: str) -> ObjectSpec:
    d = r.mapping(data, key)
    r.table(
        d,
        key,
        {"name", "cls", "position", "yaw", "scale", "colour", "upright", "jitter", "yaw_jitter"},
        {"name", "cls", "position"},
    )
    cls = r.string(d["cls"], f"{key}.cls")
    if not known_class(cls):
        raise r.fail(f"{key}.cls", f"unknown object class {cls!r}")
    pos = _vec2(r, d["position"], f"{key}.position")
    if abs(pos[0]) > SITE_HALF_X or abs(pos[1]) > SITE_HALF_Y:
        raise r.fail(
            f"{key}.position",
            f"{pos} is outside the site (|x| <= {SITE_HALF_X}, |y| <= {SITE_HALF_Y})",
        )
    colour = None
    if "colour" in d:
        c = r.vector(d["colour"], f"{key}.colour", 3)
        if not all(0.0 <= v <= 1.0 for v in c):
            raise r.fail(f"{key}.colour", "components must be within [0, 1]")
        colour = (c[0], c[1], c[2])
    return ObjectSpec(
        name=r.string(d["name"], f"{key}.name"),
        cls=cls,
        position=pos,
        yaw=r.number(d.get("yaw", 0.0), f"{key}.yaw"),
        scale=r.number(d["scale"], f"{key}.scale", lo=0.3, hi=3.0) if "scale" in d else None,
        colour=colour,
        upright=r.boolean(d.get("upright", False), f"{key}.upright"),
        jitter=r.number(d["jitter"], f"{key}.jitter", lo=0.0, hi=0.5) if "jitter" in d else None,
        yaw_jitter=r.number(d["yaw_jitter"], f"{key}.yaw_jitter", lo=0.0, hi=math.pi)
        if "yaw_jitter" in d
        else None,
    )


def _read_step(r: _Reader, data: Any, key: str, names: set[str]) -> Step:
    d = r.mapping(data, key)
    if "do" not in d:
        raise r.fail(f"{key}.do", "missing")
    do = r.string(d["do"], f"{key}.do")
    if do not in STEP_KEYS:
        raise r.fail(f"{key}.do", f"unknown step {do!r} (known: {', '.join(sorted(STEP_KEYS))})")
    r.table(d, key, set(STEP_KEYS[do]) | {"do"}, set(STEP_NEEDS[do]))
    obj = r.string(d.get("object", ""), f"{key}.object")
    if obj and obj not in names:
        raise r.fail(f"{key}.object", f"no object named {obj!r} in the layout")
    points: tuple[tuple[float, float], ...] = ()
    if "points" in d:
        if not isinstance(d["points"], list) or not d["points"]:
            raise r.fail(f"{key}.points", "expected a non-empty list of [x, y]")
        points = tuple(_vec2(r, pt, f"{key}.points[{i}]") for i, pt in enumerate(d["points"]))
    return Step(
        do=do,
        object=obj,
        points=points,
        offset=_vec2(r, d["offset"], f"{key}.offset") if "offset" in d else (0.0, 0.0),
        speed=r.number(d.get("speed", 0.0), f"{key}.speed", lo=0.0, hi=0.5),
        seconds=r.number(d.get("seconds", 0.0), f"{key}.seconds", lo=0.0, hi=600.0),
        distance=r.number(d.get("distance", 0.0), f"{key}.distance", lo=0.0, hi=3.0),
        overshoot=r.number(d.get("overshoot", 0.3), f"{key}.overshoot", lo=0.0, hi=1.0),
    )


def parse_scenario(data: Mapping[str, Any], source: str) -> ScenarioSpec:
    r = _Reader(source)
    r.table(
        data,
        "",
        {"scenario", "task", "randomise", "robot", "local_robot", "objects", "operator"},
        {"scenario", "task", "robot", "objects", "operator"},
    )
    sc = r.mapping(data["scenario"], "scenario")
    r.table(
        sc, "scenario", {"name", "situation", "seed", "description"}, {"name", "situation", "seed"}
    )
    situation_name = r.string(sc["situation"], "scenario.situation")
    try:
        situation = Situation(situation_name)
    except ValueError:
        allowed = ", ".join(s.value for s in Situation)
        raise r.fail("scenario.situation", f"{situation_name!r} is not one of {allowed}") from None

    objects_data = data["objects"]
    if not isinstance(objects_data, list):
        raise r.fail("objects", "expected an array of tables ([[objects]])")
    objects = tuple(_read_object(r, o, f"objects[{i}]") for i, o in enumerate(objects_data))
    names = [o.name for o in objects]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise r.fail(f"objects[{i}].name", f"duplicate object name {n!r}")

    t = r.mapping(data["task"], "task")
    r.table(
        t,
        "task",
        {"kind", "target", "destination", "goal", "goal_radius", "settle_s", "time_limit_s"},
        {"kind"},
    )
    kind = r.string(t["kind"], "task.kind")
    kinds = ("transport", "peg", "reach_goal", "collide", "none")
    if kind not in kinds:
        raise r.fail("task.kind", f"{kind!r} is not one of {', '.join(kinds)}")
    for k in ("target", "destination"):
        if k in t and r.string(t[k], f"task.{k}") not in names:
            raise r.fail(f"task.{k}", f"no object named {t[k]!r} in the layout")
    needs = {
        "transport": ("target", "destination"),
        "peg": ("target", "destination"),
        "collide": ("target",),
        "reach_goal": ("goal",),
        "none": (),
    }[kind]
    for k in needs:
        if k not in t:
            raise r.fail(f"task.{k}", f"missing (a {kind} task needs it)")
    task = Task(
        kind=kind,  # type: ignore[arg-type]  # checked against the literal's values above
        target=t.get("target", ""),
        destination=t.get("destination", ""),
        goal=_vec2(r, t["goal"], "task.goal") if "goal" in t else None,
        goal_radius=r.number(t.get("goal_radius", 0.6), "task.goal_radius", lo=0.01, hi=3.0),
        settle_s=r.number(t.get("settle_s", 1.0), "task.settle_s", lo=0.0, hi=30.0),
        time_limit_s=r.number(t.get("time_limit_s", 90.0), "task.time_limit_s", lo=1.0, hi=3600.0),
    )

    rnd = r.mapping(data.get("randomise", {}), "randomise")
    r.table(
        rnd,
        "randomise",
        {"position_jitter", "yaw_jitter", "scale", "robot_jitter", "robot_yaw_jitter"},
        set(),
    )
    default = Randomise()
    scale = default.scale
    if "scale" in rnd:
        lo, hi = r.vector(rnd["scale"], "randomise.scale", 2)
        if not 0.3 <= lo <= hi <= 3.0:
            raise r.fail("randomise.scale", "expected [lo, hi] with 0.3 <= lo <= hi <= 3")
        scale = (lo, hi)
    randomise = Randomise(
        position_jitter=r.number(
            rnd.get("position_jitter", default.position_jitter),
            "randomise.position_jitter",
            lo=0.0,
            hi=0.5,
        ),
        yaw_jitter=r.number(
            rnd.get("yaw_jitter", default.yaw_jitter), "randomise.yaw_jitter", lo=0.0, hi=math.pi
        ),
        scale=scale,
        robot_jitter=r.number(
            rnd.get("robot_jitter", default.robot_jitter), "randomise.robot_jitter", lo=0.0, hi=0.5
        ),
        robot_yaw_jitter=r.number(
            rnd.get("robot_yaw_jitter", default.robot_yaw_jitter),
            "randomise.robot_yaw_jitter",
            lo=0.0,
            hi=math.pi,
        ),
    )

    robot = r.mapping(data["robot"], "robot")
    r.table(robot, "robot", {"start"}, {"start"})
    local = r.mapping(data.get("local_robot", {}), "local_robot")
    r.table(local, "local_robot", {"start", "present"}, set())

    steps_data = data["operator"]
    if not isinstance(steps_data, list) or not steps_data:
        raise r.fail("operator", "expected a non-empty array of tables ([[operator]])")
    steps = tuple(_read_step(r, s, f"operator[{i}]", set(names)) for i, s in enumerate(steps_data))

    return ScenarioSpec(
        name=r.string(sc["name"], "scenario.name"),
        situation=situation,
        seed=r.integer(sc["seed"], "scenario.seed"),
        description=r.string(sc.get("description", ""), "scenario.description"),
        task=task,
        randomise=randomise,
        robot_start=_vec3(r, robot["start"], "robot.start"),
        local_start=_vec3(r, local["start"], "local_robot.start")
        if "start" in local
        else (1.1, -1.3, 2.4),
        objects=objects,
        operator=steps,
        source=source,
        local_robot=r.boolean(local.get("present", True), "local_robot.present"),
    )


def load_scenario(name_or_path: str | Path) -> ScenarioSpec:
    """A scenario by name (config/scenarios/<name>.toml) or by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
        raise ScenarioError(f"{path}: no such scenario file (known: {known})")
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return parse_scenario(data, str(path))


def episode_seed(spec: ScenarioSpec, episode: int) -> int:
    return spec.seed + 1000 * episode


def resolve(spec: ScenarioSpec, episode: int = 0) -> Layout:
    """The layout of one episode: every random choice drawn from the scenario's seed."""
    seed = episode_seed(spec, episode)
    rng = np.random.default_rng(seed)
    rnd = spec.randomise
    objects = []
    for o in spec.objects:
        jitter = rnd.position_jitter if o.jitter is None else o.jitter
        yaw_jitter = rnd.yaw_jitter if o.yaw_jitter is None else o.yaw_jitter
        dx, dy = rng.uniform(-jitter, jitter, 2) if jitter > 0 else (0.0, 0.0)
        dyaw = rng.uniform(-yaw_jitter, yaw_jitter) if yaw_jitter > 0 else 0.0
        scale = o.scale if o.scale is not None else float(rng.uniform(*rnd.scale))
        colour = o.colour if o.colour is not None else sample_colour(o.cls, rng)
        objects.append(
            PlacedObject(
                name=o.name,
                cls=o.cls,
                position=(o.position[0] + float(dx), o.position[1] + float(dy)),
                yaw=o.yaw + float(dyaw),
                colour=colour,
                scale=scale,
                shape_seed=int(rng.integers(2**31)),
                upright=o.upright,
            )
        )
    rx, ry, ryaw = spec.robot_start
    j, jy = rnd.robot_jitter, rnd.robot_yaw_jitter
    robot = (
        rx + float(rng.uniform(-j, j)),
        ry + float(rng.uniform(-j, j)),
        ryaw + float(rng.uniform(-jy, jy)),
    )
    return Layout(
        scenario=spec.name,
        situation=spec.situation,
        seed=seed,
        objects=tuple(objects),
        robot_start=robot,
        local_start=spec.local_start,
        task=spec.task,
        floor_seed=int(rng.integers(16)),
        local_robot=spec.local_robot,
    )
