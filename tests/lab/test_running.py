"""The run's port marks its processes: what `team chaos` counts as left behind."""

from __future__ import annotations

import subprocess
import sys

from lab.running import processes_of_run
from tests.conftest import free_port


def test_a_process_naming_the_port_is_found_and_a_longer_port_is_not() -> None:
    port = free_port()
    sleeper = [sys.executable, "-c", "import time; time.sleep(60)"]
    mine = subprocess.Popen([*sleeper, f"tcp/127.0.0.1:{port}"])
    other = subprocess.Popen([*sleeper, f"tcp/127.0.0.1:{port}1"])
    try:
        found = {p["pid"] for p in processes_of_run(port)}
        assert mine.pid in found and other.pid not in found
    finally:
        for proc in (mine, other):
            proc.kill()
            proc.wait()
    assert mine.pid not in {p["pid"] for p in processes_of_run(port)}
