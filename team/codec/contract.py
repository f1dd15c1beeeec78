"""The team's wire contract: how a message is declared, what travels, what is refused.

A message type is a frozen dataclass registered with `@message(schema, version)`.
Encoding gives a plain msgpack map: `{"_schema": str, "_v": int, <field>: value}`,
numpy arrays as `{"dtype", "shape", "data"}` maps (or, when compression is asked
for, `{"codec": "jpeg" | "mm16", "shape", "data"}`), so any msgpack tool can read a
sample. Decoding validates every field against its annotation and raises
`DecodeError` naming the field; nothing invalid ever reaches an algorithm. Never
pickle.

This file is the contract; the modules beside it only make it fast and must give
exactly what plain msgpack gives: `compiled` (an encoder and a decoder generated
per type), `packing` (frames packed with one copy of their arrays), `reader` (big
payloads read with arrays as views, no copy) and `arrays` (ndarray fields, JPEG
colour and millimetre depth).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar

__all__ = [
    "MAX_PAYLOAD_BYTES",
    "ArraySpec",
    "DecodeError",
    "Message",
    "Registered",
    "decode",
    "decode_as",
    "decoder_for",
    "encode",
    "encoder_for",
    "message",
    "registry",
]

# A sample larger than this is refused before msgpack even parses it: no
# message of the team comes near it (a 1280x960 RGB-D frame is about 8.6 MB).
MAX_PAYLOAD_BYTES = 64 * 1024 * 1024


class DecodeError(ValueError):
    """A payload that is not a valid message: the text names the field and the fault."""


class Message(Protocol):
    SCHEMA: ClassVar[str]
    VERSION: ClassVar[int]


@dataclass(frozen=True, slots=True)
class ArraySpec:
    """What an ndarray field must be: dtype, shape (None = any length), limits.

    With compression asked for, a uint8 HxWx3 field travels as JPEG and a float32
    HxW field as uint16 millimetres (team.codec.arrays); otherwise raw.
    """

    dtype: str
    shape: tuple[int | None, ...]
    max_elements: int = 16 * 1024 * 1024
    allow_nonfinite: bool = False


M = TypeVar("M")


@dataclass(frozen=True, slots=True)
class _Compiled:
    encode_fields: Callable[[Any, bool], dict[str, Any]]
    decode_fields: Callable[[Mapping[Any, Any], str], Any]
    has_blobs: bool
    encoder: Callable[[Any, bool], bytes]
    decoder: Callable[[bytes | bytearray | memoryview], Any]


class Registered:
    """A declared message type and its generated encoder and decoder (team.codec.compiled).

    They are generated on first use, not at declaration: generating all of them cost
    every agent about half a second of start-up, for types most agents never speak.
    """

    __slots__ = ("_compiled", "cls", "schema", "version")

    def __init__(self, cls: type, schema: str, version: int) -> None:
        self.cls, self.schema, self.version = cls, schema, version
        self._compiled: _Compiled | None = None

    def compiled(self) -> _Compiled:
        # Two threads may both generate it at once: the results are equal, either may stay.
        if self._compiled is None:
            # Imported here: the speed layers import this module's errors and specs.
            from team.codec.compiled import compile_struct, holds_arrays
            from team.codec.packing import make_encoder

            enc, dec, encode_plain, decode_message = compile_struct(
                self.cls, (self.schema, self.version)
            )
            blobs = holds_arrays(self.cls)
            encoder = make_encoder(self.schema, self.version, enc, encode_plain, blobs)
            self._compiled = _Compiled(enc, dec, blobs, encoder, decode_message)
        return self._compiled

    @property
    def encode_fields(self) -> Callable[[Any, bool], dict[str, Any]]:
        return self.compiled().encode_fields

    @property
    def decode_fields(self) -> Callable[[Mapping[Any, Any], str], Any]:
        return self.compiled().decode_fields

    @property
    def has_blobs(self) -> bool:
        return self.compiled().has_blobs

    @property
    def encoder(self) -> Callable[[Any, bool], bytes]:
        return self.compiled().encoder

    @property
    def decoder(self) -> Callable[[bytes | bytearray | memoryview], Any]:
        return self.compiled().decoder


registry: dict[str, Registered] = {}


def message(schema: str, version: int) -> Callable[[type[M]], type[M]]:
    """Register a frozen dataclass as a message type with its schema name and version."""

    def wrap(cls: type[M]) -> type[M]:
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{cls.__name__} must be a dataclass")
        if schema in registry:
            raise TypeError(f"schema {schema!r} declared twice")
        cls.SCHEMA = schema  # type: ignore[attr-defined]
        cls.VERSION = version  # type: ignore[attr-defined]
        registry[schema] = Registered(cls, schema, version)
        return cls

    return wrap


def encode(msg: Any, *, compress: bool = False) -> bytes:
    """Encode a registered message to msgpack bytes (compress: JPEG rgb, mm16 depth)."""
    schema = getattr(type(msg), "SCHEMA", None)
    reg = registry.get(schema) if isinstance(schema, str) else None
    if reg is None:
        raise TypeError(f"{type(msg).__name__} is not a registered message type")
    return reg.encoder(msg, compress)


def encoder_for(cls: type) -> Callable[[Any, bool], bytes]:
    """`encode(msg, compress=·)` for messages of type `cls`, lookups done once."""
    reg = registry.get(getattr(cls, "SCHEMA", None))  # type: ignore[arg-type]
    if reg is None or reg.cls is not cls:
        raise TypeError(f"{cls.__name__} is not a registered message type")
    return reg.encoder


def decode(payload: bytes | bytearray | memoryview) -> Any:
    """Decode and validate any registered message; raises DecodeError."""
    from team.codec.reader import unpack

    body = unpack(payload, views=True)
    schema = body.get("_schema")
    if not isinstance(schema, str):
        raise DecodeError("missing or non-string _schema")
    reg = registry.get(schema)
    if reg is None:
        raise DecodeError(f"unknown schema {schema!r}")
    return decode_body(reg, body)


def decode_as(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Decode a payload that must be of type `cls`; raises DecodeError otherwise."""
    return decoder_for(cls)(payload)


def decoder_for(cls: type[M]) -> Callable[[bytes | bytearray | memoryview], M]:
    """`decode_as(cls, ·)` with the type's lookups done once, for a subscription's callback."""
    schema = getattr(cls, "SCHEMA", None)
    reg = registry.get(schema) if isinstance(schema, str) else None
    if reg is None or reg.cls is not cls:
        raise TypeError(f"{cls.__name__} is not a registered message type")
    decoder: Callable[[bytes | bytearray | memoryview], M] = reg.decoder
    return decoder


def decode_body(reg: Registered, body: Mapping[Any, Any]) -> Any:
    """A read msgpack map as an instance of `reg`'s type, its version checked first."""
    version = body.get("_v")
    expected = reg.cls.VERSION  # type: ignore[attr-defined]
    if version != expected:
        raise DecodeError(f"{reg.cls.SCHEMA}: version {version!r}, this build reads {expected}")  # type: ignore[attr-defined]
    return reg.decode_fields(body, reg.cls.SCHEMA)  # type: ignore[attr-defined]
