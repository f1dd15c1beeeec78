"""Synthetic gestalt series of the three situations, for testing the situation model only.

Not the simulator: a planar robot following a scripted path past point objects, with the
relations of DESIGN §5 computed from its noisy velocity and the noisy distances a tracker
would give. Enough to show that the sentence tokens separate transportation, avoidance and
collision, until `team train situation` has real scripted episodes.

- transportation: the robot carries a pipe (common fate) toward a valve on its path, past
  debris lying off the path, brakes and stops short of the valve.
- avoidance: the robot drives toward a goal with obstacles on the straight line to it and
  swerves around each of them, steering early as an operator who has seen them would.
- collision: the robot drives straight into an obstacle without braking and stops at contact.

Every episode also has a bystander off to the side.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from agents.situation import (
    GestaltSample,
    ObjectDocument,
    Situation,
    SituationConfig,
    SituationTracker,
)

RATE_HZ = 15.0
CONTACT_DISTANCE = 0.45  # centre distance at which the robot touches an obstacle (m)
NEAR_ROBOT_M = 2.0  # objects farther than this are not described (DESIGN §6: near the robot)
V_MIN = 0.05
R_D = 3.5 / 2.0
DISTANCE_NOISE = 0.015
VELOCITY_NOISE = 0.015


@dataclass(frozen=True)
class Episode:
    situation: Situation
    frames: list[tuple[float, dict[int, GestaltSample]]]
    names: dict[int, str]
    contact_stamp: float | None  # collision episodes: when the robot touches the obstacle
    # The label of each object's documents: what the robot does relative to that object. In a
    # collision episode only the obstacle hit is "collision"; the robot moves past the others.
    labels: dict[int, Situation]


def continuity(robot: np.ndarray, velocity: np.ndarray, obj: np.ndarray) -> float:
    """DESIGN §5 continuity Φ, written out again here so the test does not trust the product."""
    speed = float(np.hypot(*velocity))
    if speed < V_MIN:
        return 0.0
    u = velocity / speed
    n = np.array([-u[1], u[0]])
    r = obj - robot
    d2 = float(r @ r)
    ur, nr = float(u @ r), float(n @ r)
    if ur < 0:
        phi = math.pi
    elif abs(nr) < 1e-12:
        phi = 0.0
    else:
        s = d2 / (2.0 * nr)
        phi = math.acos(max(-1.0, min(1.0, (2 * s * s - d2) / (2 * s * s))))
    return (phi / (math.pi / 2)) ** 2


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


@dataclass
class _Script:
    """A path y(x) along the local x axis, a speed profile, static objects, a carried one."""

    path: Callable[[float], float]
    speed: Callable[[float, float], float]  # (t, x) -> commanded speed, or < 0 to end
    objects: dict[int, tuple[str, np.ndarray]]
    carried: int | None = None
    target: int | None = None  # collision: the robot stops on touching it


def _run(
    situation: Situation, script: _Script, rng: np.random.Generator, duration_s: float
) -> Episode:
    dt = 1.0 / RATE_HZ
    heading = rng.uniform(-math.pi, math.pi)
    origin = rng.uniform(-0.5, 0.5, size=2)
    x = 0.0
    t = 0.0
    contact: float | None = None
    stopped_at: float | None = None
    frames: list[tuple[float, dict[int, GestaltSample]]] = []
    previous = np.array([x, script.path(x)])
    while t <= duration_s:
        v = 0.0 if stopped_at is not None else max(0.0, script.speed(t, x))
        slope = (script.path(x + 1e-4) - script.path(x - 1e-4)) / 2e-4
        x += v * dt / math.sqrt(1.0 + slope * slope)
        local = np.array([x, script.path(x)])
        velocity_local = (local - previous) / dt
        previous = local
        robot = _rotate(local[None], heading)[0] + origin
        velocity = _rotate(velocity_local[None], heading)[0]
        measured_velocity = velocity + rng.normal(0.0, VELOCITY_NOISE, size=2)
        measured_speed = float(np.hypot(*measured_velocity))
        samples: dict[int, GestaltSample] = {}
        for object_id, (_, position_local) in script.objects.items():
            carried = object_id == script.carried
            position = (
                robot + _rotate(np.array([[0.35, 0.0]]), heading)[0]
                if carried
                else _rotate(position_local[None], heading)[0] + origin
            )
            true_distance = float(np.hypot(*(position - robot)))
            if object_id == script.target and true_distance <= CONTACT_DISTANCE and contact is None:
                contact = t
                stopped_at = t
            distance = max(0.0, true_distance + rng.normal(0.0, DISTANCE_NOISE))
            if distance > NEAR_ROBOT_M:
                continue
            phi = continuity(robot, measured_velocity, position)
            proximity = (distance / R_D) ** 2
            e_g = 1.0 if carried else math.exp(-(0.7 * proximity + 0.3 * phi))
            samples[object_id] = GestaltSample(
                stamp=round(t, 6),
                robot_speed=measured_speed,
                distance=distance,
                common_fate=carried,
                continuity=min(phi, 4.0),
                relation_value=0.75 * e_g,  # E_s = 0: names must not matter
            )
        frames.append((round(t, 6), samples))
        t += dt
        # Collision: after contact the robot stands against the obstacle for a second.
        if script.speed(t, x) < 0 or (contact is not None and t > contact + 1.0):
            break
    names = {i: name for i, (name, _) in script.objects.items()}
    labels = {
        i: situation
        if situation is not Situation.COLLISION or i == script.target
        else Situation.AVOIDANCE
        for i in script.objects
    }
    return Episode(situation, frames, names, contact, labels)


def _bystander(rng: np.random.Generator) -> tuple[str, np.ndarray]:
    side = rng.choice([-1.0, 1.0])
    return "box", np.array([rng.uniform(0.3, 2.5), side * rng.uniform(1.1, 1.6)])


def _ramp(t: float, cruise: float, accel: float = 0.6) -> float:
    return min(cruise, 0.05 + accel * t)


def collision(rng: np.random.Generator) -> Episode:
    length = rng.uniform(1.6, 2.4)
    cruise = rng.uniform(0.2, 0.4)
    objects = {
        1: (str(rng.choice(["debris", "unknown"])), np.array([length, rng.uniform(-0.08, 0.08)])),
        2: _bystander(rng),
    }
    script = _Script(
        path=lambda x: 0.0,
        speed=lambda t, x: _ramp(t, cruise),
        objects=objects,
        target=1,
    )
    episode = _run(Situation.COLLISION, script, rng, duration_s=30.0)
    assert episode.contact_stamp is not None
    return episode


def avoidance(rng: np.random.Generator) -> Episode:
    cruise = rng.uniform(0.2, 0.4)
    first = rng.uniform(1.1, 1.5)
    obstacles = [first] + ([first + rng.uniform(1.3, 1.7)] if rng.random() < 0.5 else [])
    bumps = [
        (x_o, rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 0.8), rng.uniform(0.8, 1.0))
        for x_o in obstacles
    ]
    goal = obstacles[-1] + 1.0

    def path(x: float) -> float:
        return float(sum(a * math.exp(-(((x - x_o) / w) ** 2)) for x_o, a, w in bumps))

    objects = {
        i + 1: (str(rng.choice(["debris", "pipe", "unknown"])), np.array([x_o, 0.0]))
        for i, x_o in enumerate(obstacles)
    }
    objects[9] = _bystander(rng)
    script = _Script(
        path=path,
        speed=lambda t, x: -1.0 if x >= goal else _ramp(t, cruise),
        objects=objects,
    )
    return _run(Situation.AVOIDANCE, script, rng, duration_s=40.0)


def transportation(rng: np.random.Generator) -> Episode:
    cruise = rng.uniform(0.2, 0.4)
    brake = 0.25  # m/s²
    valve = rng.uniform(2.0, 2.8)
    stop_at = valve - rng.uniform(0.5, 0.65)
    objects: dict[int, tuple[str, np.ndarray]] = {
        1: ("pipe", np.zeros(2)),
        2: ("valve", np.array([valve, rng.uniform(-0.1, 0.1)])),
    }
    for i in range(int(rng.integers(1, 3))):
        side = rng.choice([-1.0, 1.0])
        objects[3 + i] = (
            str(rng.choice(["debris", "unknown"])),
            np.array([rng.uniform(0.6, stop_at - 0.2), side * rng.uniform(0.5, 0.8)]),
        )
    objects[9] = _bystander(rng)
    stand_s = 1.0
    state = {"stopped": math.inf}

    def speed(t: float, x: float) -> float:
        remaining = stop_at - x
        if remaining <= 0.005:
            state["stopped"] = min(state["stopped"], t)
            return -1.0 if t > state["stopped"] + stand_s else 0.0
        braking = math.sqrt(2.0 * brake * remaining)
        return min(_ramp(t, cruise), braking)

    script = _Script(path=lambda x: 0.0, speed=speed, objects=objects, carried=1)
    return _run(Situation.TRANSPORTATION, script, rng, duration_s=40.0)


GENERATORS: dict[Situation, Callable[[np.random.Generator], Episode]] = {
    Situation.TRANSPORTATION: transportation,
    Situation.AVOIDANCE: avoidance,
    Situation.COLLISION: collision,
}


def episodes(seed: int, per_situation: int) -> list[Episode]:
    rng = np.random.default_rng(seed)
    return [GENERATORS[s](rng) for _ in range(per_situation) for s in GENERATORS]


def documents(
    episode: Episode, config: SituationConfig | None = None
) -> Iterator[tuple[float, dict[int, ObjectDocument]]]:
    """Run the product's tracker over an episode: (stamp, documents of the frame)."""
    tracker = SituationTracker(config)
    for stamp, samples in episode.frames:
        yield stamp, tracker.update(stamp, samples, episode.names)
