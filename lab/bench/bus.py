"""`team bench bus`: the typed bus against raw zenoh-python, between two processes.

Raw and typed samples travel through the same pair of sessions, interleaved
one by one with the same pacing and the same payload size, so both meet the
same machine load; the first `WARMUP` of each are not counted. One-way latency
runs from the sender's wall clock carried in the payload (taken before the
typed message is even built) to the receiver's wall clock once the sample is
usable: for raw, its bytes in hand; for typed, decoded and validated. Each
case runs with the team's transport (shared memory on: typed frames go through
the bus's pool, raw payloads over 3 kB through Zenoh's own) and over plain TCP
loopback (the reference of issue #2's frame targets), in
fresh processes per repetition; the report gives the median over repetitions
of each percentile. Throughput is a burst of samples sent back to back.

The receiver runs as a separate process (`python -m lab.bench.bus receive ...`)
with its own session.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import zenoh

from lab.running import free_port, running_team
from team import access, codec, keys
from team import security as security_module
from team.bus import Bus, zenoh_config
from team.config import ZenohConfig
from team.frame_ring import RING_SLOTS
from team.messages import Probe, RgbdFrame
from team.security import SessionSecurity

CASES = ("64B", "4KB", "rgbd_320x240", "rgbd_640x480")
BENCH_TEAM = "bench"
# Samples of each kind sent before the measured ones: connection set-up, first
# page faults and the first SHM chunk are not what the bench is about.
WARMUP = 30
# Gap between two samples (raw and typed alternate): each arrives to a quiet bus.
PACING_S = 0.004
# Frames in a throughput burst are capped: 300 frames of 2 MB over TCP take seconds.
FRAME_BURST = 100
# Issue #2: typed within this factor of raw for small payloads, and frame p50s (us).
SMALL_RATIO_TARGET = 1.2
FRAME_P50_TARGET_US = {"rgbd_320x240": 280.0, "rgbd_640x480": 490.0}
# The raw header: send wall time and sequence number.
_RAW_HEADER = struct.Struct("<dQ")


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


def _raw_key(case: str) -> str:
    return keys.key(BENCH_TEAM, _topic(case)) + "/raw"


# Under `--security mtls` the two bench processes are members of a team of two,
# with certificates of a CA made for the run and rules from their own table rows.
BENCH_SENDER, BENCH_RECEIVER = "bench_sender", "bench_receiver"


def _bench_security(certs: Path | None, name: str) -> SessionSecurity | None:
    """Member `name`'s TLS identity and the bench team's rules; None for a plain run."""
    if certs is None:
        return None
    rows = tuple(
        access.KeyAccess(key, put=(BENCH_SENDER,), receive=(BENCH_RECEIVER,))
        for case in CASES
        for key in (_topic(case).suffix, _raw_key(case).removeprefix(f"team/{BENCH_TEAM}/"))
    )
    members = [security_module.Member(n, n) for n in (BENCH_SENDER, BENCH_RECEIVER)]
    grants = security_module.grants(BENCH_TEAM, members, rows)
    cert, key = security_module.certificate_paths(certs, name)
    rules = security_module.access_control_from(grants)
    return SessionSecurity(name, certs / security_module.CA_CERT, cert, key, rules)


def _settings(shared_memory: bool, secure: bool, *, ring: bool = False) -> ZenohConfig:
    return ZenohConfig(
        shared_memory=shared_memory, security="mtls" if secure else "off", frame_ring=ring
    )


def receive(args: argparse.Namespace) -> None:
    """The receiving process: prints 'ready', then one JSON line of results.

    Results per kind: [seq, latency_s, arrival_wall] for every sample received.
    """
    certs = Path(args.certs) if args.certs else None
    settings = _settings(not args.no_shm, certs is not None, ring=args.ring)
    records: dict[str, list[tuple[int, float, float]]] = {"raw": [], "typed": []}
    done = threading.Event()
    total = args.n

    def record(kind: str, seq: int, sent_wall: float) -> None:
        now = time.time()
        got = records[kind]
        got.append((seq, now - sent_wall, now))
        if len(got) >= total and all(len(r) >= total for r in records.values()):
            done.set()

    def on_raw(sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        sent_wall, seq = _RAW_HEADER.unpack_from(data, 0)
        record("raw", seq, sent_wall)

    def on_typed(msg: Probe | RgbdFrame) -> None:
        record("typed", msg.seq, msg.sent_wall)

    identity = _bench_security(certs, BENCH_RECEIVER)
    with Bus(BENCH_TEAM, settings, connect=(args.endpoint,), security=identity) as bus:
        bus.subscribe_raw(_raw_key(args.case), on_raw)
        bus.subscribe(_topic(args.case), mode="fifo", on_message=on_typed)
        print("ready", flush=True)
        done.wait(args.timeout)
        counters = bus.stats.snapshot()[1]
    print(json.dumps({**records, "counters": counters}), flush=True)


def _percentiles(latencies: list[float]) -> dict[str, float]:
    lat = sorted(latencies)
    if not lat:
        return {}
    return {
        "p50_us": round(statistics.median(lat) * 1e6, 1),
        "p99_us": round(lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e6, 1),
    }


def _run_pair(
    case: str,
    samples: int,
    shared_memory: bool,
    certs: Path | None = None,
    frame_ring: bool = False,
) -> dict[str, Any]:
    """One repetition: raw and typed interleaved through one pair of fresh processes.

    With `certs`, both sessions run under mutual TLS with access rules (zenoh.security);
    with `frame_ring`, frames go through the one-copy ring (zenoh.frame_ring).
    """
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    settings = _settings(shared_memory, certs is not None, ring=frame_ring)
    burst = min(samples, FRAME_BURST) if case.startswith("rgbd") else samples
    if frame_ring:  # a burst longer than the ring overwrites frames before they are read
        burst = min(burst, RING_SLOTS)
    spaced = WARMUP + samples
    receiver = subprocess.Popen(
        [sys.executable, "-m", "lab.bench.bus", "receive", case, endpoint]
        + ["--n", str(spaced + burst), "--timeout", "120"]
        + ([] if shared_memory else ["--no-shm"])
        + ([] if certs is None else ["--certs", str(certs)])
        + (["--ring"] if frame_ring else []),
        stdout=subprocess.PIPE,
        text=True,
    )
    assert receiver.stdout is not None
    prepared = [make_message(case, i) for i in range(4)]
    # The raw side carries the whole frame's bytes, however the typed side carries it.
    payload_bytes = len(codec.encode(prepared[0]))
    filler = bytes(max(payload_bytes - _RAW_HEADER.size, 0))
    burst_start: dict[str, float] = {}
    identity = _bench_security(certs, BENCH_SENDER)
    with Bus(BENCH_TEAM, settings, listen=(endpoint,), security=identity) as bus:
        try:
            if receiver.stdout.readline().strip() != "ready":
                raise RuntimeError("bench receiver did not start")
            # Both block rather than drop: the bench counts every sample.
            raw_pub = bus.session.declare_publisher(
                _raw_key(case), congestion_control=zenoh.CongestionControl.BLOCK, express=True
            )
            pub = bus.publisher(_topic(case), congestion="block")

            def send_raw(seq: int) -> None:
                raw_pub.put(_RAW_HEADER.pack(time.time(), seq) + filler)

            def send_typed(seq: int) -> None:
                # Re-stamp a prepared message: the bench measures the bus, not the RNG.
                # Built by its constructor, like an agent does (dataclasses.replace alone
                # took ~30 us on a busy machine, more than the raw side's whole payload).
                msg = prepared[seq % len(prepared)]
                if isinstance(msg, Probe):
                    pub.put(Probe(seq, time.time(), msg.payload))
                else:
                    pub.put(
                        RgbdFrame(
                            msg.camera,
                            msg.stamp,
                            seq,
                            msg.K,
                            msg.world_T_camera,
                            msg.rgb,
                            msg.depth,
                            msg.depth_range,
                            time.time(),
                        )
                    )

            time.sleep(1.0)  # the receiver's subscriptions reach the publishers
            for seq in range(spaced):  # latency: spaced samples, raw and typed alternating
                first, second = (send_raw, send_typed) if seq % 2 else (send_typed, send_raw)
                first(seq)
                time.sleep(PACING_S)
                second(seq)
                time.sleep(PACING_S)
            time.sleep(0.5)
            for kind, send in (("raw", send_raw), ("typed", send_typed)):
                burst_start[kind] = time.time()
                for seq in range(spaced, spaced + burst):  # throughput: back to back
                    send(seq)
                time.sleep(1.0)  # this burst drains before the next one starts
            out, _ = receiver.communicate(timeout=180)
            sender_counters = bus.stats.snapshot()[1]
            raw_pub.undeclare()
        finally:
            if receiver.poll() is None:
                receiver.kill()
    result = json.loads(out.strip().splitlines()[-1])
    report: dict[str, Any] = {}
    for kind in ("raw", "typed"):
        rows = result[kind]
        stats: dict[str, Any] = {"received": len(rows), "payload_bytes": payload_bytes}
        stats.update(_percentiles([lat for seq, lat, _ in rows if WARMUP <= seq < spaced]))
        arrivals = [arrival for seq, _, arrival in rows if seq >= spaced]
        if len(arrivals) > 1:
            span = max(max(arrivals) - burst_start[kind], 1e-9)
            stats["throughput_msg_s"] = round(len(arrivals) / span, 1)
            stats["throughput_mb_s"] = round(len(arrivals) * payload_bytes / span / 1e6, 1)
        report[kind] = stats
    report["sender_counters"] = sender_counters
    report["receiver_counters"] = result["counters"]
    return report


def _median_over(reps: list[dict[str, Any]], kind: str) -> dict[str, Any]:
    """Each metric's median over repetitions, and the per-repetition p50s."""
    out: dict[str, Any] = {"payload_bytes": reps[0][kind]["payload_bytes"]}
    for metric in ("p50_us", "p99_us", "throughput_msg_s", "throughput_mb_s"):
        values = [r[kind][metric] for r in reps if metric in r[kind]]
        if values:
            out[metric] = round(statistics.median(values), 1)
    out["p50_us_each"] = [r[kind].get("p50_us") for r in reps]
    out["received_each"] = [r[kind]["received"] for r in reps]
    return out


def _summarise(reps: list[dict[str, Any]]) -> dict[str, Any]:
    raw, typed = _median_over(reps, "raw"), _median_over(reps, "typed")
    ratio: dict[str, Any] = {}
    for metric in ("p50_us", "p99_us"):
        pairs = [(r["typed"].get(metric), r["raw"].get(metric)) for r in reps]
        each = [round(t / r, 3) for t, r in pairs if t and r]
        if each:  # the median of paired ratios: both sides of a pair met the same load
            ratio[metric] = round(statistics.median(each), 3)
            ratio[f"{metric}_each"] = each
    fallbacks = sum(r["sender_counters"].get("shm_fallback", 0) for r in reps)
    return {"raw": raw, "typed": typed, "typed_over_raw": ratio, "shm_fallbacks": fallbacks}


def _targets(cases: dict[str, Any]) -> dict[str, Any]:
    """Issue #2's targets against what was measured."""
    targets: dict[str, Any] = {}
    for case in ("64B", "4KB"):
        for transport, result in cases.get(case, {}).items():
            ratio = result["typed_over_raw"].get("p50_us")
            if ratio is not None:
                targets[f"{case}_{transport}_p50_ratio"] = {
                    "value": ratio,
                    "limit": SMALL_RATIO_TARGET,
                    "met": ratio <= SMALL_RATIO_TARGET,
                }
    for case, limit in FRAME_P50_TARGET_US.items():
        shm = cases.get(case, {}).get("shm")
        if shm is not None and "p50_us" in shm["typed"]:
            value = shm["typed"]["p50_us"]
            targets[f"{case}_shm_typed_p50_us"] = {
                "value": value,
                "limit": limit,
                "met": value <= limit,
            }
    return targets


def bench_bus(
    *,
    samples: int = 300,
    shared_memory: bool = True,
    repeat: int = 3,
    security: Literal["off", "mtls"] = "off",
    cases: tuple[str, ...] = CASES,
    transports: tuple[str, ...] = ("shm", "tcp", "ring"),
) -> dict[str, Any]:
    """Every case over the team's transport (and plain TCP), `repeat` times, interleaved.

    `ring`: frames also through the one-copy ring (zenoh.frame_ring); its raw frames still
    go through Zenoh's shared memory, the typed ones by reference. `security="mtls"` runs
    each Zenoh transport a second time under mutual TLS with access rules ("shm_mtls",
    "tls"), interleaved with the plain runs, and reports the cost.
    """
    chosen = {"shm": True, "tcp": False} if shared_memory else {"tcp": False}
    chosen = {name: shm for name, shm in chosen.items() if name in transports}
    secure = {"shm": "shm_mtls", "tcp": "tls"}
    with tempfile.TemporaryDirectory(prefix="bench-certs-") as tmp:
        certs: Path | None = None
        if security == "mtls":
            certs = Path(tmp)
            security_module.make_certificates(
                certs, [BENCH_SENDER, BENCH_RECEIVER], team=BENCH_TEAM
            )
        runs_of: dict[str, _Run] = {name: _Run(shm) for name, shm in chosen.items()}
        if certs is not None:
            runs_of |= {secure[name]: _Run(shm, certs) for name, shm in chosen.items()}
        if shared_memory and "ring" in transports:
            runs_of["ring"] = _Run(True, frame_ring=True)
        report = _bench_bus(samples, shared_memory, repeat, runs_of, cases)
    report["security"] = security
    if security == "mtls":
        report["mtls_over_plain"] = {
            case: {secure[name]: _cost(by[name], by[secure[name]]) for name in chosen}
            for case, by in report["cases"].items()
        }
    return report


@dataclass(frozen=True)
class _Run:
    """One way of sending: Zenoh's shared memory or not, under mtls or not, or the ring."""

    shared_memory: bool
    certs: Path | None = None
    frame_ring: bool = False


def _cost(plain: dict[str, Any], secured: dict[str, Any]) -> dict[str, Any]:
    """The typed p50/p99 under mtls over the same case in plain runs (ratio and added us)."""
    out: dict[str, Any] = {}
    for metric in ("p50_us", "p99_us"):
        a, b = plain["typed"].get(metric), secured["typed"].get(metric)
        if a and b:
            out[f"typed_{metric}_ratio"] = round(b / a, 3)
            out[f"typed_{metric}_added"] = round(b - a, 1)
    return out


def _bench_bus(
    samples: int,
    shared_memory: bool,
    repeat: int,
    runs_of: dict[str, _Run],
    cases: tuple[str, ...],
) -> dict[str, Any]:
    report: dict[str, Any] = {
        "samples": samples,
        "warmup": WARMUP,
        "pacing_ms": PACING_S * 1e3,
        "repeat": repeat,
        "shared_memory": shared_memory,
        "transports": list(runs_of),
        "load_avg_start": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
        "cases": {},
    }
    for case in cases:
        # the ring carries frames only
        names = [n for n, run in runs_of.items() if case.startswith("rgbd") or not run.frame_ring]
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
        for _ in range(repeat):  # transports alternate, so all meet the same drift in load
            for name in names:
                run = runs_of[name]
                runs[name].append(
                    _run_pair(case, samples, run.shared_memory, run.certs, run.frame_ring)
                )
        report["cases"][case] = {name: _summarise(reps) for name, reps in runs.items()}
        for name, result in report["cases"][case].items():
            print(
                f"bench bus {case} {name}: raw {result['raw'].get('p50_us')} us, "
                f"typed {result['typed'].get('p50_us')} us (p50)",
                file=sys.stderr,
            )
    report["load_avg_end"] = [round(x, 2) for x in os.getloadavg()]
    report["targets"] = _targets(report["cases"])
    return report


def _main() -> None:
    parser = argparse.ArgumentParser(prog="python -m lab.bench.bus")
    sub = parser.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("receive")
    rec.add_argument("case", choices=CASES)
    rec.add_argument("endpoint")
    rec.add_argument("--n", type=int, required=True)
    rec.add_argument("--timeout", type=float, default=60.0)
    rec.add_argument("--no-shm", action="store_true")
    rec.add_argument("--certs", help="run under mtls with the bench certificates here")
    rec.add_argument("--ring", action="store_true", help="frames through team.frame_ring")
    receive(parser.parse_args())


def bench_e2e(
    *, duration_s: float = 30.0, warmup_s: float = 20.0, config: str | None = None
) -> dict[str, Any]:
    """Camera stamp -> warning received, with the whole team running on this machine.

    Starts `team up` (its own process tree, on a port of its own), subscribes to P/warning
    as an outside tool would once every agent has announced itself and `warmup_s` more have
    passed, and measures wall time from the frame's send time (carried in the warning) to the
    warning's arrival here.
    """
    from team.messages import DangerWarning

    latencies: list[float] = []
    levels: dict[str, int] = {}
    measuring = threading.Event()

    def on_warning(sample: zenoh.Sample) -> None:
        try:
            warning = codec.decode_as(DangerWarning, sample.payload.to_bytes())
        except codec.DecodeError:
            return
        if measuring.is_set() and warning.frame_sent_wall > 0:
            latencies.append(time.time() - warning.frame_sent_wall)
            levels[warning.level.value] = levels.get(warning.level.value, 0) + 1

    with running_team(config, duration_s=warmup_s + duration_s + 120, record=False) as run:
        run.wait_announced()
        # Under mtls (the team file says so) this tool is the team's `evaluation` member.
        identity = security_module.session_security(run.team, access.EVALUATION)
        connect = zenoh_config(ZenohConfig(), connect=(run.endpoint,), security=identity)
        with contextlib.closing(zenoh.open(connect)) as session:
            sub = session.declare_subscriber(keys.key(run.team.team, keys.WARNING), on_warning)
            time.sleep(warmup_s)
            measuring.set()
            time.sleep(duration_s)
            measuring.clear()
            sub.undeclare()
    lat = sorted(latencies)
    result: dict[str, Any] = {"warnings": len(lat), "levels": levels, "duration_s": duration_s}
    if lat:
        result["p50_ms"] = round(statistics.median(lat) * 1e3, 2)
        result["p99_ms"] = round(lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e3, 2)
        result["rate_hz"] = round(len(lat) / duration_s, 2)
    return result


if __name__ == "__main__":
    _main()
