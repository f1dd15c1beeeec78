"""Every message type round-trips; malformed payloads are refused with a reason."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import subprocess
import sys
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from team import codec, keys
from team import messages as m
from tests.team.strategies import message

ALL_TYPES = sorted({entry.cls for entry in codec.registry.values()}, key=lambda c: c.__name__)


def equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b)
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
    return bool(a == b)


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.__name__)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_round_trip(cls: type, data: st.DataObject) -> None:
    msg = data.draw(message(cls))
    payload = codec.encode(msg)
    assert equal(codec.decode(payload), msg)
    # Plain msgpack reads it too, with the schema name and version on top.
    plain = msgpack.unpackb(payload)
    assert plain["_schema"] == cls.SCHEMA and plain["_v"] == cls.VERSION


def test_every_topic_type_is_registered() -> None:
    for topic in keys.ALL_TOPICS:
        assert topic.type.SCHEMA in codec.registry


def frame(**changes: Any) -> m.RgbdFrame:
    base = m.RgbdFrame(
        camera="wide",
        stamp=1.5,
        seq=7,
        K=np.array([[100.0, 0, 16], [0, 100.0, 12], [0, 0, 1]]),
        world_T_camera=np.eye(4),
        rgb=np.full((24, 32, 3), 200, np.uint8),
        depth=np.linspace(0.5, 3.0, 24 * 32, dtype=np.float32).reshape(24, 32),
    )
    return dataclasses.replace(base, **changes)


def test_frame_compression_round_trip_within_tolerance() -> None:
    original = frame()
    decoded = codec.decode(codec.encode(original, compress=True))
    assert decoded.rgb.shape == original.rgb.shape
    assert np.abs(decoded.rgb.astype(int) - 200).max() <= 3  # JPEG of a flat image
    assert np.abs(decoded.depth - original.depth).max() <= 0.0006  # 1 mm steps
    assert len(codec.encode(original, compress=True)) < len(codec.encode(original)) / 2


def body_of(msg: Any) -> dict[str, Any]:
    return msgpack.unpackb(codec.encode(msg))


def pack(body: dict[str, Any]) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


WARNING = m.DangerWarning(2.0, m.WarningLevel.RED, 0.8, [], "robot approaches debris", 10.0)


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda b: b.pop("level"), "level: missing"),
        (lambda b: b.update(level="purple"), "level: 'purple' is not one of"),
        (lambda b: b.update(theta_danger=float("nan")), "theta_danger: nan is not finite"),
        (lambda b: b.update(theta_danger="high"), "theta_danger: expected a number"),
        (lambda b: b.update(_v=99), "version 99"),
        (lambda b: b.update(_schema="nonsense"), "unknown schema 'nonsense'"),
        (lambda b: b.update(dangerous={"a": 1}), "dangerous: expected a list"),
        (lambda b: b.update(stamp=True), "stamp: expected a number, got bool"),
    ],
)
def test_malformed_fields_are_refused(mutate: Any, reason: str) -> None:
    body = body_of(WARNING)
    mutate(body)
    with pytest.raises(codec.DecodeError, match=reason.replace("(", r"\(")):
        codec.decode(pack(body))


@pytest.mark.parametrize(
    "payload",
    [b"", b"\xc1", b"\x93\x01\x02\x03", bytes(range(256)), msgpack.packb(3.5)],
    ids=["empty", "reserved-byte", "array", "random", "scalar"],
)
def test_garbage_is_refused(payload: bytes) -> None:
    with pytest.raises(codec.DecodeError):
        codec.decode(payload)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=256))
def test_random_bytes_never_escape_as_other_errors(payload: bytes) -> None:
    with contextlib.suppress(codec.DecodeError):
        codec.decode(payload)


def test_array_faults() -> None:
    body = body_of(frame())
    body["depth"]["shape"] = [24, 31]
    with pytest.raises(codec.DecodeError, match="depth.data: .* bytes, shape needs"):
        codec.decode(pack(body))
    body = body_of(frame())
    body["K"]["shape"] = [4, 4]
    with pytest.raises(codec.DecodeError, match=r"K: shape \(4, 4\), expected \(3, 3\)"):
        codec.decode(pack(body))
    body = body_of(frame())
    body["rgb"]["dtype"] = "<f8"
    with pytest.raises(codec.DecodeError, match="rgb.dtype"):
        codec.decode(pack(body))
    body = body_of(frame())
    body["rgb"]["shape"] = [100_000, 100_000, 3]
    with pytest.raises(codec.DecodeError, match="elements exceed"):
        codec.decode(pack(body))
    body = body_of(frame())
    body["K"]["data"] = np.full((3, 3), np.nan).tobytes()
    with pytest.raises(codec.DecodeError, match="K: contains NaN"):
        codec.decode(pack(body))


def test_rgb_and_depth_sizes_must_agree() -> None:
    body = body_of(frame())
    small = frame(rgb=np.zeros((12, 16, 3), np.uint8), depth=np.zeros((12, 16), np.float32))
    body["rgb"] = body_of(small)["rgb"]
    with pytest.raises(codec.DecodeError, match="sizes differ"):
        codec.decode(pack(body))


def test_nan_depth_is_allowed_as_no_return() -> None:
    depth = np.full((24, 32), np.nan, np.float32)
    decoded = codec.decode(codec.encode(frame(depth=depth)))
    assert math.isnan(float(decoded.depth[0, 0]))


def test_decode_as_checks_the_schema() -> None:
    with pytest.raises(codec.DecodeError, match="expected schema 'rgbd_frame'"):
        codec.decode_as(m.RgbdFrame, codec.encode(WARNING))


def test_every_type_compiles_and_only_when_first_used() -> None:
    # Generated lazily (start-up): importing the messages generates none in a fresh process.
    code = (
        "import team.messages\nfrom team import codec\n"
        "print(sum(r._compiled is not None for r in codec.registry.values()))"
    )
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert fresh.returncode == 0, fresh.stderr
    assert fresh.stdout.strip() == "0"
    for entry in codec.registry.values():  # a declaration the generator cannot take fails here
        assert callable(entry.encoder) and callable(entry.decoder)
