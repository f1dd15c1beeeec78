"""Run `team up` as a real process for integration tests and read what it prints."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import zenoh

from team.bus import zenoh_config
from team.config import TeamConfig, ZenohConfig, load_team_config
from team.security import make_certificates, member_names, session_security


class TeamProcess:
    """`team up` (or another `team` command) in its own session; lines collected in a
    thread; stopped with SIGINT."""

    def __init__(
        self,
        args: Sequence[str],
        env: dict[str, str],
        cwd: Path,
        endpoint: str = "",
        command: str = "up",
    ) -> None:
        self.endpoint = endpoint  # where the launcher listens, for clients of the test
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "team.cli", command, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
            cwd=cwd,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def line(self, index: int) -> str:
        with self._cond:
            return self.lines[index]

    def wait_for(self, text: str, timeout: float = 60.0, start: int = 0) -> int:
        """Index of the first line at or after `start` containing `text`."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for i in range(start, len(self.lines)):
                    if text in self.lines[i]:
                        return i
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None and not self._reader.is_alive():
                    tail = "\n".join(self.lines[-30:])
                    raise AssertionError(f"never saw {text!r}; last lines:\n{tail}")
                self._cond.wait(min(left, 0.2))

    def stop(self, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            code = self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGKILL)
        self._reader.join(timeout=5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return code

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)


def start_team(
    config: Path, tmp_path: Path, port: int, env: dict[str, str], *extra: str
) -> TeamProcess:
    """`team up` of `config` listening on `port`, its runs/ under `tmp_path`."""
    endpoint = f"tcp/127.0.0.1:{port}"
    return TeamProcess(
        [
            "--config",
            str(config),
            "--set",
            f'zenoh.listen=["{endpoint}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path / "runs"}"',
            *extra,
        ],
        env,
        cwd=tmp_path,
        endpoint=endpoint,
    )


def team_status(
    config: Path, endpoint: str, env: dict[str, str], cwd: Path, *extra: str
) -> dict[str, dict[str, object]]:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "team.cli",
            "status",
            "--config",
            str(config),
            "--connect",
            endpoint,
            "--json",
            *extra,
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    result: dict[str, dict[str, object]] = json.loads(proc.stdout)["status"]
    return result


def plain_session(endpoint: str) -> zenoh.Session:
    """A plain zenoh-python session, as an outside tool would open one."""
    return zenoh.open(zenoh_config(ZenohConfig(shared_memory=False), connect=(endpoint,)))


def mtls_overrides(certs_dir: Path) -> list[str]:
    """`--set` arguments that turn mutual TLS on with the certificates in `certs_dir`."""
    return ["--set", 'zenoh.security="mtls"', "--set", f'zenoh.certs_dir="{certs_dir}"']


def make_team_certs(config: Path, certs_dir: Path) -> TeamConfig:
    """Certificates for every member of `config` in `certs_dir`; the team under mtls."""
    team = load_team_config(config, mtls_overrides(certs_dir)[1::2])
    make_certificates(certs_dir, member_names(team), team=team.team)
    return team


def member_session(team: TeamConfig, name: str, endpoint: str) -> zenoh.Session:
    """A zenoh-python session with member `name`'s certificate, as its tool would open."""
    settings = dataclasses.replace(team.zenoh, shared_memory=False)
    return zenoh.open(
        zenoh_config(settings, connect=(endpoint,), security=session_security(team, name))
    )


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); read its state.
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split()[2]
    except FileNotFoundError:
        return False
    return state != "Z"
