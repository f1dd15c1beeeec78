"""A flood of malformed payloads: dropped, counted, logged once; the agent keeps working."""

from __future__ import annotations

import time
from pathlib import Path

import msgpack
import numpy as np
import zenoh

from team import codec
from team.messages import Probe
from tests.conftest import FIXTURES
from tests.team.harness import TeamProcess, plain_session, team_status

CONFIG = FIXTURES / "test_team.toml"


def malformed_payloads() -> list[bytes]:
    good = msgpack.unpackb(codec.encode(Probe(1, time.time(), b"x")))
    rng = np.random.default_rng(0)
    variants = [
        bytes(rng.integers(0, 256, 64, dtype=np.uint8)),  # random bytes
        msgpack.packb({**good, "_schema": "rgbd_frame"}),  # wrong schema
        msgpack.packb({**good, "_v": 42}),  # wrong version
        msgpack.packb({**good, "sent_wall": float("nan")}),  # NaN field
        msgpack.packb({**good, "seq": "one"}),  # wrong type
        msgpack.packb({k: v for k, v in good.items() if k != "seq"}),  # missing field
    ]
    oversized = msgpack.packb({**good, "payload": b"x" * (65 * 1024 * 1024)})
    return [variants[i % len(variants)] for i in range(300)] + [oversized]


def test_flood_of_malformed_payloads(tmp_path: Path, port: int, child_env: dict[str, str]) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    team = TeamProcess(
        [
            "--config",
            str(CONFIG),
            "--set",
            f'zenoh.listen=["{endpoint}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path}"',
        ],
        child_env,
        cwd=tmp_path,
    )
    try:
        team.wait_for("all 2 agents announced themselves")
        before = team_status(CONFIG, endpoint, child_env, tmp_path)
        echoed_before = int(before["echo"]["info"]["echoed"])  # type: ignore[index]

        session = plain_session(endpoint)
        publisher = session.declare_publisher(
            "team/test/test/ping", congestion_control=zenoh.CongestionControl.BLOCK
        )
        time.sleep(0.5)
        for payload in malformed_payloads():
            publisher.put(payload)
        time.sleep(1.5)
        publisher.undeclare()
        session.close()

        after = team_status(CONFIG, endpoint, child_env, tmp_path)  # it still answers
        counters = after["echo"]["counters"]
        assert counters["dropped_malformed"] == 301, counters  # type: ignore[index]
        assert int(after["echo"]["info"]["echoed"]) > echoed_before  # good pings go on
        time.sleep(1.0)
        later = team_status(CONFIG, endpoint, child_env, tmp_path)
        assert int(later["echo"]["info"]["echoed"]) > int(after["echo"]["info"]["echoed"])  # type: ignore[index]
        assert later["echo"]["pid"] == before["echo"]["pid"]  # never restarted
    finally:
        assert team.stop() == 0
    drop_lines = [line for line in team.lines if "echo |" in line and "dropped a sample" in line]
    # Rate-limited: one line per fault kind per 5 s, not one per sample.
    assert 1 <= len(drop_lines) <= 12, drop_lines
