"""The team's recordings as MCAP files: how samples are laid out, written and read back.

Layout: one channel per key (topic = the full key `team/<team>/<suffix>`, message
encoding `msgpack`, the payload exactly as it travelled), one schema record per
message type and version (JSON Schema of its fields, `team.recording.schema`),
chunks compressed with zstd and closed at least every flush period, the index and
statistics at the end. Times are nanoseconds of the Unix epoch: `log_time` when the
recorder received the sample, never decreasing across episodes; `publish_time` the
sender's wall clock where the message carries one (`sent_wall`), else the log time.
The channel `episode` (JSON, not a key) marks where each episode of the simulator
begins; a metadata record `recording` names the team and the recorder.

Reading never trusts the file: a truncated tail (a recorder killed), a damaged chunk,
a channel of an unknown schema come out as one line each in `Recording.problems`
(and to `on_problem`), and every sample that can still be read is read.
"""

from __future__ import annotations

import io
import json
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from team.recording.schema import json_schema_bytes

MAGIC = b"\x89MCAP0\r\n"
EPISODE_TOPIC = "episode"
RECORDING_METADATA = "recording"
# Channel metadata "role": samples of a key, or the recorder's own annotations.
ROLE_KEY = "key"
ROLE_EPISODE = "episode"
_EPISODE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "episode",
    "description": "the simulator's episode that starts at this message's log time",
    "type": "object",
    "properties": {"episode": {"type": "integer"}, "scenario": {"type": "string"}},
    "required": ["episode", "scenario"],
}
COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class RecordingError(RuntimeError):
    """A file that cannot be read as a recording at all (not MCAP, unreadable)."""


@dataclass(frozen=True, slots=True)
class ChannelInfo:
    """What a channel carries: its key, schema name and version, and its role."""

    id: int
    topic: str
    schema: str
    version: int
    message_encoding: str
    role: str


@dataclass(frozen=True, slots=True)
class RecordedSample:
    channel: ChannelInfo
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


class RecordingWriter:
    """Appends samples to a new MCAP file; `close()` writes the index (safe to call twice)."""

    def __init__(
        self,
        path: str | Path,
        *,
        team: str,
        chunk_bytes: int = 4 * 1024 * 1024,
        compression: str = "zstd",
        metadata: dict[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self._file: IO[bytes] = self.path.open("xb")  # never overwrite a recording
        self._writer = Writer(
            self._file, chunk_size=chunk_bytes, compression=COMPRESSIONS[compression]
        )
        self._writer.start(profile="", library="gestalt-team recorder")
        self._writer.add_metadata(RECORDING_METADATA, {"team": team, **(metadata or {})})
        self._schemas: dict[tuple[str, int], int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._episode_channel: int | None = None
        self.messages = 0
        self.unflushed = 0
        self._closed = False

    def _schema_id(self, cls: type) -> int:
        name: str = cls.SCHEMA  # type: ignore[attr-defined]
        version: int = cls.VERSION  # type: ignore[attr-defined]
        schema_id = self._schemas.get((name, version))
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=name, encoding=SchemaEncoding.JSONSchema, data=json_schema_bytes(cls)
            )
            self._schemas[(name, version)] = schema_id
        return schema_id

    def _channel_id(self, key: str, cls: type) -> int:
        channel_id = self._channels.get(key)
        if channel_id is None:
            channel_id = self._writer.register_channel(
                topic=key,
                message_encoding=MessageEncoding.MessagePack,
                schema_id=self._schema_id(cls),
                metadata={
                    "role": ROLE_KEY,
                    "schema": cls.SCHEMA,  # type: ignore[attr-defined]
                    "version": str(cls.VERSION),  # type: ignore[attr-defined]
                },
            )
            self._channels[key] = channel_id
        return channel_id

    def write(
        self, key: str, msg_type: type, payload: bytes, log_time_ns: int, publish_time_ns: int
    ) -> None:
        """One sample of `key`, whose payload encodes a `msg_type` message."""
        channel_id = self._channel_id(key, msg_type)
        self._add(channel_id, payload, log_time_ns, publish_time_ns)

    def episode(self, episode: int, scenario: str, log_time_ns: int) -> None:
        """Mark that the simulator's `episode` begins here."""
        if self._episode_channel is None:
            schema_id = self._writer.register_schema(
                name="episode",
                encoding=SchemaEncoding.JSONSchema,
                data=json.dumps(_EPISODE_SCHEMA).encode(),
            )
            self._episode_channel = self._writer.register_channel(
                topic=EPISODE_TOPIC,
                message_encoding=MessageEncoding.JSON,
                schema_id=schema_id,
                metadata={"role": ROLE_EPISODE, "schema": "episode", "version": "1"},
            )
        data = json.dumps({"episode": episode, "scenario": scenario}).encode()
        self._add(self._episode_channel, data, log_time_ns, log_time_ns)

    def _add(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        sequence = self._sequence.get(channel_id, 0)
        self._sequence[channel_id] = sequence + 1
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns,
            sequence=sequence & 0xFFFFFFFF,
        )
        self.messages += 1
        self.unflushed += 1

    def flush(self) -> None:
        """Close the chunk in progress and hand the file to the OS: a kill loses nothing before."""
        if self.unflushed:
            self._writer.flush()
            self.unflushed = 0

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()


# --- reading --------------------------------------------------------------------


@dataclass
class Recording:
    """An MCAP recording opened for reading; iterate `samples()` (once or more)."""

    path: Path
    on_problem: Callable[[str], None] | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    indexed: bool = False  # the file's index was intact (not a cut recording)

    @property
    def team(self) -> str | None:
        return self.metadata.get("team")

    def problem(self, text: str) -> None:
        line = f"{self.path}: {text}"
        self.problems.append(line)
        if self.on_problem is not None:
            self.on_problem(line)

    def samples(self) -> Iterator[RecordedSample]:
        """Every readable sample in file order (log-time order for the team's recorder)."""
        self.problems.clear()
        try:
            with self.path.open("rb") as f:
                _check_magic(self.path, f)
                yield from _Reader(self, f).read()
        except OSError as exc:
            raise RecordingError(f"{self.path}: {exc.strerror or exc}") from None


def open_recording(path: str | Path, on_problem: Callable[[str], None] | None = None) -> Recording:
    """A recording for reading; raises RecordingError when the file is not there or not MCAP."""
    recording = Recording(Path(path), on_problem)
    try:
        with recording.path.open("rb") as f:
            _check_magic(recording.path, f)
    except OSError as exc:
        raise RecordingError(f"{recording.path}: {exc.strerror or exc}") from None
    return recording


def _check_magic(path: Path, f: IO[bytes]) -> None:
    if f.read(len(MAGIC)) != MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (no magic at the start)")


class _Reader:
    """One pass over a file: through its chunk index when intact, else record by record."""

    def __init__(self, recording: Recording, f: IO[bytes]) -> None:
        self.recording = recording
        self.f = f
        self.size = f.seek(0, io.SEEK_END)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.unknown_channels: set[int] = set()

    def read(self) -> Iterator[RecordedSample]:
        summary = self._summary()
        self.recording.indexed = summary is not None
        if summary is not None:
            self.schemas.update(summary.schemas)
            for channel in summary.channels.values():
                self._channel(channel)
            self.recording.metadata = self._metadata_from_index(summary)
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                yield from self._chunk_at(index.chunk_start_offset)
            return
        self.f.seek(len(MAGIC))
        yield from self._linear()

    def _summary(self) -> Any:
        try:
            self.f.seek(0)
            summary = SeekingReader(self.f).get_summary()
        except Exception:  # no footer, or a damaged one: a cut recording
            return None
        if summary is None or not summary.chunk_indexes:
            return None
        return summary

    def _metadata_from_index(self, summary: Any) -> dict[str, str]:
        found: dict[str, str] = {}
        for index in getattr(summary, "metadata_indexes", []):
            if index.name != RECORDING_METADATA:
                continue
            self.f.seek(index.offset + 9)
            try:
                found = dict(Metadata.read(ReadDataStream(self.f)).metadata)
            except Exception as exc:
                self.recording.problem(f"the recording's metadata is damaged ({exc})")
        return found

    def _chunk_at(self, offset: int) -> Iterator[RecordedSample]:
        self.f.seek(offset)
        head = self.f.read(9)
        if len(head) < 9 or head[0] != Opcode.CHUNK:
            self.recording.problem(f"the index names a chunk at byte {offset} that is not there")
            return
        (length,) = struct.unpack("<Q", head[1:])
        yield from self._records_of_chunk(offset, self.f.read(length))

    def _records_of_chunk(self, offset: int, body: bytes) -> Iterator[RecordedSample]:
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as exc:
            self.recording.problem(
                f"the chunk at byte {offset} is damaged and skipped ({type(exc).__name__}: {exc})"
            )
            return
        for record in records:
            yield from self._record(record)

    def _record(self, record: Any) -> Iterator[RecordedSample]:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self._channel(record)
        elif isinstance(record, Message):
            channel = self.channels.get(record.channel_id)
            if channel is None:
                if record.channel_id not in self.unknown_channels:
                    self.unknown_channels.add(record.channel_id)
                    self.recording.problem(
                        f"messages on channel {record.channel_id}, which no readable record "
                        "declares: skipped"
                    )
                return
            yield RecordedSample(channel, bytes(record.data), record.log_time, record.publish_time)

    def _channel(self, channel: Channel) -> None:
        if channel.id in self.channels:
            return
        schema = self.schemas.get(channel.schema_id)
        meta = channel.metadata
        name = meta.get("schema") or (schema.name if schema is not None else "")
        try:
            version = int(meta.get("version", "0"))
        except ValueError:
            version = 0
        self.channels[channel.id] = ChannelInfo(
            id=channel.id,
            topic=channel.topic,
            schema=name,
            version=version,
            message_encoding=channel.message_encoding,
            role=meta.get("role", ROLE_KEY),
        )

    def _linear(self) -> Iterator[RecordedSample]:
        """Record by record from the start, up to the first one the file does not hold whole."""
        while True:
            offset = self.f.tell()
            head = self.f.read(9)
            if not head:
                self.recording.problem(
                    f"ends at byte {offset} without its index (a recording cut short): "
                    "read up to its last complete chunk"
                )
                return
            if len(head) < 9:
                self._cut(offset)
                return
            opcode = head[0]
            (length,) = struct.unpack("<Q", head[1:])
            if length > self.size - offset - 9:
                self._cut(offset)
                return
            body = self.f.read(length)
            if opcode == Opcode.FOOTER or opcode == Opcode.DATA_END:
                return
            if opcode == Opcode.CHUNK:
                yield from self._records_of_chunk(offset, body)
                continue
            parsed = self._parse(opcode, body, offset)
            if parsed is not None:
                yield from self._record(parsed)

    def _cut(self, offset: int) -> None:
        self.recording.problem(
            f"truncated at byte {offset} of {self.size} (a recording cut short): "
            "read up to its last complete chunk"
        )

    def _parse(self, opcode: int, body: bytes, offset: int) -> Any:
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.SCHEMA:
                return Schema.read(stream)
            if opcode == Opcode.CHANNEL:
                return Channel.read(stream)
            if opcode == Opcode.MESSAGE:
                return Message.read(stream, len(body))
            if opcode == Opcode.METADATA:
                metadata = Metadata.read(stream)
                if metadata.name == RECORDING_METADATA:
                    self.recording.metadata = dict(metadata.metadata)
        except Exception as exc:
            self.recording.problem(f"the record at byte {offset} is damaged and skipped ({exc})")
        return None
