"""The bus recorder: the team's keys, as they travel, into an MCAP file.

`BusRecorder` is an agent (so `team up --record-bus` supervises it and `team status`
shows its rates); `team record` runs the same agent alone. Zenoh queues the samples
itself (no Python callback: its thread never waits for this process's GIL, so
publishers that drop under congestion do not drop samples because the recorder is
busy); a thread takes them, stamps the receive time and queues the payload; the loop
validates each sample with the codec (what does not decode is counted, named in one
line per key and not written), tracks the simulator's episode, and writes. Payloads
are written as they travelled, so a replay puts the very same bytes on the bus;
frames are re-encoded as JPEG / 16-bit depth only when `compress_frames` asks for it.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from team import codec, keys
from team.agent import Agent
from team.bus import Bus
from team.frame_ring import RgbdFrameInRing, RingReader
from team.messages import RgbdFrame, SimClock, SimTruth
from team.recording.mcap_file import COMPRESSIONS, RecordingWriter

RECORDER_KIND = "recorder"
DEFAULT_RECORDER_NAME = "bus_recorder"
# Samples Zenoh queues for the recorder before it makes the link wait.
QUEUE_SAMPLES = 4096
# How long the reading thread sleeps when every queue is empty: the receive time's grain.
READ_POLL_S = 0.001
# Keys under the team's prefix that are never samples of the key space.
_NOT_RECORDED = ("agents/",)


@dataclass(frozen=True, slots=True)
class RecorderConfig:
    # The MCAP file to write; an existing file is never overwritten (a restarted recorder
    # writes NAME-1.mcap, NAME-2.mcap, ...).
    path: str = "runs/bus.mcap"
    # Keys (relative to team/<team>/, Zenoh key expressions such as wide/**) to record;
    # empty records every key of the team.
    keys: tuple[str, ...] = ()
    # Re-encode frames as JPEG colour and millimetre depth (lossy: a replay then differs).
    compress_frames: bool = False
    # Chunk compression: zstd, lz4 or none.
    compression: str = "zstd"
    # A chunk is closed at this size, or at the flush period, whichever comes first.
    chunk_mb: float = 4.0
    # Wall seconds between flushes: a recorder killed loses at most this much.
    flush_period_s: float = 1.0
    # Payload bytes the queue may hold while the writer is behind; beyond, samples are
    # dropped and counted (the bus never waits for the recorder).
    max_backlog_mb: float = 512.0

    def __post_init__(self) -> None:
        if not self.path:
            raise ValueError("path must name the MCAP file to write")
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(COMPRESSIONS)}")
        if not 0.01 <= self.chunk_mb <= 1024:
            raise ValueError("chunk_mb must be within [0.01, 1024]")
        if not 0.05 <= self.flush_period_s <= 60:
            raise ValueError("flush_period_s must be within [0.05, 60]")
        if self.max_backlog_mb <= 0:
            raise ValueError("max_backlog_mb must be > 0")


@dataclass(frozen=True, slots=True)
class _Received:
    key: str
    payload: bytes
    receive_ns: int


def free_path(path: Path) -> Path:
    """`path`, or the first NAME-N.SUFFIX beside it that does not exist yet."""
    if not path.exists():
        return path
    n = 1
    while True:
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
        if not candidate.exists():
            return candidate
        n += 1


_RING = RingReader()


class SampleWriter:
    """Validates received samples and writes them; no Zenoh here (tests feed it directly)."""

    def __init__(self, writer: RecordingWriter, prefix: str, *, compress_frames: bool) -> None:
        self.writer = writer
        self.prefix = prefix
        self.compress_frames = compress_frames
        self.counts: collections.Counter[str] = collections.Counter()
        self.rejected: collections.Counter[str] = collections.Counter()
        self.episode: int | None = None
        self._last_log_ns = 0

    def write(self, key: str, payload: bytes, receive_ns: int) -> str | None:
        """Write one sample; None, or why it is not written (it does not decode)."""
        try:
            msg = codec.decode(payload)
            if isinstance(msg, RgbdFrameInRing):  # pixels in this host's ring: record them
                msg = _RING.frame(msg)
                payload = codec.encode(msg)
        except codec.DecodeError as exc:
            self.rejected[key] += 1
            return str(exc)
        # Log time never goes back, whatever the wall clock does (DESIGN: episodes restart sim
        # time at 0; the recording's own time runs on).
        log_ns = max(receive_ns, self._last_log_ns + 1)
        self._last_log_ns = log_ns
        if isinstance(msg, SimClock | SimTruth) and msg.episode != self.episode:
            self.episode = msg.episode
            self.writer.episode(msg.episode, msg.scenario, log_ns)
        if self.compress_frames and isinstance(msg, RgbdFrame):
            payload = codec.encode(msg, compress=True)
        sent_wall = getattr(msg, "sent_wall", 0.0)
        sent = isinstance(sent_wall, float) and sent_wall > 0
        publish_ns = int(sent_wall * 1e9) if sent else log_ns
        self.writer.write(key, type(msg), payload, log_ns, publish_ns)
        self.counts[key] += 1
        return None


class BusRecorder(Agent[RecorderConfig]):
    """Records the team's keys into an MCAP file until stopped; the file is closed whole."""

    Config = RecorderConfig
    idle_s = 0.05

    def setup(self) -> None:
        cfg = self.config
        path = Path(cfg.path).expanduser()
        target = free_path(path)
        if target != path:
            print(f"recorder: {path} exists; recording to {target}", flush=True)
        target.parent.mkdir(parents=True, exist_ok=True)
        self.path = target
        prefix = keys.prefix(self.team.team)
        self.writer = RecordingWriter(
            target,
            team=self.team.team,
            chunk_bytes=int(cfg.chunk_mb * 1024 * 1024),
            compression=cfg.compression,
            metadata={
                "scenario": self.team.scenario,
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "keys": json.dumps(list(cfg.keys) or ["**"]),
                "compress_frames": str(cfg.compress_frames).lower(),
            },
        )
        self.samples = SampleWriter(self.writer, prefix, compress_frames=cfg.compress_frames)
        self._queue: collections.deque[_Received] = collections.deque()
        self._queued_bytes = 0
        self._lock = threading.Lock()
        self._max_backlog = int(cfg.max_backlog_mb * 1024 * 1024)
        self.dropped_backlog = 0
        self._next_flush = time.monotonic() + cfg.flush_period_s
        bus = self.bus
        assert isinstance(bus, Bus), "the recorder records raw Zenoh samples: it needs a Bus"
        subscriptions = [
            bus.subscribe_queued(
                expr if expr.startswith("team/") else f"{prefix}/{expr}", QUEUE_SAMPLES
            )
            for expr in cfg.keys or ("**",)
        ]
        self._stop_reading = threading.Event()
        self._reader = threading.Thread(
            target=self._read, args=(subscriptions,), name="recorder-read", daemon=True
        )
        self._reader.start()
        print(f"recorder: recording {', '.join(cfg.keys) or 'every key'} to {target}", flush=True)

    def _read(self, subscriptions: list[Any]) -> None:
        """Take samples from Zenoh's queues as they come; stamp and queue them for the loop."""
        while not self._stop_reading.is_set():
            idle = True
            for sub in subscriptions:
                sample = sub.try_recv()
                while sample is not None:
                    idle = False
                    self._on_sample(sample, time.time_ns())
                    sample = sub.try_recv()
            if idle:
                time.sleep(READ_POLL_S)

    def _on_sample(self, sample: zenoh.Sample, receive_ns: int) -> None:
        # Thin: copy out and queue (DESIGN §2). Decoding happens on the loop.
        if sample.kind != zenoh.SampleKind.PUT:
            return
        key = str(sample.key_expr)
        suffix = key[len(self.samples.prefix) + 1 :]
        if suffix.startswith(_NOT_RECORDED):
            return
        payload = sample.payload.to_bytes()
        with self._lock:
            if self._queued_bytes + len(payload) > self._max_backlog:
                self.dropped_backlog += 1
                self.bus.stats.dropped(suffix, "recorder_behind", f"{len(payload)} bytes")
                return
            self._queue.append(_Received(key, payload, receive_ns))
            self._queued_bytes += len(payload)
        self.bus.stats.received(suffix)
        self.bus.wake.set()

    def step(self) -> None:
        while True:
            with self._lock:
                if not self._queue:
                    break
                item = self._queue.popleft()
                self._queued_bytes -= len(item.payload)
            with self.sections.section("write"):
                fault = self.samples.write(item.key, item.payload, item.receive_ns)
            if fault is not None:  # counted, and logged once per key every few seconds
                suffix = item.key[len(self.samples.prefix) + 1 :]
                self.bus.stats.dropped(suffix, "malformed", f"not recorded: {fault}")
        now = time.monotonic()
        if now >= self._next_flush:
            self._next_flush = now + self.config.flush_period_s
            with self.sections.section("flush"):
                self.writer.flush()

    def info(self) -> dict[str, str]:
        counts = dict(self.samples.counts)
        return {
            "file": str(self.path),
            "samples": str(sum(counts.values())),
            "keys": str(len(counts)),
            "rejected": str(sum(dict(self.samples.rejected).values())),
            "dropped_behind": str(self.dropped_backlog),
            "episode": "" if self.samples.episode is None else str(self.samples.episode),
        }

    def teardown(self) -> None:
        writer: RecordingWriter | None = getattr(self, "writer", None)
        if writer is None:
            return
        reader: threading.Thread | None = getattr(self, "_reader", None)
        if reader is not None:
            self._stop_reading.set()
            reader.join(timeout=1.0)
        self.step()  # what is still queued
        writer.close()
        total = sum(self.samples.counts.values())
        print(
            f"recorder: wrote {total} samples of {len(self.samples.counts)} keys to {self.path}",
            flush=True,
        )


def recorder_overrides(path: str, keys_: tuple[str, ...] = (), **settings: Any) -> list[str]:
    """`--set` items that add the bus recorder to a team (`team up --record-bus FILE`)."""
    name = DEFAULT_RECORDER_NAME
    values: dict[str, Any] = {"path": str(Path(path).expanduser().resolve()), **settings}
    if keys_:
        values["keys"] = list(keys_)
    items = [
        f"agents.{name}.kind={json.dumps(RECORDER_KIND)}",
        f"agents.{name}.enabled=true",
    ]
    items += [f"agents.{name}.settings.{k}={json.dumps(v)}" for k, v in values.items()]
    return items
