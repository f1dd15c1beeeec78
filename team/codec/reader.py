"""Speed layer: msgpack read with long bins as views on the payload, no copy of frames.

Reads what `msgpack.unpackb(payload, raw=False)` reads, the same values (bins as
memoryviews instead of bytes), and refuses with DecodeError what is not msgpack.
"""

from __future__ import annotations

import struct
from typing import Any

import msgpack

from team.codec.contract import MAX_PAYLOAD_BYTES, DecodeError

# Payloads of array-holding types at least this large are read by `unpack_views`,
# which hands msgpack bins out as views on the payload instead of copying them.
# Below it msgpack's C reader, copies included, is faster. Measured here (warm):
# 135 kB frame 5 us with msgpack, 18 us with views; 538 kB (320x240) 127 us
# against 18 us; 2.1 MB (640x480) 173 us against 18 us.
VIEW_DECODE_MIN_BYTES = 256 * 1024
# Bins at least this long come out of `unpack_views` as memoryviews.
VIEW_MIN_BIN_BYTES = 1024
# Deeper nesting than any schema has is refused rather than recursed into.
MAX_DEPTH = 32


def unpack(payload: bytes | bytearray | memoryview, *, views: bool = False) -> dict[Any, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    if views and len(payload) >= VIEW_DECODE_MIN_BYTES:
        body = unpack_views(payload)
    else:
        try:
            body = msgpack.unpackb(payload, raw=False, strict_map_key=False)
        except Exception as exc:  # msgpack raises several unrelated types
            raise DecodeError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(body, dict):
        raise DecodeError(f"top level is {type(body).__name__}, expected a map")
    return body


def unpack_views(payload: bytes | bytearray | memoryview) -> Any:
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
