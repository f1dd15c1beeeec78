"""Speed layer: msgpack bytes of a message, with each frame array copied once.

What it writes is byte for byte what `msgpack.packb(body, use_bin_type=True)`
writes (tests/team/test_codec_layers.py holds it to that); only the copies differ.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import msgpack

# Packers kept for reuse. `msgpack.packb` builds a Packer, and mallocs its
# 256 kB buffer, for every call: on a busy machine that was ~6 us of a small
# message's ~19 us encode. A Packer is not thread-safe, so a call pops one
# (list pop and append are atomic under the GIL) and puts it back when done;
# one that raised is left to the collector (msgpack resets it anyway).
PACKERS: list[msgpack.Packer] = []


def make_encoder(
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
        return pack_with_blobs(body, lambda: {**encode_fields(msg, compress), **top})

    return encode_blobs


# Stands in for array bytes while msgpack packs the rest of a frame (see
# pack_with_blobs); random per process, so no real field holds it by chance.
_BLOB_MARK = os.urandom(12)


def pack_with_blobs(body: dict[str, Any], fresh_body: Callable[[], dict[str, Any]]) -> bytes:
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
        packer = PACKERS.pop()
    except IndexError:
        packer = msgpack.Packer(use_bin_type=True)
    packed: bytes = packer.pack(value)
    PACKERS.append(packer)
    return packed


def _swap_blobs(value: Any, views: list[memoryview]) -> Any:
    """Replace every Blob in a freshly encoded tree by its marker, in place; collect views."""
    if isinstance(value, Blob):
        views.append(value.view)
        return _BLOB_MARK + (len(views) - 1).to_bytes(4, "little")
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, Blob | dict | list):
                value[key] = _swap_blobs(item, views)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            if isinstance(item, Blob | dict | list):
                value[i] = _swap_blobs(item, views)
    return value


def _bin_header(n: int) -> bytes:
    if n < 256:
        return b"\xc4" + n.to_bytes(1, "big")
    if n < 65536:
        return b"\xc5" + n.to_bytes(2, "big")
    return b"\xc6" + n.to_bytes(4, "big")


class Blob:
    """Array bytes that the encoder writes as one msgpack bin without an extra copy."""

    __slots__ = ("view",)

    def __init__(self, view: memoryview) -> None:
        self.view = view


def _pack_into(value: Any, chunks: list[Any]) -> None:
    """msgpack for a tree that holds _Blobs: the same bytes packb would give, one copy.

    msgpack's packer grows its buffer by doubling, so a multi-megabyte frame
    was copied several times; joining pre-packed parts copies each byte once.
    """
    if isinstance(value, Blob):
        chunks.append(_bin_header(value.view.nbytes))
        chunks.append(value.view)
    elif isinstance(value, dict):
        n = len(value)
        chunks.append(bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big"))
        for k, v in value.items():
            chunks.append(msgpack.packb(k, use_bin_type=True))
            _pack_into(v, chunks)
    elif isinstance(value, list) and any(isinstance(v, Blob | dict | list) for v in value):
        n = len(value)
        chunks.append(_container_header(n, 0x90, b"\xdc", b"\xdd"))
        for v in value:
            _pack_into(v, chunks)
    else:
        chunks.append(msgpack.packb(value, use_bin_type=True))


def _container_header(n: int, fix: int, head16: bytes, head32: bytes) -> bytes:
    if n < 16:
        return bytes([fix | n])
    if n < 65536:
        return head16 + n.to_bytes(2, "big")
    return head32 + n.to_bytes(4, "big")
