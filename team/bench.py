"""`team bench bus`: the typed bus against raw zenoh-python, between two processes.

One-way latency is measured from the sender's wall clock carried in the
payload to the receiver's wall clock after the sample is usable (for the
typed bus: decoded and validated), on one host so the clocks agree.
Throughput is a burst of samples sent back to back. The receiver runs as a
separate process (`python -m team.bench receive ...`) with its own session.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh

from team import codec, keys
from team.bus import Bus, zenoh_config
from team.config import ZenohConfig
from team.messages import Probe, RgbdFrame

CASES = ("64B", "4KB", "rgbd_320x240", "rgbd_640x480")
BENCH_TEAM = "bench"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def make_message(case: str, seq: int) -> Probe | RgbdFrame:
    now = time.time()
    if case == "64B":
        return Probe(seq, now, b"x" * 20)
    if case == "4KB":
        return Probe(seq, now, b"x" * 4000)
    width, height = (320, 240) if case == "rgbd_320x240" else (640, 480)
    rng = np.random.default_rng(seq)
    return RgbdFrame(
        camera="wide",
        stamp=seq * 0.033,
        seq=seq,
        K=np.eye(3),
        world_T_camera=np.eye(4),
        rgb=rng.integers(0, 255, (height, width, 3), dtype=np.uint8),
        depth=rng.random((height, width), dtype=np.float32),
        sent_wall=now,
    )


def _topic(case: str) -> keys.Topic:
    return keys.CAM_WIDE if case.startswith("rgbd") else keys.Topic("bench/probe", Probe)


def receive(args: argparse.Namespace) -> None:
    """The receiving process: prints 'ready', then one JSON line of results."""
    settings = ZenohConfig(shared_memory=not args.no_shm)
    latencies: list[float] = []
    arrivals: list[float] = []
    done = threading.Event()
    total = args.n

    def record(sent_wall: float) -> None:
        now = time.time()
        latencies.append(now - sent_wall)
        arrivals.append(now)
        if len(latencies) >= total:
            done.set()

    key = keys.key(BENCH_TEAM, _topic(args.case))
    if args.side == "raw":
        session = zenoh.open(zenoh_config(settings, connect=(args.endpoint,)))

        def on_raw(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            record(struct.unpack_from("<d", data, 0)[0])

        sub = session.declare_subscriber(key, on_raw)
        print("ready", flush=True)
        done.wait(args.timeout)
        sub.undeclare()
        session.close()
    else:
        bus = Bus(BENCH_TEAM, settings, connect=(args.endpoint,))
        bus.subscribe(_topic(args.case), on_message=lambda msg: record(msg.sent_wall))
        print("ready", flush=True)
        done.wait(args.timeout)
        bus.close()
    print(json.dumps({"latencies": latencies, "arrivals": arrivals}), flush=True)


def _run_side(side: str, case: str, samples: int, shared_memory: bool) -> dict[str, Any]:
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    settings = ZenohConfig(shared_memory=shared_memory)
    burst = samples
    receiver = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "team.bench",
            "receive",
            side,
            case,
            endpoint,
            "--n",
            str(samples + burst),
            "--timeout",
            "60",
        ]
        + ([] if shared_memory else ["--no-shm"]),
        stdout=subprocess.PIPE,
        text=True,
    )
    assert receiver.stdout is not None
    topic = _topic(case)
    key = keys.key(BENCH_TEAM, topic)
    bus = Bus(BENCH_TEAM, settings, listen=(endpoint,))
    try:
        if receiver.stdout.readline().strip() != "ready":
            raise RuntimeError("bench receiver did not start")
        if side == "raw":
            raw_pub = bus.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
            )
            size = len(codec.encode(make_message(case, 0)))
            filler = bytes(max(size - 8, 0))

            def send(seq: int) -> None:
                raw_pub.put(struct.pack("<d", time.time()) + filler)
        else:
            pub = bus.publisher(topic)
            pub._publisher = bus.session.declare_publisher(  # block, not drop, in a bench burst
                key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
            )
            prepared = [make_message(case, i) for i in range(4)]

            def send(seq: int) -> None:
                # Re-stamp a prepared message: the bench measures the bus, not the RNG.
                pub.put(dataclasses.replace(prepared[seq % 4], sent_wall=time.time()))

        time.sleep(1.0)  # the receiver's subscription reaches the publisher
        for seq in range(samples):  # latency: spaced samples
            send(seq)
            time.sleep(0.004)
        burst_start = time.time()
        for seq in range(burst):  # throughput: back to back
            send(samples + seq)
        out, _ = receiver.communicate(timeout=120)
    finally:
        bus.close()
        if receiver.poll() is None:
            receiver.kill()
    result = json.loads(out.strip().splitlines()[-1])
    lat = sorted(result["latencies"][:samples])
    arrivals = result["arrivals"][samples:]
    payload = len(codec.encode(make_message(case, 0)))
    stats: dict[str, Any] = {"received": len(result["latencies"]), "payload_bytes": payload}
    if lat:
        stats["p50_us"] = round(statistics.median(lat) * 1e6, 1)
        stats["p99_us"] = round(lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e6, 1)
    if len(arrivals) > 1:
        span = max(arrivals[-1] - burst_start, 1e-9)
        stats["throughput_msg_s"] = round(len(arrivals) / span, 1)
        stats["throughput_mb_s"] = round(len(arrivals) * payload / span / 1e6, 1)
    return stats


def bench_bus(*, samples: int = 300, shared_memory: bool = True) -> dict[str, Any]:
    report: dict[str, Any] = {"samples": samples, "shared_memory": shared_memory, "cases": {}}
    for case in CASES:
        raw = _run_side("raw", case, samples, shared_memory=False)
        typed = _run_side("typed", case, samples, shared_memory)
        ratio = {}
        for metric in ("p50_us", "p99_us"):
            if metric in raw and metric in typed:
                ratio[metric] = round(typed[metric] / raw[metric], 3)
        report["cases"][case] = {"raw": raw, "typed": typed, "typed_over_raw": ratio}
        print(
            f"bench bus {case}: raw {raw.get('p50_us')} us, typed {typed.get('p50_us')} us",
            file=sys.stderr,
        )
    return report


def _main() -> None:
    parser = argparse.ArgumentParser(prog="python -m team.bench")
    sub = parser.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("receive")
    rec.add_argument("side", choices=("raw", "typed"))
    rec.add_argument("case", choices=CASES)
    rec.add_argument("endpoint")
    rec.add_argument("--n", type=int, required=True)
    rec.add_argument("--timeout", type=float, default=60.0)
    rec.add_argument("--no-shm", action="store_true")
    receive(parser.parse_args())


if __name__ == "__main__":
    _main()


def bench_e2e(
    *, duration_s: float = 30.0, warmup_s: float = 20.0, config: str | None = None
) -> dict[str, Any]:
    """Camera stamp -> warning received, with the whole team running on this machine.

    Starts `team up` (its own process tree), subscribes to P/warning as an
    outside tool would, and measures wall time from the frame's send time
    (carried in the warning) to the warning's arrival here.
    """
    import os
    import signal

    from team.config import load_team_config

    team = load_team_config(config)
    endpoint = team.zenoh.listen[0]
    cmd = [sys.executable, "-m", "team.cli", "up", "--duration", str(warmup_s + duration_s + 5)]
    if config:
        cmd += ["--config", config]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    latencies: list[float] = []
    levels: dict[str, int] = {}
    measuring = threading.Event()

    def on_warning(sample: zenoh.Sample) -> None:
        from team.messages import DangerWarning

        try:
            warning = codec.decode_as(DangerWarning, sample.payload.to_bytes())
        except codec.DecodeError:
            return
        if measuring.is_set() and warning.frame_sent_wall > 0:
            latencies.append(time.time() - warning.frame_sent_wall)
            levels[warning.level.value] = levels.get(warning.level.value, 0) + 1

    time.sleep(2.0)
    session = zenoh.open(zenoh_config(ZenohConfig(), connect=(endpoint,)))
    try:
        sub = session.declare_subscriber(keys.key(team.team, keys.WARNING), on_warning)
        time.sleep(warmup_s)
        measuring.set()
        time.sleep(duration_s)
        measuring.clear()
        sub.undeclare()
    finally:
        session.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    lat = sorted(latencies)
    result: dict[str, Any] = {"warnings": len(lat), "levels": levels, "duration_s": duration_s}
    if lat:
        result["p50_ms"] = round(statistics.median(lat) * 1e3, 2)
        result["p99_ms"] = round(lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e3, 2)
        result["rate_hz"] = round(len(lat) / duration_s, 2)
    return result
