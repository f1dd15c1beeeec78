"""Shared fixtures: the repo root, a child-process environment, free ports."""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FIXTURES = REPO / "tests" / "fixtures"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture
def child_env() -> dict[str, str]:
    """Environment for `team` child processes: the repo importable (tests.fixtures too)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def team_cmd() -> list[str]:
    return [sys.executable, "-m", "team.cli"]


@pytest.fixture
def port() -> int:
    return free_port()
