"""`team record info FILE`: what a recording holds, like `ros2 bag info`.

Keys with their schema, count and rate, the duration, the episodes, and every
problem the file has (a cut tail, a damaged chunk). Reads the whole file, so the
counts are what a replay would find, index or no index.
"""

from __future__ import annotations

import datetime
import json
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from team.recording.mcap_file import ROLE_EPISODE, Recording


@dataclass
class KeyInfo:
    key: str
    schema: str
    version: int
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    payload_bytes: int = 0

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class RecordingInfo:
    path: str
    size_bytes: int
    team: str | None
    indexed: bool
    keys: dict[str, KeyInfo] = field(default_factory=dict)
    episodes: list[tuple[int, str, int]] = field(default_factory=list)  # (episode, scenario, ns)
    problems: list[str] = field(default_factory=list)

    @property
    def count(self) -> int:
        return sum(k.count for k in self.keys.values())

    @property
    def start_ns(self) -> int:
        return min((k.first_ns for k in self.keys.values()), default=0)

    @property
    def end_ns(self) -> int:
        return max((k.last_ns for k in self.keys.values()), default=0)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "size_bytes": self.size_bytes,
            "team": self.team,
            "indexed": self.indexed,
            "duration_s": round(self.duration_s, 3),
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "messages": self.count,
            "keys": {
                k.key: {
                    "schema": k.schema,
                    "version": k.version,
                    "count": k.count,
                    "rate_hz": round(k.rate_hz, 2),
                    "bytes": k.payload_bytes,
                }
                for k in sorted(self.keys.values(), key=lambda k: k.key)
            },
            "episodes": [{"episode": e, "scenario": s, "start_ns": t} for e, s, t in self.episodes],
            "problems": self.problems,
        }

    def text(self) -> str:
        def when(ns: int) -> str:
            stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
            return f"{stamp:%Y-%m-%d %H:%M:%S.%f}"[:-3] + f" UTC ({ns / 1e9:.3f})"

        lines = [
            f"File:      {self.path}",
            f"Size:      {_size(self.size_bytes)}"
            + ("" if self.indexed else " (no index: a recording cut short)"),
            f"Team:      {self.team or '?'}",
            f"Duration:  {self.duration_s:.3f} s",
        ]
        if self.count:
            lines += [f"Start:     {when(self.start_ns)}", f"End:       {when(self.end_ns)}"]
        lines.append(f"Messages:  {self.count}")
        if self.episodes:
            listed = ", ".join(f"{e} ({s})" for e, s, _ in self.episodes)
            lines.append(f"Episodes:  {listed}")
        width = max((len(k) for k in self.keys), default=0)
        types = {k.key: f"{k.schema} v{k.version}" for k in self.keys.values()}
        type_width = max((len(t) for t in types.values()), default=0)
        for i, k in enumerate(sorted(self.keys.values(), key=lambda k: k.key)):
            label = "Keys:      " if i == 0 else "           "
            lines.append(
                f"{label}{k.key:<{width}}  {types[k.key]:<{type_width}}  {k.count:>7} msgs  "
                f"{k.rate_hz:7.2f} Hz  {_size(k.payload_bytes):>10}"
            )
        lines += [f"Problem:   {p}" for p in self.problems]
        return "\n".join(lines)


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def recording_info(recording: Recording) -> RecordingInfo:
    info = RecordingInfo(
        path=str(recording.path),
        size_bytes=recording.path.stat().st_size,
        team=None,
        indexed=False,
    )
    episodes_seen: Counter[int] = Counter()
    for sample in recording.samples():
        channel = sample.channel
        if channel.role == ROLE_EPISODE:
            try:
                marker = json.loads(sample.payload)
                episode, scenario = int(marker["episode"]), str(marker["scenario"])
            except (ValueError, KeyError, TypeError) as exc:
                recording.problem(f"an episode marker does not read ({exc})")
                continue
            episodes_seen[episode] += 1
            info.episodes.append((episode, scenario, sample.log_time_ns))
            continue
        key = info.keys.get(channel.topic)
        if key is None:
            key = info.keys[channel.topic] = KeyInfo(
                channel.topic, channel.schema, channel.version, first_ns=sample.log_time_ns
            )
        key.count += 1
        key.last_ns = sample.log_time_ns
        key.payload_bytes += len(sample.payload)
    info.team = recording.team
    info.indexed = recording.indexed
    info.problems = list(recording.problems)
    return info
