"""Small hand-made sites for the simulator tests."""

from __future__ import annotations

import math

import pytest

from agents.worker_sim.layout import Layout, PlacedObject, Task
from agents.worker_sim.site import Site
from team.messages import Situation


def make_layout(
    *objects: PlacedObject, robot=(-0.8, 0.0, 0.0), local=(0.9, -1.0, math.pi / 2)
) -> Layout:
    return Layout(
        scenario="test",
        situation=Situation.TRANSPORTATION,
        seed=0,
        objects=tuple(objects),
        robot_start=robot,
        local_start=local,
        task=Task(),
    )


def crate(name: str = "crate", xy=(0.5, 0.4), yaw: float = 0.3) -> PlacedObject:
    return PlacedObject(name, "crate", xy, yaw, (0.62, 0.45, 0.25), 1.0, 7)


def pipe(name: str = "pipe", xy=(0.0, 0.0), yaw: float = math.pi / 2) -> PlacedObject:
    return PlacedObject(name, "pipe", xy, yaw, (0.55, 0.57, 0.6), 1.0, 3)


@pytest.fixture
def crate_site():
    with Site(make_layout(crate())) as site:
        yield site
