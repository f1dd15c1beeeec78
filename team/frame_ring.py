"""Camera frames on one host with one copy: pixels written once into a shared-memory ring,
and Zenoh carrying which slot holds them.

zenoh-python 1.10's shared memory takes only `bytes` in and gives only `bytes` out, so a
frame through it is copied three times (the arrays into the encoded message, the message
into a shared-memory chunk, the chunk out again on the receiving side). With
`zenoh.frame_ring` on, a camera publisher instead copies the colour and depth arrays once
into the next slot of a ring file in /dev/shm and puts a small `RgbdFrameInRing` on the
camera's own key (DESIGN §2's key space is unchanged): the stamp, the sequence numbers and
where the frame is; the slot holds the intrinsics, the pose and the depth range beside the
pixels, so the message stays a few scalars to encode and validate. A subscriber on the
same host maps the ring read-only and gets an `RgbdFrame` whose arrays are views on the
slot: no copy at all.

What must stay true:
- A slot's header carries the frame's sequence number, written after the pixels (and
  cleared before they are overwritten); a reader checks it, so a frame whose slot was
  already reused is dropped as malformed, never handed on with another frame's pixels.
- The ring holds `RING_SLOTS` frames: a frame is valid until that many newer ones were
  sent. Agents take the latest frame and work on it at once; whoever keeps
  pixels longer copies them.
- Only a host that shares this host's /dev/shm can read a ring (the boot id and the file
  say so); a subscriber elsewhere drops the reference with one line that says to publish
  frames inline there (`zenoh.frame_ring = false`, the default), as Zenoh then carries them.
"""

from __future__ import annotations

import contextlib
import math
import mmap
import os
import struct
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from team import codec
from team.codec import message
from team.messages import RgbdFrame

__all__ = ["FrameRing", "RgbdFrameInRing", "RingReader", "decoder_for", "frame_encoder"]

SHM_DIR = Path("/dev/shm")
# Slots per ring: a frame stays valid until RING_SLOTS newer ones were sent (1.6 s at
# 15 Hz); a 640x480 ring takes 52 MB of /dev/shm.
RING_SLOTS = 24
# Slot header: the frame's slot sequence number (0 while the slot is being written).
_HEADER = struct.Struct("<Q")
_ALIGN = 64
# After the header: K (9), world_T_camera (16) and depth_range (2) as float64.
_META_FLOATS = 9 + 16 + 2
_META_OFFSET = _ALIGN
# A message smaller than this may be a reference; inline frames are far larger.
_REFERENCE_MAX_BYTES = 4096


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


BOOT_ID = _boot_id()


def _aligned(n: int) -> int:
    return (n + _ALIGN - 1) // _ALIGN * _ALIGN


@message("rgbd_frame_in_ring", 1)
@dataclass(frozen=True, slots=True)
class RgbdFrameInRing:
    """An RgbdFrame whose pixels wait in slot `slot` of ring file `ring` on host `host`."""

    camera: str
    stamp: float
    seq: int
    sent_wall: float
    host: str  # the boot id of the host whose /dev/shm holds the ring
    ring: str  # file name in /dev/shm
    slot: int
    slot_seq: int  # what the slot's header says while it holds this frame's pixels
    height: int
    width: int


@dataclass(frozen=True, slots=True)
class _Layout:
    height: int
    width: int
    slots: int

    @property
    def rgb_bytes(self) -> int:
        return self.height * self.width * 3

    @property
    def depth_bytes(self) -> int:
        return self.height * self.width * 4

    @property
    def rgb_offset(self) -> int:
        return _META_OFFSET + _aligned(_META_FLOATS * 8)  # after the header and the metadata

    @property
    def depth_offset(self) -> int:
        return self.rgb_offset + _aligned(self.rgb_bytes)

    @property
    def slot_bytes(self) -> int:
        return self.depth_offset + _aligned(self.depth_bytes)

    @property
    def file_bytes(self) -> int:
        return self.slots * self.slot_bytes


class FrameRing:
    """The writing end: one ring file per publisher, made anew when the frame size changes."""

    def __init__(self, label: str, slots: int = RING_SLOTS) -> None:
        self._label = "".join(c if c.isalnum() else "-" for c in label)
        self._slots = slots
        self._layout: _Layout | None = None
        self._map: mmap.mmap | None = None
        self._path: Path | None = None
        self._written = 0

    def _open(self, height: int, width: int) -> _Layout:
        self.close()
        remove_orphans()
        layout = _Layout(height, width, self._slots)
        name = f"gestalt-ring-{self._label}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        path = SHM_DIR / name
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.ftruncate(fd, layout.file_bytes)
            self._map = mmap.mmap(fd, layout.file_bytes)
        finally:
            os.close(fd)
        zeros = bytes(layout.slot_bytes)
        for slot in range(layout.slots):  # touch every page once, here, not per frame
            self._map[slot * layout.slot_bytes : (slot + 1) * layout.slot_bytes] = zeros
        self._path, self._layout, self._written = path, layout, 0
        return layout

    def write(self, frame: RgbdFrame) -> RgbdFrameInRing:
        """Copy the frame's pixels into the next slot (the one copy); where they are."""
        h, w = frame.height, frame.width
        layout = self._layout
        if layout is None or (layout.height, layout.width) != (h, w):
            layout = self._open(h, w)
        assert self._map is not None and self._path is not None
        self._written += 1
        slot = (self._written - 1) % layout.slots
        base = slot * layout.slot_bytes
        buffer = self._map
        _HEADER.pack_into(buffer, base, 0)  # being written: no reader takes it now
        meta = np.frombuffer(buffer, np.float64, _META_FLOATS, base + _META_OFFSET)
        meta[:9] = frame.K.ravel()
        meta[9:25] = frame.world_T_camera.ravel()
        meta[25:] = frame.depth_range
        rgb = np.frombuffer(buffer, np.uint8, layout.rgb_bytes, base + layout.rgb_offset)
        np.copyto(rgb.reshape(h, w, 3), frame.rgb, casting="no")
        depth = np.frombuffer(buffer, np.float32, h * w, base + layout.depth_offset)
        np.copyto(depth.reshape(h, w), frame.depth, casting="no")
        _HEADER.pack_into(buffer, base, self._written)
        return RgbdFrameInRing(
            camera=frame.camera,
            stamp=frame.stamp,
            seq=frame.seq,
            sent_wall=frame.sent_wall,
            host=BOOT_ID,
            ring=self._path.name,
            slot=slot,
            slot_seq=self._written,
            height=h,
            width=w,
        )

    def close(self) -> None:
        """Unmap and remove the ring file (readers keep what they mapped until they drop it)."""
        if self._map is not None:
            with contextlib.suppress(BufferError):  # a view still alive: the OS frees it later
                self._map.close()
            self._map = None
        if self._path is not None:
            with contextlib.suppress(FileNotFoundError):
                self._path.unlink()
            self._path = None
        self._layout = None


def remove_orphans() -> int:
    """Remove the rings of writers that died without closing them (a SIGKILL); how many."""
    removed = 0
    for path in SHM_DIR.glob("gestalt-ring-*"):
        try:
            pid = int(path.name.rsplit("-", 2)[-2])
            os.kill(pid, 0)
        except ValueError:
            continue
        except ProcessLookupError:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed += 1
        except PermissionError:  # alive, someone else's
            continue
    return removed


class RingReader:
    """The reading end: rings mapped read-only once each, frames as views on their slots."""

    def __init__(self) -> None:
        self._maps: dict[str, tuple[mmap.mmap, _Layout]] = {}

    def _mapped(self, ref: RgbdFrameInRing) -> tuple[mmap.mmap, _Layout]:
        found = self._maps.get(ref.ring)
        if found is not None and (found[1].height, found[1].width) == (ref.height, ref.width):
            return found
        if ref.host != BOOT_ID or "/" in ref.ring or not ref.ring.startswith("gestalt-ring-"):
            raise codec.DecodeError(
                "a frame by reference to another host's shared memory: publish frames "
                "inline there (zenoh.frame_ring = false)"
            )
        path = SHM_DIR / ref.ring
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError as exc:
            raise codec.DecodeError(
                f"frame ring {ref.ring} cannot be opened ({exc.strerror}): another /dev/shm, "
                "or its publisher is gone; publish frames inline (zenoh.frame_ring = false)"
            ) from None
        try:
            size = os.fstat(fd).st_size
            view = mmap.mmap(fd, size, prot=mmap.PROT_READ)
        finally:
            os.close(fd)
        slot_bytes = _Layout(ref.height, ref.width, 1).slot_bytes
        if size == 0 or size % slot_bytes:
            view.close()
            raise codec.DecodeError(f"frame ring {ref.ring} does not fit {ref.width}x{ref.height}")
        layout = _Layout(ref.height, ref.width, size // slot_bytes)
        if len(self._maps) >= 8:  # rings of publishers that restarted: forget the oldest
            self._maps.pop(next(iter(self._maps)))
        self._maps[ref.ring] = (view, layout)
        return view, layout

    def frame(self, ref: RgbdFrameInRing) -> RgbdFrame:
        """The frame `ref` names, its arrays read-only views on the ring; DecodeError when
        the slot no longer (or not yet) holds it."""
        view, layout = self._mapped(ref)
        if not 0 <= ref.slot < layout.slots:
            raise codec.DecodeError(f"slot {ref.slot} outside the ring's {layout.slots}")
        base = ref.slot * layout.slot_bytes
        if _HEADER.unpack_from(view, base)[0] != ref.slot_seq:
            raise codec.DecodeError("frame overwritten in its ring before it was read")
        h, w = ref.height, ref.width
        meta = np.frombuffer(view, np.float64, _META_FLOATS, base + _META_OFFSET)
        if not math.isfinite(float(meta.sum())):  # a sum of finite values is finite
            raise codec.DecodeError("frame ring slot: non-finite K, pose or depth range")
        rgb = np.frombuffer(view, np.uint8, layout.rgb_bytes, base + layout.rgb_offset)
        depth = np.frombuffer(view, np.float32, h * w, base + layout.depth_offset)
        frame = RgbdFrame(
            camera=ref.camera,
            stamp=ref.stamp,
            seq=ref.seq,
            # Copies (25 numbers): whoever keeps a frame's geometry keeps it whole.
            K=meta[:9].reshape(3, 3).copy(),
            world_T_camera=meta[9:25].reshape(4, 4).copy(),
            rgb=rgb.reshape(h, w, 3),
            depth=depth.reshape(h, w),
            depth_range=(float(meta[25]), float(meta[26])),
            sent_wall=ref.sent_wall,
        )
        # The pixels were read while the writer may have begun the slot again: check.
        if _HEADER.unpack_from(view, base)[0] != ref.slot_seq:
            raise codec.DecodeError("frame overwritten in its ring while it was read")
        return frame


def frame_encoder(label: str) -> tuple[Callable[[Any, bool], bytes], FrameRing]:
    """An encoder for a camera publisher: pixels into a ring, the reference encoded."""
    ring = FrameRing(label)
    encode_ref = codec.encoder_for(RgbdFrameInRing)

    def encode(frame: RgbdFrame, _compress: bool) -> bytes:
        return encode_ref(ring.write(frame), False)

    return encode, ring


_READER = RingReader()


def decoder_for(cls: type[Any]) -> Callable[[bytes | bytearray | memoryview], Any]:
    """codec.decoder_for(cls); for RgbdFrame, one that also resolves frames in a ring."""
    decode = codec.decoder_for(cls)
    if cls is not RgbdFrame:
        return decode

    decode_ref = codec.decoder_for(RgbdFrameInRing)
    marker = RgbdFrameInRing.SCHEMA.encode()  # type: ignore[attr-defined]

    def decode_frame(payload: bytes | bytearray | memoryview) -> Any:
        # A reference names its schema (a few hundred bytes in all); the rest is inline.
        if len(payload) < _REFERENCE_MAX_BYTES and marker in bytes(payload):
            return _READER.frame(decode_ref(payload))
        return decode(payload)

    return decode_frame
