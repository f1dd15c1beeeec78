"""The team as a process tree a lab tool starts and stops (`team bench team`, `team chaos`,
`team soak`).

Each run gets its own port (other teams — tests, other people's runs — may hold the
default one), so the port also marks every process of the run: whatever still has it
in its command line after the launcher is gone is an orphan. The per-agent sampling
(CPU from /proc, RSS, the status queryable) is `team bench team`'s (lab.bench.team).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from team.config import TeamConfig, load_team_config

# What the launcher prints once every agent's liveliness token is up.
ANNOUNCED = re.compile(r"\[team\] all (\d+) agents announced themselves")
# The launcher's lines about standbys (team.launcher, team.agent).
STANDBY_READY = re.compile(r"\| agent (\S+) standby ready")
STANDBY_USED = re.compile(r"\[team\] (\S+): its standby takes over")


@dataclass
class RunningTeam:
    """A `team up` this process started: its config, endpoint and launcher output."""

    team: TeamConfig
    endpoint: str
    port: int
    process: subprocess.Popen[str]
    run_dir: Path
    announced: threading.Event = field(default_factory=threading.Event)
    tail: list[str] = field(default_factory=list)
    # Agents whose standby process is ready to take over (launcher.standby), by its output.
    standby_ready: set[str] = field(default_factory=set)
    started: float = field(default_factory=time.monotonic)
    # Seconds from the launch to the launcher's "all announced" line.
    startup_s: float | None = None

    def wait_standbys(self, timeout_s: float) -> float:
        """Wait until every agent the launcher runs has a standby ready; seconds waited."""
        if not self.team.launcher.standby:
            return 0.0
        wanted = {n for n, s in self.team.agents.items() if s.enabled}
        started = time.monotonic()
        while not wanted <= self.standby_ready and time.monotonic() - started < timeout_s:
            time.sleep(0.2)
        return round(time.monotonic() - started, 2)

    def wait_announced(self) -> None:
        if not self.announced.wait(self.team.launcher.ready_timeout_s + 10):
            raise RuntimeError("the team did not announce itself: " + " / ".join(self.tail[-5:]))


def free_port() -> int:
    """A TCP port on the loopback nobody holds now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def processes_of_run(port: int, exclude: Sequence[int] = ()) -> list[dict[str, object]]:
    """Every process whose command line names the run's port (its agents carry it)."""
    marker = re.compile(rf":{port}(?!\d)")
    found: list[dict[str, object]] = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in exclude or int(entry.name) == os.getpid():
            continue
        with contextlib.suppress(OSError):
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state, ppid = (entry / "stat").read_text().rsplit(")", 1)[1].split()[:2]
            if marker.search(cmdline) and state != "Z":
                found.append(
                    {"pid": int(entry.name), "ppid": int(ppid), "cmdline": cmdline.strip()[:200]}
                )
    return found


@contextlib.contextmanager
def running_team(
    config: str | None,
    overrides: Sequence[str] = (),
    *,
    duration_s: float = 24 * 3600,
    record: bool = True,
) -> Iterator[RunningTeam]:
    """`team up` in its own session on a port of its own, the console recording into the run's
    directory when `record`; SIGINT (then SIGKILL) at the end."""
    given = [o for o in overrides if o.startswith("zenoh.listen=")]
    if given:  # the caller chose the endpoints (lab.netns: a second address)
        port = int(re.findall(r":(\d+)", given[-1])[0])
    else:
        port = free_port()
        overrides = (*overrides, f'zenoh.listen=["tcp/127.0.0.1:{port}"]')
    team = load_team_config(config, overrides)
    run_dir = Path(team.launcher.runs_dir) / f"endurance-{port}-{int(time.time())}"
    cmd = [sys.executable, "-m", "team.cli", "up", "--duration", str(duration_s)]
    if record:
        cmd += ["--record", str(run_dir / "team.rrd")]
    if config:
        cmd += ["--config", config]
    for item in overrides:
        cmd += ["--set", item]
    started = time.monotonic()
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        text=True,
    )
    running = RunningTeam(team, team.zenoh.listen[0], port, proc, run_dir, started=started)

    def read_launcher() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            running.tail.append(line.rstrip())
            del running.tail[:-200]
            if not running.announced.is_set() and ANNOUNCED.search(line):
                running.startup_s = time.monotonic() - running.started
                running.announced.set()
            if (ready := STANDBY_READY.search(line)) is not None:
                running.standby_ready.add(ready.group(1))
            elif (used := STANDBY_USED.search(line)) is not None:
                running.standby_ready.discard(used.group(1))

    reader = threading.Thread(target=read_launcher, daemon=True)
    reader.start()
    try:
        yield running
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        reader.join(timeout=5)
        if proc.stdout is not None:
            proc.stdout.close()
