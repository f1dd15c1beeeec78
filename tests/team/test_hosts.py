"""Two hosts: network namespaces joined by a veth pair, one agent on each.

The test builds the hosts itself (as root) on TEST-NET-1 addresses and removes
them afterwards; without root or iproute2 it skips, saying why.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import FIXTURES
from tests.team.harness import make_team_certs, mtls_overrides

pytestmark = pytest.mark.netns

CONFIG = FIXTURES / "test_team.toml"
ADDR_A, ADDR_B = "192.0.2.1", "192.0.2.2"


def make_mtls(tmp_path: Path) -> list[str]:
    """The test team's certificates in tmp_path; the `--set` arguments that use them."""
    certs = tmp_path / "certs"
    make_team_certs(CONFIG, certs)
    return mtls_overrides(certs)


def sh(*cmd: str) -> None:
    subprocess.run(cmd, check=True, capture_output=True, timeout=30)


@pytest.fixture
def hosts() -> Iterator[tuple[str, str]]:
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    if shutil.which("ip") is None:
        pytest.skip("iproute2 ('ip') is not installed")
    tag = f"{os.getpid() % 100000}"
    ns_a, ns_b = f"gta{tag}", f"gtb{tag}"
    veth_a, veth_b = f"gtva{tag}", f"gtvb{tag}"
    try:
        sh("ip", "netns", "add", ns_a)
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot create a network namespace here: {exc.stderr.decode().strip()}")
    try:
        sh("ip", "netns", "add", ns_b)
        sh("ip", "link", "add", veth_a, "type", "veth", "peer", "name", veth_b)
        sh("ip", "link", "set", veth_a, "netns", ns_a)
        sh("ip", "link", "set", veth_b, "netns", ns_b)
        for ns, dev, addr in ((ns_a, veth_a, ADDR_A), (ns_b, veth_b, ADDR_B)):
            sh("ip", "-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        yield ns_a, ns_b
    finally:
        for ns in (ns_a, ns_b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def team_run(
    ns: str, agent: str, listen: str, connect: str, env: dict[str, str], *extra: str
) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            "ip",
            "netns",
            "exec",
            ns,
            sys.executable,
            "-m",
            "team.cli",
            "run",
            agent,
            "--config",
            str(CONFIG),
            "--listen",
            listen,
            "--connect",
            connect,
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,
    )


@pytest.mark.parametrize("security", ["off", "mtls"])
def test_agents_on_two_hosts_exchange_messages(
    hosts: tuple[str, str], child_env: dict[str, str], tmp_path: Path, security: str
) -> None:
    ns_a, ns_b = hosts
    port = 7447
    # Under mtls both hosts read one certificates dir: the namespaces share the disk.
    extra = make_mtls(tmp_path) if security == "mtls" else []
    pinger = team_run(
        ns_a, "pinger", f"tcp/{ADDR_A}:{port}", f"tcp/{ADDR_B}:{port}", child_env, *extra
    )
    echo = team_run(ns_b, "echo", f"tcp/{ADDR_B}:{port}", f"tcp/{ADDR_A}:{port}", child_env, *extra)
    try:
        deadline = time.monotonic() + 40
        pongs = 0
        status: dict[str, object] = {}
        # Under mtls a peer relays nothing for a client (only the launcher's router may,
        # DESIGN §10), so the tool on host A asks each host's agent over the link itself.
        ends = [ADDR_A] + ([ADDR_B] if security == "mtls" else [])
        while time.monotonic() < deadline and pongs < 10:
            time.sleep(1.0)
            for addr in ends:
                proc = subprocess.run(
                    [
                        "ip", "netns", "exec", ns_a, sys.executable, "-m", "team.cli", "status",
                        "--config", str(CONFIG), "--connect", f"tcp/{addr}:{port}", "--json",
                        *extra,
                    ],
                    capture_output=True, text=True, env=child_env, timeout=60,
                )  # fmt: skip
                if proc.returncode == 0:
                    status.update(json.loads(proc.stdout)["status"])
            pinger_status = status.get("pinger")
            if isinstance(pinger_status, dict):
                pongs = int(pinger_status["info"]["pongs"])
        assert pongs >= 10, status
        # Both agents were seen from host A, each on its own host's address space.
        assert {"pinger", "echo"} <= set(status)
    finally:
        for proc in (pinger, echo):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        outputs = [proc.communicate(timeout=20)[0] for proc in (pinger, echo)]
    assert pinger.returncode == 0 and echo.returncode == 0, outputs
    assert "agent echo stopped" in outputs[1]
