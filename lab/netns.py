"""A second host for `team chaos`: one agent in a network namespace, its link cut on demand.

As tests/team/test_hosts.py does: a namespace joined to this one by a veth pair on
TEST-NET-2 addresses (198.51.100.0/24, free of the test's TEST-NET-1). The launcher
listens on its end too; the local view runs in the namespace (`team run local_view
--connect`), outside the launcher, so chaos never kills it — it only cuts its link
(`ip link set ... down`) for `cut_s` and brings it back. Frames then cross a network:
the run sets `zenoh.frame_ring=false`, as a team across hosts does. Without root or
iproute2 nothing is made and the reason is reported instead.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lab.running import free_port

HOST_ADDR, REMOTE_ADDR = "198.51.100.1", "198.51.100.2"
#: The agent that runs on the second host: its base commands cross the link.
REMOTE_AGENT = "local_view"


@dataclass
class Link:
    """The veth pair to the namespace where `agent` runs; `cut` / `restore` it."""

    namespace: str
    host_dev: str
    agent: str
    port: int
    config: str | None
    overrides: list[str]
    cut_s: float = 3.0
    process: subprocess.Popen[bytes] | None = None
    log_path: Path | None = None
    _log: Any = field(default=None, repr=False)

    def start(self, running: Any) -> None:
        """Start the agent on the far host, connected to the launcher over the link."""
        cmd = ["ip", "netns", "exec", self.namespace, sys.executable, "-m", "team.cli"]
        cmd += ["run", self.agent, "--connect", f"tcp/{HOST_ADDR}:{self.port}"]
        if self.config:
            cmd += ["--config", self.config]
        for item in self.overrides:
            cmd += ["--set", item]
        self.log_path = Path(running.run_dir) / f"{self.agent}.remote.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("ab")
        self.process = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )

    def cut(self) -> None:
        _ip("link", "set", self.host_dev, "down")

    def restore(self) -> None:
        _ip("link", "set", self.host_dev, "up")

    def stop(self) -> None:
        proc = self.process
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        if self._log is not None:
            self._log.close()


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


def why_not() -> str | None:
    """Why no namespace can be made here, or None."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed"
    return None


@contextlib.contextmanager
def remote_agent(config: str | None) -> Iterator[tuple[Link | None, str, list[str]]]:
    """(the link or None, what was done or why not, the team overrides it needs)."""
    reason = why_not()
    if reason is not None:
        yield None, f"skipped: {reason}", []
        return
    tag = f"{os.getpid() % 100000}"
    ns, host_dev, far_dev = f"gtch{tag}", f"gtcha{tag}", f"gtchb{tag}"
    try:
        _ip("netns", "add", ns)
    except subprocess.CalledProcessError as exc:
        yield None, f"skipped: cannot create a network namespace: {exc.stderr.decode().strip()}", []
        return
    port = free_port()
    overrides = [
        f'zenoh.listen=["tcp/127.0.0.1:{port}", "tcp/{HOST_ADDR}:{port}"]',
        f'zenoh.connect=["tcp/127.0.0.1:{port}"]',
        "zenoh.frame_ring=false",
    ]
    link = Link(ns, host_dev, REMOTE_AGENT, port, config, list(overrides))
    try:
        _ip("link", "add", host_dev, "type", "veth", "peer", "name", far_dev)
        _ip("link", "set", far_dev, "netns", ns)
        _ip("addr", "add", f"{HOST_ADDR}/24", "dev", host_dev)
        _ip("link", "set", host_dev, "up")
        _ip("-n", ns, "addr", "add", f"{REMOTE_ADDR}/24", "dev", far_dev)
        _ip("-n", ns, "link", "set", far_dev, "up")
        _ip("-n", ns, "link", "set", "lo", "up")
        note = f"{REMOTE_AGENT} on a second host (netns {ns}), its link cut for {link.cut_s:g} s"
        yield link, note, [*overrides, f"agents.{REMOTE_AGENT}.enabled=false"]
    finally:
        link.stop()
        with contextlib.suppress(subprocess.CalledProcessError, subprocess.TimeoutExpired):
            _ip("link", "del", host_dev)
        with contextlib.suppress(subprocess.CalledProcessError, subprocess.TimeoutExpired):
            _ip("netns", "del", ns)
