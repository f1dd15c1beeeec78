"""A console killed with SIGKILL leaves a recording that loads up to its last second.

Nothing an agent recorded before it died is lost (DESIGN §10): the file sink writes as
it goes, so a console that gets no chance to close its file still leaves every sample
in it — only the footer (rerun's index) is missing, so `rrd verify` passes with
`--check-footers=false`. The console the launcher starts next records beside it and
seals it (`rerun rrd merge`, footer written); then the full `rrd verify` passes and
rerun's reader finds what came until about a second before the kill.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rerun.chunk import RrdReader

from agents.console.options import console_overrides
from team.bus import Bus
from tests.console.test_recording import (
    TEAM,
    console_process,
    play_team,
    team_bus,  # noqa: F401 - the fixture
    timeline_values,
)

PLAYED_S = 6.0
RATE_HZ = 10.0


def test_a_killed_console_leaves_a_recording_readable_to_its_last_second(
    team_bus: tuple[Bus, str],  # noqa: F811 - the fixture
    tmp_path: Path,
    child_env: dict[str, str],
) -> None:
    bus, endpoint = team_bus
    rrd = tmp_path / "killed.rrd"
    console = console_process(
        endpoint, console_overrides(False, str(rrd), False, team=TEAM), child_env, tmp_path
    )
    try:
        console.wait_for("recording the run to")
        play_team(bus, seconds=PLAYED_S, rate_hz=RATE_HZ)
        time.sleep(1.0)  # the console's loop has drained what was played
        os.killpg(console.proc.pid, signal.SIGKILL)  # no flush, no footer
        console.proc.wait(timeout=20)
    finally:
        console.stop()
    assert console.proc.returncode == -signal.SIGKILL

    rerun_cli = Path(sys.executable).with_name("rerun")

    def verify(*flags: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(rerun_cli), "rrd", "verify", *flags, str(rrd)],
            capture_output=True,
            text=True,
            timeout=60,
        )

    unsealed = verify("--check-footers=false")
    assert unsealed.returncode == 0, unsealed.stderr  # every sample there, readable

    # The restarted console: a new file beside, and the killed one's sealed.
    after = console_process(
        endpoint, console_overrides(False, str(rrd), False, team=TEAM), child_env, tmp_path
    )
    try:
        where = after.line(after.wait_for("recording the run to"))
        assert str(tmp_path / "killed.1.rrd") in where
        deadline = time.monotonic() + 90
        while verify().returncode != 0 and time.monotonic() < deadline:
            time.sleep(1.0)
    finally:
        after.stop()
    sealed = verify()
    assert sealed.returncode == 0, sealed.stderr
    (stamps,) = timeline_values(RrdReader(rrd), "/worker/state", ("sim_time",))
    last_played = (PLAYED_S * RATE_HZ - 1) / RATE_HZ
    assert stamps, "the recording holds the working robot's state"
    last_s = max(stamps).total_seconds()  # the sim_time timeline holds durations
    assert last_s >= last_played - 1.0, (last_s, last_played)


def test_the_recording_goes_on_in_whole_segments_that_together_hold_the_run(
    team_bus: tuple[Bus, str],  # noqa: F811 - the fixture
    tmp_path: Path,
    child_env: dict[str, str],
) -> None:
    bus, endpoint = team_bus
    rrd = tmp_path / "run.rrd"
    overrides = [
        *console_overrides(False, str(rrd), False, team=TEAM),
        "agents.console.settings.record_segment_s=1.5",
    ]
    console = console_process(endpoint, overrides, child_env, tmp_path)
    try:
        console.wait_for("recording the run to")
        play_team(bus, seconds=PLAYED_S, rate_hz=RATE_HZ)
        console.wait_for("the run goes on in")
    finally:
        code = console.stop()
    assert code == 0, console.output()
    files = sorted(tmp_path.glob("run*.rrd"), key=lambda p: p.stat().st_mtime)
    assert len(files) >= 2, files
    rerun_cli = Path(sys.executable).with_name("rerun")
    verify = subprocess.run(
        [str(rerun_cli), "rrd", "verify", *map(str, files)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert verify.returncode == 0, verify.stderr  # every segment closed whole, footer and all
    stamps = sorted(
        s.total_seconds()
        for f in files
        for s in timeline_values(RrdReader(f), "/worker/state", ("sim_time",))[0]
    )
    last_played = (PLAYED_S * RATE_HZ - 1) / RATE_HZ
    assert stamps[0] <= 1.0 and stamps[-1] >= last_played - 0.5, (stamps[0], stamps[-1])
