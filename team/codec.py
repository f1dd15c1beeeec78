"""Typed msgpack codec for the team's messages.

A message type is a frozen dataclass registered with `@message(schema, version)`.
Encoding gives a plain msgpack map: `{"_schema": str, "_v": int, <field>: value}`,
numpy arrays as `{"dtype", "shape", "data"}` maps (optionally JPEG or 16-bit
millimetre depth), so any msgpack tool can read a sample. Decoding validates
every field against its annotation and raises `DecodeError` naming the field;
nothing invalid ever reaches an algorithm. Never pickle.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import struct
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import (
    Any,
    ClassVar,
    Literal,
    Protocol,
    TypeVar,
    get_args,
    get_origin,
    get_type_hints,
)

import msgpack
import numpy as np

__all__ = [
    "ArraySpec",
    "DecodeError",
    "Message",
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
# Payloads of array-holding types at least this large are read by `_unpack_views`,
# which hands msgpack bins out as views on the payload instead of copying them.
# Below it msgpack's C reader, copies included, is faster. Measured here (warm):
# 135 kB frame 5 us with msgpack, 18 us with views; 538 kB (320x240) 127 us
# against 18 us; 2.1 MB (640x480) 173 us against 18 us.
VIEW_DECODE_MIN_BYTES = 256 * 1024
# Bins at least this long come out of `_unpack_views` as memoryviews.
VIEW_MIN_BIN_BYTES = 1024
# Deeper nesting than any schema has is refused rather than recursed into.
MAX_DEPTH = 32

# Packers kept for reuse. `msgpack.packb` builds a Packer, and mallocs its
# 256 kB buffer, for every call: on a busy machine that was ~6 us of a small
# message's ~19 us encode. A Packer is not thread-safe, so a call pops one
# (list pop and append are atomic under the GIL) and puts it back when done;
# one that raised is left to the collector (msgpack resets it anyway).
_PACKERS: list[msgpack.Packer] = []


class DecodeError(ValueError):
    """A payload that is not a valid message: the text names the field and the fault."""


class Message(Protocol):
    SCHEMA: ClassVar[str]
    VERSION: ClassVar[int]


@dataclass(frozen=True, slots=True)
class ArraySpec:
    """What an ndarray field must be: dtype, shape (None = any length), limits.

    `codec` is how it travels when compression is asked for: "raw", "jpeg"
    (uint8 HxWx3 colour) or "mm16" (float32 metres as uint16 millimetres).
    """

    dtype: str
    shape: tuple[int | None, ...]
    max_elements: int = 16 * 1024 * 1024
    allow_nonfinite: bool = False


M = TypeVar("M")
_Decoder = Callable[[Any, str], Any]
_Encoder = Callable[[Any], Any]


@dataclass(slots=True)
class _Registered:
    cls: type
    encode_fields: Callable[[Any, bool], dict[str, Any]]
    decode_fields: Callable[[Mapping[Any, Any], str], Any]
    has_blobs: bool
    encoder: Callable[[Any, bool], bytes]
    decoder: Callable[[bytes | bytearray | memoryview], Any]


registry: dict[str, _Registered] = {}

# Compression for frames: (field spec) -> per-sample choice, set by the encoder.
_JPEG_QUALITY = 90


def message(schema: str, version: int) -> Callable[[type[M]], type[M]]:
    """Register a frozen dataclass as a message type with its schema name and version."""

    def wrap(cls: type[M]) -> type[M]:
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{cls.__name__} must be a dataclass")
        if schema in registry:
            raise TypeError(f"schema {schema!r} declared twice")
        cls.SCHEMA = schema  # type: ignore[attr-defined]
        cls.VERSION = version  # type: ignore[attr-defined]
        enc, dec, encode_plain, decode_message = _compile_struct(cls, (schema, version))
        blobs = _holds_arrays(cls)
        encoder = _make_encoder(schema, version, enc, encode_plain, blobs)
        registry[schema] = _Registered(cls, enc, dec, blobs, encoder, decode_message)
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


def _make_encoder(
    schema: str,
    version: int,
    encode_fields: Callable[[Any, bool], dict[str, Any]],
    encode_plain: Callable[[Any, bool], bytes],
    blobs: bool,
) -> Callable[[Any, bool], bytes]:
    if not blobs:
        return encode_plain

    top = {"_schema": schema, "_v": version}

    def encode_blobs(msg: Any, compress: bool = False) -> bytes:
        body = encode_fields(msg, compress)
        body.update(top)
        return _pack_with_blobs(body, lambda: {**encode_fields(msg, compress), **top})

    return encode_blobs


# Stands in for array bytes while msgpack packs the rest of a frame (see
# _pack_with_blobs); random per process, so no real field holds it by chance.
_BLOB_MARK = os.urandom(12)


def _pack_with_blobs(body: dict[str, Any], fresh_body: Callable[[], dict[str, Any]]) -> bytes:
    """The bytes packb would give for a body holding _Blobs, with each blob copied once.

    msgpack packs the tree with a 16-byte marker in place of every blob (one C
    call), then each marker's bin is swapped for the blob's header and bytes
    while joining. A bin header depends only on the bin's length and container
    headers only on item counts, so the result is exactly packb's. If a marker
    is not found exactly once, the slower part-by-part packer does the job.
    """
    views: list[memoryview] = []
    _swap_blobs(body, views)
    packed = _packb(body)
    parts: list[Any] = []
    done = 0
    for index, view in enumerate(views):
        marker = b"\xc4\x10" + _BLOB_MARK + index.to_bytes(4, "little")
        at = packed.find(marker, done)
        if at < 0 or packed.find(marker, at + 1) >= 0:
            chunks: list[Any] = []
            _pack_into(fresh_body(), chunks)
            return b"".join(chunks)
        parts.append(packed[done:at])
        parts.append(_bin_header(view.nbytes))
        parts.append(view)
        done = at + len(marker)
    parts.append(packed[done:])
    return b"".join(parts)


def _packb(value: Any) -> bytes:
    """`msgpack.packb(value, use_bin_type=True)` with a pooled Packer."""
    try:
        packer = _PACKERS.pop()
    except IndexError:
        packer = msgpack.Packer(use_bin_type=True)
    packed: bytes = packer.pack(value)
    _PACKERS.append(packer)
    return packed


def _swap_blobs(value: Any, views: list[memoryview]) -> Any:
    """Replace every _Blob in a freshly encoded tree by its marker, in place; collect views."""
    if isinstance(value, _Blob):
        views.append(value.view)
        return _BLOB_MARK + (len(views) - 1).to_bytes(4, "little")
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, _Blob | dict | list):
                value[key] = _swap_blobs(item, views)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            if isinstance(item, _Blob | dict | list):
                value[i] = _swap_blobs(item, views)
    return value


def _bin_header(n: int) -> bytes:
    if n < 256:
        return b"\xc4" + n.to_bytes(1, "big")
    if n < 65536:
        return b"\xc5" + n.to_bytes(2, "big")
    return b"\xc6" + n.to_bytes(4, "big")


class _Blob:
    """Array bytes that the encoder writes as one msgpack bin without an extra copy."""

    __slots__ = ("view",)

    def __init__(self, view: memoryview) -> None:
        self.view = view


def _pack_into(value: Any, chunks: list[Any]) -> None:
    """msgpack for a tree that holds _Blobs: the same bytes packb would give, one copy.

    msgpack's packer grows its buffer by doubling, so a multi-megabyte frame
    was copied several times; joining pre-packed parts copies each byte once.
    """
    if isinstance(value, _Blob):
        chunks.append(_bin_header(value.view.nbytes))
        chunks.append(value.view)
    elif isinstance(value, dict):
        n = len(value)
        chunks.append(bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big"))
        for k, v in value.items():
            chunks.append(msgpack.packb(k, use_bin_type=True))
            _pack_into(v, chunks)
    elif isinstance(value, list) and any(isinstance(v, _Blob | dict | list) for v in value):
        n = len(value)
        chunks.append(_container_header(n, 0x90, b"\xdc", b"\xdd"))
        for v in value:
            _pack_into(v, chunks)
    else:
        chunks.append(msgpack.packb(value, use_bin_type=True))


def decode(payload: bytes | bytearray | memoryview) -> Any:
    """Decode and validate any registered message; raises DecodeError."""
    body = _unpack(payload, views=True)
    schema = body.get("_schema")
    if not isinstance(schema, str):
        raise DecodeError("missing or non-string _schema")
    reg = registry.get(schema)
    if reg is None:
        raise DecodeError(f"unknown schema {schema!r}")
    return _decode_body(reg, body)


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


def _unpack(payload: bytes | bytearray | memoryview, *, views: bool = False) -> dict[Any, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    if views and len(payload) >= VIEW_DECODE_MIN_BYTES:
        body = _unpack_views(payload)
    else:
        try:
            body = msgpack.unpackb(payload, raw=False, strict_map_key=False)
        except Exception as exc:  # msgpack raises several unrelated types
            raise DecodeError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(body, dict):
        raise DecodeError(f"top level is {type(body).__name__}, expected a map")
    return body


def _unpack_views(payload: bytes | bytearray | memoryview) -> Any:
    """msgpack, with long bins as read-only memoryviews on `payload`: no copy of frame data.

    Reads every msgpack type the way `msgpack.unpackb(raw=False)` does, except
    ext types, which no schema uses and so are refused here. Views keep the
    payload alive as long as an array made from them lives.
    """
    view = memoryview(payload).toreadonly().cast("B")
    try:
        value, end = _read(view, 0, 0)
    except DecodeError:
        raise
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise DecodeError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if end != len(view):
        raise DecodeError(f"not msgpack: {len(view) - end} bytes after the end of the message")
    return value


def _read(view: memoryview, pos: int, depth: int) -> tuple[Any, int]:  # noqa: C901
    """One msgpack object at `pos`: (value, position after it)."""
    if depth > MAX_DEPTH:
        raise DecodeError(f"not msgpack: nested deeper than {MAX_DEPTH}")
    head = view[pos]
    pos += 1
    if head <= 0x7F:
        return head, pos
    if head >= 0xE0:
        return head - 0x100, pos
    if 0x80 <= head <= 0x8F:
        return _read_map(view, pos, head & 0x0F, depth)
    if 0x90 <= head <= 0x9F:
        return _read_array(view, pos, head & 0x0F, depth)
    if 0xA0 <= head <= 0xBF:
        return _read_str(view, pos, head & 0x1F)
    fixed = _FIXED.get(head)
    if fixed is not None:
        fmt, size = fixed
        return struct.unpack_from(fmt, view, pos)[0], pos + size
    if head == 0xC0:
        return None, pos
    if head == 0xC2:
        return False, pos
    if head == 0xC3:
        return True, pos
    sized = _SIZED.get(head)
    if sized is None:  # 0xc1 (never used) and the ext family
        raise DecodeError(f"not msgpack: type byte 0x{head:02x} at {pos - 1} is not in any schema")
    kind, fmt, size = sized
    (n,) = struct.unpack_from(fmt, view, pos)
    pos += size
    if kind == "bin":
        end = pos + n
        if end > len(view):
            raise DecodeError(f"not msgpack: bin of {n} bytes runs past the end")
        data = view[pos:end]
        return (data if n >= VIEW_MIN_BIN_BYTES else data.tobytes()), end
    if kind == "str":
        return _read_str(view, pos, n)
    if kind == "array":
        return _read_array(view, pos, n, depth)
    return _read_map(view, pos, n, depth)


def _read_str(view: memoryview, pos: int, n: int) -> tuple[str, int]:
    end = pos + n
    if end > len(view):
        raise DecodeError(f"not msgpack: str of {n} bytes runs past the end")
    return str(view[pos:end], "utf-8"), end


def _read_array(view: memoryview, pos: int, n: int, depth: int) -> tuple[list[Any], int]:
    if n > len(view) - pos:  # every item takes at least one byte
        raise DecodeError(f"not msgpack: array of {n} items runs past the end")
    items: list[Any] = []
    for _ in range(n):
        head = view[pos]
        if head <= 0x7F:  # small ints and image sizes (shapes) inline: one call less each
            items.append(head)
            pos += 1
        elif head == 0xCD:
            items.append(_UINT16.unpack_from(view, pos + 1)[0])
            pos += 3
        else:
            item, pos = _read(view, pos, depth + 1)
            items.append(item)
    return items, pos


def _read_map(view: memoryview, pos: int, n: int, depth: int) -> tuple[dict[Any, Any], int]:
    if 2 * n > len(view) - pos:  # every entry takes at least two bytes
        raise DecodeError(f"not msgpack: map of {n} entries runs past the end")
    out: dict[Any, Any] = {}
    size = len(view)
    for _ in range(n):
        head = view[pos]
        if 0xA0 <= head <= 0xBF:  # a short string: every key of the team's messages
            end = pos + 1 + (head & 0x1F)
            if end > size:
                raise DecodeError("not msgpack: str runs past the end")
            key: Any = str(view[pos + 1 : end], "utf-8")
            pos = end
        else:
            key, pos = _read(view, pos, depth + 1)
            if isinstance(key, memoryview):
                key = key.tobytes()
            elif isinstance(key, list | dict):
                raise DecodeError(f"not msgpack map key: {type(key).__name__}")
        head = view[pos]
        if head <= 0x7F:  # small values inline too: one call less each
            out[key] = head
            pos += 1
        elif head == 0xCB:
            out[key] = _DOUBLE.unpack_from(view, pos + 1)[0]
            pos += 9
        else:
            out[key], pos = _read(view, pos, depth + 1)
    return out, pos


_DOUBLE = struct.Struct(">d")
_UINT16 = struct.Struct(">H")
# Type byte -> (struct format, size) for fixed-size scalars.
_FIXED: dict[int, tuple[str, int]] = {
    0xCA: (">f", 4),
    0xCB: (">d", 8),
    0xCC: (">B", 1),
    0xCD: (">H", 2),
    0xCE: (">I", 4),
    0xCF: (">Q", 8),
    0xD0: (">b", 1),
    0xD1: (">h", 2),
    0xD2: (">i", 4),
    0xD3: (">q", 8),
}
# Type byte -> (kind, struct format of the length, its size) for sized objects.
_SIZED: dict[int, tuple[str, str, int]] = {
    0xC4: ("bin", ">B", 1),
    0xC5: ("bin", ">H", 2),
    0xC6: ("bin", ">I", 4),
    0xD9: ("str", ">B", 1),
    0xDA: ("str", ">H", 2),
    0xDB: ("str", ">I", 4),
    0xDC: ("array", ">H", 2),
    0xDD: ("array", ">I", 4),
    0xDE: ("map", ">H", 2),
    0xDF: ("map", ">I", 4),
}


def _decode_body(reg: _Registered, body: Mapping[Any, Any]) -> Any:
    version = body.get("_v")
    expected = reg.cls.VERSION  # type: ignore[attr-defined]
    if version != expected:
        raise DecodeError(f"{reg.cls.SCHEMA}: version {version!r}, this build reads {expected}")  # type: ignore[attr-defined]
    return reg.decode_fields(body, reg.cls.SCHEMA)  # type: ignore[attr-defined]


def _container_header(n: int, fix: int, head16: bytes, head32: bytes) -> bytes:
    if n < 16:
        return bytes([fix | n])
    if n < 65536:
        return head16 + n.to_bytes(2, "big")
    return head32 + n.to_bytes(4, "big")


# --- compiling per-type encoders and decoders -------------------------------


def _holds_arrays(tp: Any) -> bool:
    """Whether any field, at any depth, is an ndarray (then encode takes the blob path)."""
    if get_origin(tp) is typing.Annotated:
        return any(isinstance(e, ArraySpec) for e in get_args(tp)[1:]) or _holds_arrays(
            get_args(tp)[0]
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        hints = get_type_hints(tp, include_extras=True)
        return any(_holds_arrays(hints[f.name]) for f in dataclasses.fields(tp))
    return any(_holds_arrays(a) for a in get_args(tp) if a is not Ellipsis)


def _compile_struct(
    cls: type, top: tuple[str, int] | None = None
) -> tuple[
    Callable[[Any, bool], dict[str, Any]],
    Callable[[Mapping[Any, Any], str], Any],
    Callable[[Any, bool], bytes],
    Callable[[bytes | bytearray | memoryview], Any],
]:
    """Straight-line encoder and decoder for one dataclass, generated once per type.

    A loop over fields with a call per field cost a small message ~60 us on a
    busy machine, where every sample meets cold caches; generated code inlines
    the common scalar checks (exact type, finite float) and calls the field's
    full decoder only when the fast check fails, so errors read the same.
    Returns (fields -> map, map -> instance, instance -> msgpack bytes with
    `top`'s schema and version, only for types without arrays; msgpack bytes ->
    instance, checking `top`'s schema and version: `decode_as` in one call).
    """
    hints = get_type_hints(cls, include_extras=True)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    namespace: dict[str, Any] = {
        "cls": cls,
        "new": object.__new__,
        "DecodeError": DecodeError,
        "Mapping": Mapping,
        "MISSING": dataclasses.MISSING,
        "Packer": msgpack.Packer,
        "take_packer": _PACKERS.pop,
        "give_packer": _PACKERS.append,
        "unpackb": msgpack.unpackb,
        "unpack_views": _unpack_views,
        "MAX_PAYLOAD_BYTES": MAX_PAYLOAD_BYTES,
        "SCHEMA": top[0] if top is not None else None,
        "VERSION": top[1] if top is not None else None,
        "VIEW_DECODE_MIN_BYTES": VIEW_DECODE_MIN_BYTES if _holds_arrays(cls) else math.inf,
    }
    enc_items: list[str] = []
    dec_lines: list[str] = []
    for i, f in enumerate(fields):
        enc, dec = _compile(hints[f.name], f.name)
        namespace[f"enc_{i}"], namespace[f"dec_{i}"] = enc, dec
        value = f"obj.{f.name}"
        if enc is not _identity:
            value = f"enc_{i}({value}, compress)" if _takes_compress(enc) else f"enc_{i}({value})"
        enc_items.append(f"{f.name!r}: {value}")
        dec_lines.append(f"    v = body.get({f.name!r}, MISSING)")
        dec_lines.append("    if v is MISSING:")
        if f.default is not dataclasses.MISSING:
            namespace[f"default_{i}"] = f.default
            dec_lines.append(f"        v = default_{i}")
        elif f.default_factory is not dataclasses.MISSING:
            namespace[f"factory_{i}"] = f.default_factory
            dec_lines.append(f"        v = factory_{i}()")
        else:
            dec_lines.append(f"        raise DecodeError(where + {f'.{f.name}: missing'!r})")
        fast = _FAST_CHECKS.get(dec)
        if fast is not None:
            dec_lines.append(f"    elif {fast}:")
        else:
            dec_lines.append("    else:")
        dec_lines.append(f"        v = dec_{i}(v, where + {'.' + f.name!r})")
        dec_lines.append(f"    f_{i} = v")
    dec_lines += _construct_lines(cls, fields, namespace)
    schema, version = top if top is not None else ("", 0)
    message_items = [*enc_items, f"'_schema': {schema!r}", f"'_v': {version!r}"]
    source = "\n".join(
        [
            "def encode_fields(obj, compress):",
            f"    return {{{', '.join(enc_items)}}}",
            "",
            # _packb inlined: one call less for every sample a publisher sends.
            "def encode_message(obj, compress=False):",
            "    try:",
            "        packer = take_packer()",
            "    except IndexError:",
            "        packer = Packer(use_bin_type=True)",
            f"    packed = packer.pack({{{', '.join(message_items)}}})",
            "    give_packer(packer)",
            "    return packed",
            "",
            "def decode_fields(body, where):",
            "    if body.__class__ is not dict and not isinstance(body, Mapping):",
            "        raise DecodeError(f'{where}: expected a map, got {type(body).__name__}')",
            *dec_lines,
            "",
            # _unpack, the schema and version checks and decode_fields in one
            # function: it runs for every sample a subscription receives.
            "def decode_message(payload):",
            "    size = len(payload)",
            "    if size > MAX_PAYLOAD_BYTES:",
            "        raise DecodeError(f'payload of {size} bytes exceeds {MAX_PAYLOAD_BYTES}')",
            "    if size >= VIEW_DECODE_MIN_BYTES:",
            "        body = unpack_views(payload)",
            "    else:",
            "        try:",
            "            body = unpackb(payload, raw=False, strict_map_key=False)",
            "        except Exception as exc:  # msgpack raises several unrelated types",
            "            raise DecodeError(f'not msgpack: {type(exc).__name__}: {exc}') from None",
            "    if body.__class__ is not dict:",
            "        raise DecodeError(f'top level is {type(body).__name__}, expected a map')",
            "    if body.get('_schema') != SCHEMA:",
            "        got = body.get('_schema')",
            "        raise DecodeError(f'expected schema {SCHEMA!r}, got {got!r}')",
            "    if body.get('_v') != VERSION:",
            "        got = body.get('_v')",
            "        raise DecodeError(f'{SCHEMA}: version {got!r}, this build reads {VERSION}')",
            "    where = SCHEMA",
            *dec_lines,
        ]
    )
    exec(compile(source, f"<codec {cls.__name__}>", "exec"), namespace)  # noqa: S102
    return (
        namespace["encode_fields"],
        namespace["decode_fields"],
        namespace["encode_message"],
        namespace["decode_message"],
    )


def _construct_lines(
    cls: type, fields: list[dataclasses.Field[Any]], namespace: dict[str, Any]
) -> list[str]:
    """The end of a generated decoder: build the instance from f_0, f_1, ...

    A frozen dataclass's __init__ sets each field through object.__setattr__,
    which costs more than the decoding itself; when every field is a plain
    slot and __init__ would do nothing else, the decoder fills the slots
    directly and then runs __post_init__, which is all __init__ does.
    """
    slots = all(
        type(cls.__dict__.get(f.name)).__name__ == "member_descriptor" for f in fields
    ) and set(cls.__dataclass_fields__) == {f.name for f in fields}  # type: ignore[attr-defined]
    if not slots:
        call = ", ".join(f"{f.name}=f_{i}" for i, f in enumerate(fields))
        return [
            "    try:",
            f"        return cls({call})",
            "    except (TypeError, ValueError) as exc:  # __post_init__ checks",
            "        raise DecodeError(f'{where}: {exc}') from None",
        ]
    lines = ["    obj = new(cls)"]
    for i, f in enumerate(fields):
        namespace[f"set_{i}"] = cls.__dict__[f.name].__set__
        lines.append(f"    set_{i}(obj, f_{i})")
    if hasattr(cls, "__post_init__"):
        lines += [
            "    try:",
            "        obj.__post_init__()",
            "    except (TypeError, ValueError) as exc:",
            "        raise DecodeError(f'{where}: {exc}') from None",
        ]
    lines.append("    return obj")
    return lines


def _takes_compress(enc: Callable[..., Any]) -> bool:
    return getattr(enc, "_compress_aware", False)


def _compress_aware(fn: Callable[[Any, bool], Any]) -> Callable[[Any, bool], Any]:
    fn._compress_aware = True  # type: ignore[attr-defined]
    return fn


def _identity(value: Any) -> Any:
    return value


def _compile(tp: Any, name: str) -> tuple[Callable[..., Any], _Decoder]:  # noqa: C901
    origin = get_origin(tp)
    args = get_args(tp)

    if origin is typing.Annotated:
        base, *extras = args
        for extra in extras:
            if isinstance(extra, ArraySpec):
                return _compile_array(extra)
        return _compile(base, name)

    if origin in (typing.Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        if len(non_none) != 1:
            raise TypeError(f"{name}: only `T | None` unions are supported")
        inner_enc, inner_dec = _compile(non_none[0], name)

        def enc_opt(value: Any, compress: bool = False) -> Any:
            if value is None:
                return None
            return inner_enc(value, compress) if _takes_compress(inner_enc) else inner_enc(value)

        def dec_opt(value: Any, where: str) -> Any:
            return None if value is None else inner_dec(value, where)

        return _compress_aware(enc_opt), dec_opt

    if tp is float:
        return _identity, _decode_float
    if tp is bool:
        return _identity, _decode_bool
    if tp is int:
        return _identity, _decode_int
    if tp is str:
        return _identity, _decode_str
    if tp is bytes:
        return _identity, _decode_bytes
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return _compile_enum(tp)
    if origin is typing.Literal:
        return _compile_literal(args)
    if origin in (list, tuple):
        return _compile_sequence(origin, args, name)
    if origin is dict:
        key_tp, val_tp = args
        if key_tp is not str:
            raise TypeError(f"{name}: dict keys must be str")
        val_enc, val_dec = _compile(val_tp, name)

        def enc_dict(value: Mapping[str, Any]) -> dict[str, Any]:
            return {k: val_enc(v) for k, v in value.items()}

        def dec_dict(value: Any, where: str) -> dict[str, Any]:
            if not isinstance(value, dict):
                raise DecodeError(f"{where}: expected a map, got {type(value).__name__}")
            out = {}
            for k, v in value.items():
                if not isinstance(k, str):
                    raise DecodeError(f"{where}: key {k!r} is not a string")
                out[k] = val_dec(v, f"{where}[{k!r}]")
            return out

        return enc_dict, dec_dict
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        enc_fields, dec_fields, _, _ = _compile_struct(tp)

        def enc_struct(value: Any, compress: bool = False) -> dict[str, Any]:
            return enc_fields(value, compress)

        return _compress_aware(enc_struct), dec_fields
    raise TypeError(f"{name}: unsupported field type {tp!r}")


def _decode_float(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DecodeError(f"{where}: expected a number, got {type(value).__name__}")
    result = float(value)
    if not math.isfinite(result):
        raise DecodeError(f"{where}: {result} is not finite")
    return result


def _decode_bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise DecodeError(f"{where}: expected a bool, got {type(value).__name__}")
    return value


def _decode_int(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise DecodeError(f"{where}: expected an integer, got {type(value).__name__}")
    return value


def _decode_str(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise DecodeError(f"{where}: expected a string, got {type(value).__name__}")
    if len(value) > 65536:
        raise DecodeError(f"{where}: string of {len(value)} characters is too long")
    return value


def _decode_bytes(value: Any, where: str) -> bytes:
    if isinstance(value, memoryview):  # a long bin read without copying
        return value.tobytes()
    if not isinstance(value, bytes):
        raise DecodeError(f"{where}: expected bytes, got {type(value).__name__}")
    return value


# Decoder -> a check on `v` that is false when the value is already what the
# decoder would return; only then is the decoder skipped (see _compile_struct).
_FAST_CHECKS: dict[Callable[..., Any], str] = {
    _decode_float: "v.__class__ is not float or v - v != 0.0",  # v - v is nan for nan/inf
    _decode_int: "v.__class__ is not int",
    _decode_bool: "v.__class__ is not bool",
    _decode_str: "v.__class__ is not str or len(v) > 65536",
    _decode_bytes: "v.__class__ is not bytes",
}


def _compile_enum(tp: type[enum.Enum]) -> tuple[_Encoder, _Decoder]:
    members = {m.value: m for m in tp}

    def enc(value: enum.Enum) -> Any:
        return value.value

    def dec(value: Any, where: str) -> enum.Enum:
        try:
            return members[value]
        except (KeyError, TypeError):
            allowed = ", ".join(repr(v) for v in members)
            raise DecodeError(f"{where}: {value!r} is not one of {allowed}") from None

    return enc, dec


def _compile_literal(args: tuple[Any, ...]) -> tuple[_Encoder, _Decoder]:
    allowed = frozenset(args)

    def dec(value: Any, where: str) -> Any:
        if isinstance(value, bool) or value not in allowed:
            raise DecodeError(f"{where}: {value!r} is not one of {sorted(map(repr, allowed))}")
        return value

    return _identity, dec


def _compile_sequence(origin: Any, args: tuple[Any, ...], name: str) -> tuple[Any, _Decoder]:
    if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
        # fixed-length tuple, e.g. tuple[float, float, float] for a position
        parts = [_compile(a, name) for a in args]
        if all(enc is _identity and dec is _decode_float for enc, dec in parts):
            return _compile_float_tuple(len(parts))

        def enc_fixed(value: Any, compress: bool = False) -> list[Any]:
            return [
                e(v, compress) if _takes_compress(e) else e(v)
                for (e, _), v in zip(parts, value, strict=True)
            ]

        def dec_fixed(value: Any, where: str) -> tuple[Any, ...]:
            if not isinstance(value, list | tuple) or len(value) != len(parts):
                raise DecodeError(f"{where}: expected a list of {len(parts)} items")
            return tuple(
                d(v, f"{where}[{i}]")
                for i, ((_, d), v) in enumerate(zip(parts, value, strict=True))
            )

        return _compress_aware(enc_fixed), dec_fixed

    item_enc, item_dec = _compile(args[0], name)
    container: Callable[[Any], Any] = tuple if origin is tuple else list

    def enc_seq(value: Any, compress: bool = False) -> list[Any]:
        if _takes_compress(item_enc):
            return [item_enc(v, compress) for v in value]
        return [item_enc(v) for v in value]

    def dec_seq(value: Any, where: str) -> Any:
        if not isinstance(value, list | tuple):
            raise DecodeError(f"{where}: expected a list, got {type(value).__name__}")
        if len(value) > 100_000:
            raise DecodeError(f"{where}: list of {len(value)} items is too long")
        return container(item_dec(v, f"{where}[{i}]") for i, v in enumerate(value))

    return _compress_aware(enc_seq), dec_seq


def _compile_float_tuple(n: int) -> tuple[Any, _Decoder]:
    """A fixed tuple of finite floats (a position, a range): checked without a call per item."""

    def enc_floats(value: Any) -> list[Any]:
        items = list(value)
        if len(items) != n:
            raise ValueError(f"expected {n} items, got {len(items)}")
        return items

    def dec_floats(value: Any, where: str) -> tuple[Any, ...]:
        if (value.__class__ is list or value.__class__ is tuple) and len(value) == n:
            for v in value:
                if v.__class__ is not float or v - v != 0.0:  # not a finite float
                    break
            else:
                return tuple(value)
        if not isinstance(value, list | tuple) or len(value) != n:
            raise DecodeError(f"{where}: expected a list of {n} items")
        return tuple(_decode_float(v, f"{where}[{i}]") for i, v in enumerate(value))

    return enc_floats, dec_floats


# --- arrays -------------------------------------------------------------------


def _compile_array(spec: ArraySpec) -> tuple[Callable[[Any, bool], Any], _Decoder]:
    dtype = np.dtype(spec.dtype).newbyteorder("<")
    jpeg = spec.dtype == "uint8" and len(spec.shape) == 3 and spec.shape[-1] == 3
    mm16 = spec.dtype == "float32" and len(spec.shape) == 2

    def enc(value: np.ndarray, compress: bool = False) -> dict[str, Any]:
        arr = np.ascontiguousarray(value, dtype=dtype)
        if compress and jpeg:
            return {"codec": "jpeg", "shape": list(arr.shape), "data": _jpeg_encode(arr)}
        if compress and mm16:
            mm = np.nan_to_num(arr, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0
            data = np.clip(np.rint(mm), 0, 65535).astype("<u2").tobytes()
            return {"codec": "mm16", "shape": list(arr.shape), "data": data}
        if arr.nbytes < VIEW_MIN_BIN_BYTES:  # a camera matrix: cheaper as plain bytes
            return {"dtype": dtype_str, "shape": list(arr.shape), "data": arr.tobytes()}
        view = memoryview(arr.data).cast("B")
        return {"dtype": dtype_str, "shape": list(arr.shape), "data": _Blob(view)}

    dtype_str = dtype.str
    ndim = len(spec.shape)
    check_finite = not spec.allow_nonfinite and dtype.kind == "f"
    # Small float arrays are checked by summing them in Python (a sum of finite
    # values is finite unless it overflows, and then numpy decides): numpy's
    # isfinite cost ~40 us per call on a busy machine, more than a 3x3 matrix.
    sum_format: Literal["d", "f"] | None = None
    if dtype.isnative and dtype.kind == "f" and dtype.itemsize in (4, 8):
        sum_format = "d" if dtype.itemsize == 8 else "f"

    def dec(value: Any, where: str) -> np.ndarray:
        # Fast path: a well-formed raw array. Anything else, or any doubt, takes
        # the full path below, which names the fault.
        if value.__class__ is dict and "codec" not in value:
            shape = value.get("shape")
            data = value.get("data")
            if (
                shape.__class__ is list
                and len(shape) == ndim
                and (data.__class__ is bytes or data.__class__ is memoryview)
                and value.get("dtype") == dtype_str
            ):
                count = 1
                for got, want in zip(shape, spec.shape, strict=True):
                    if got.__class__ is not int or got < 0 or (want is not None and got != want):
                        break
                    count *= got
                else:
                    if count <= spec.max_elements and len(data) == count * dtype.itemsize:
                        arr = np.ndarray(tuple(shape), dtype, data)
                        if not check_finite:
                            return arr
                        if sum_format is not None and count <= 64:
                            total = sum(memoryview(data).cast(sum_format))
                            if total - total == 0.0:
                                return arr
                        if np.isfinite(arr).all():
                            return arr
                        raise DecodeError(f"{where}: contains NaN or inf")
        return dec_full(value, where)

    def dec_full(value: Any, where: str) -> np.ndarray:
        if not isinstance(value, dict):
            raise DecodeError(f"{where}: expected an array map, got {type(value).__name__}")
        shape = value.get("shape")
        data = value.get("data")
        if not isinstance(shape, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
        ):
            raise DecodeError(f"{where}.shape: expected a list of non-negative integers")
        if not isinstance(data, bytes | memoryview):
            raise DecodeError(f"{where}.data: expected bytes")
        _check_shape(spec, shape, where)
        codec = value.get("codec", "raw")
        if codec == "jpeg" and jpeg:
            arr = _jpeg_decode(data, shape, where)
        elif codec == "mm16" and mm16:
            raw = _from_buffer(data, np.dtype("<u2"), shape, where)
            arr = raw.astype(np.float32) * np.float32(0.001)
        elif codec == "raw":
            if value.get("dtype") != dtype.str:
                raise DecodeError(f"{where}.dtype: {value.get('dtype')!r}, expected {dtype.str!r}")
            arr = _from_buffer(data, dtype, shape, where)
        else:
            raise DecodeError(f"{where}.codec: {codec!r} is not valid for this field")
        if not spec.allow_nonfinite and arr.dtype.kind == "f" and not np.isfinite(arr).all():
            raise DecodeError(f"{where}: contains NaN or inf")
        return arr

    return _compress_aware(enc), dec


def _check_shape(spec: ArraySpec, shape: list[int], where: str) -> None:
    if len(shape) != len(spec.shape):
        raise DecodeError(f"{where}: {len(shape)}-D array, expected {len(spec.shape)}-D")
    for got, want in zip(shape, spec.shape, strict=True):
        if want is not None and got != want:
            raise DecodeError(f"{where}: shape {tuple(shape)}, expected {spec.shape}")
    if math.prod(shape) > spec.max_elements:
        raise DecodeError(f"{where}: {math.prod(shape)} elements exceed {spec.max_elements}")


def _from_buffer(
    data: bytes | memoryview, dtype: np.dtype[Any], shape: list[int], where: str
) -> np.ndarray:
    expected = math.prod(shape) * dtype.itemsize
    if len(data) != expected:
        raise DecodeError(f"{where}.data: {len(data)} bytes, shape needs {expected}")
    # A read-only view on the payload (it keeps the payload alive): no copy on the hot path.
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _jpeg_encode(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf)


def _jpeg_decode(data: bytes | memoryview, shape: list[int], where: str) -> np.ndarray:
    import cv2

    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or list(bgr.shape) != shape:
        raise DecodeError(f"{where}: JPEG does not decode to shape {tuple(shape)}")
    return np.ascontiguousarray(bgr[:, :, ::-1])
