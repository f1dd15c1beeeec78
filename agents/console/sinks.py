"""Open the rerun sinks a `SinkPlan` asks for: a native viewer, the web viewer, a file.

A sink that cannot open (no `rerun` binary, a port in use) never stops the
console: it says why and records to the file instead, so the run is kept.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import threading
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rerun as rr

from agents.console.config import ConsoleConfig
from agents.console.options import SinkPlan

log = logging.getLogger("console.sinks")


@dataclass
class OpenedSinks:
    lines: list[str] = field(default_factory=list)  # what to tell the operator
    record_path: Path | None = None
    # The file is the only sink: the recording may go on in a new file (next_segment).
    file_only: bool = False
    # Sealing the file of the console that ran before this one (it was killed).
    sealing: threading.Thread | None = None
    web_url: str | None = None
    viewer_url: str | None = None


def rerun_executable() -> str | None:
    """The venv's `rerun` binary next to this interpreter, else one on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")


def port_open(port: int, timeout_s: float = 0.5) -> bool:
    """Whether something accepts TCP connections on localhost:port."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            return True
    except OSError:
        return False


def web_viewer_url(web_port: int, grpc_uri: str) -> str:
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(grpc_uri, safe='')}"


def unused_path(path: Path) -> Path:
    """`path`, or team.1.rrd, team.2.rrd, ... beside it: a console the launcher restarted
    must not overwrite what the one before it recorded (DESIGN §10, nothing lost)."""
    candidate, n = path, 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}.{n}{path.suffix}")
    return candidate


def seal(path: Path) -> bool:
    """Give a killed console's recording its footer (the index rerun's tools expect).

    Every sample a killed console wrote is in its file, but without the footer that a
    clean close adds `rerun rrd verify` refuses it. `rerun rrd merge` reads it as a
    stream and writes it whole, footer included; the copy then replaces it. False when
    no `rerun` binary is there or the merge failed (the file stays as it was).
    """
    executable = rerun_executable()
    if executable is None:
        return False
    sealed = path.with_name(f"{path.name}.sealing")
    try:
        done = subprocess.run(
            [executable, "rrd", "merge", str(path), "-o", str(sealed)],
            capture_output=True,
            timeout=600,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.warning("cannot seal %s: %s", path, exc)
        return False
    if done.returncode != 0:
        sealed.unlink(missing_ok=True)
        log.warning("cannot seal %s: %s", path, done.stderr.decode(errors="replace")[-300:])
        return False
    os.replace(sealed, path)
    return True


def seal_predecessor(path: Path, chosen: Path) -> threading.Thread | None:
    """When `chosen` is not `path`, a console ran before: seal its file, beside the run."""
    if chosen == path:
        return None
    previous = path if chosen.stem == f"{path.stem}.1" else None
    if previous is None:
        n = int(chosen.stem.rsplit(".", 1)[1]) - 1
        previous = path.with_name(f"{path.stem}.{n}{path.suffix}")
    thread = threading.Thread(target=seal, args=(previous,), name="seal", daemon=True)
    thread.start()
    return thread


def open_sinks(
    recording: rr.RecordingStream,
    plan: SinkPlan,
    config: ConsoleConfig,
    default_record_path: Path,
) -> OpenedSinks:
    opened = OpenedSinks(lines=list(plan.notes))
    sinks: list[Any] = []
    record_path = plan.record_path
    if plan.viewer:
        try:
            executable = rerun_executable()
            # The recording must be named: without it rerun checks the (absent) global one,
            # finds it disabled and silently spawns nothing.
            rr.spawn(
                port=config.viewer_port,
                connect=False,
                recording=recording,
                executable_path=executable,
                hide_welcome_screen=True,
            )
            # rerun only warns when the viewer dies at start (a display it cannot open); a
            # sink that never connects would then hold every stop for seconds. Check first.
            if not port_open(config.viewer_port):
                raise RuntimeError(f"the viewer is not listening on port {config.viewer_port}")
            url = f"rerun+http://127.0.0.1:{config.viewer_port}/proxy"
            sinks.append(rr.GrpcSink(url))
            opened.viewer_url = url
            opened.lines.append(f"viewer spawned, streaming to {url}")
        except Exception as exc:  # a missing binary, no display, a busy port: keep a file
            opened.lines.append(f"cannot spawn a viewer ({type(exc).__name__}: {exc})")
            record_path = record_path or default_record_path
    if plan.serve:
        try:
            server = rr.GrpcServerSink(
                bind_ip="127.0.0.1",
                port=config.grpc_port,
                server_memory_limit=config.server_memory_limit,
            )
            rr.serve_web_viewer(web_port=config.web_port, open_browser=False, connect_to=server.uri)
            sinks.append(server)
            opened.web_url = web_viewer_url(config.web_port, server.uri)
            opened.lines.append(f"web viewer at {opened.web_url} (gRPC {server.uri})")
        except Exception as exc:
            opened.lines.append(f"cannot serve the web viewer ({type(exc).__name__}: {exc})")
            record_path = record_path or default_record_path
    if record_path is not None:
        wanted, record_path = record_path, unused_path(record_path)
        opened.sealing = seal_predecessor(wanted, record_path)
        record_path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(record_path))
        opened.record_path = record_path
        opened.lines.append(f"recording the run to {record_path}")
    recording.set_sinks(*sinks)
    opened.file_only = record_path is not None and len(sinks) == 1
    return opened


def next_segment(recording: rr.RecordingStream, opened: OpenedSinks) -> Path | None:
    """Go on in a new file beside the current one (the old one closes, footer written)."""
    if not opened.file_only or opened.record_path is None:
        return None
    first = opened.record_path
    stem = first.stem.split(".", 1)[0]  # team.3.rrd -> team
    path = unused_path(first.with_name(f"{stem}{first.suffix}"))
    recording.set_sinks(rr.FileSink(path))
    opened.record_path = path
    return path
