"""The codec's fast paths give what the plain paths give, and refuse what they refuse.

Frames of 256 kB and more are read by `reader.unpack_views` (bins as views, no copy);
encoders and decoders are generated per type; arrays have a fast decode path;
the bus's inboxes and rates run without locks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from team import codec
from team import messages as m
from team.bus import BusStats, Inbox
from team.codec.reader import VIEW_DECODE_MIN_BYTES, unpack_views


def big_frame(**changes: Any) -> m.RgbdFrame:
    # 320x240: 230 kB of RGB and 307 kB of depth, each above VIEW_DECODE_MIN_BYTES.
    rng = np.random.default_rng(3)
    base = m.RgbdFrame(
        camera="wide",
        stamp=2.5,
        seq=11,
        K=np.array([[100.0, 0, 160], [0, 100.0, 120], [0, 0, 1]]),
        world_T_camera=np.eye(4),
        rgb=rng.integers(0, 255, (240, 320, 3), dtype=np.uint8),
        depth=rng.random((240, 320), dtype=np.float32),
        sent_wall=1.0e9,
    )
    return dataclasses.replace(base, **changes)


def body_of(msg: Any) -> dict[str, Any]:
    return msgpack.unpackb(codec.encode(msg))


def pack(body: dict[str, Any]) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


def plain(value: Any) -> Any:
    """What msgpack.unpackb gives, from what unpack_views gives (views to bytes)."""
    if isinstance(value, memoryview):
        return value.tobytes()
    if isinstance(value, list):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


msgpack_trees = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=False, width=32)  # exact in both float widths
    | st.text(max_size=40)
    | st.binary(max_size=2000),
    lambda children: (
        st.lists(children, max_size=20)
        | st.dictionaries(
            st.text(max_size=8) | st.integers(-(2**63), 2**64 - 1), children, max_size=20
        )
    ),
    max_leaves=60,
)


@settings(max_examples=300, deadline=None)
@given(tree=msgpack_trees, single_float=st.booleans())
def test_view_reader_reads_what_msgpack_reads(tree: Any, single_float: bool) -> None:
    payload = msgpack.packb(tree, use_bin_type=True, use_single_float=single_float)
    expected = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    assert plain(unpack_views(payload)) == expected


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_view_reader_refuses_garbage_with_decode_error(payload: bytes) -> None:
    with contextlib.suppress(codec.DecodeError):
        unpack_views(payload)


def test_view_reader_refuses_what_no_schema_holds() -> None:
    for payload in (
        b"\xc1",  # never used
        msgpack.packb(msgpack.ExtType(5, b"abc")),
        msgpack.packb({"a": 1}) + b"\x00",  # trailing bytes
        b"\xdd\xff\xff\xff\xff",  # array longer than the payload
        b"\xc6\x00\x10\x00\x00abc",  # bin longer than the payload
        b"\xa3\xff\xfe\xfd",  # not UTF-8
        b"\x91" * 100 + b"\xc0",  # nested deeper than any schema
    ):
        with pytest.raises(codec.DecodeError):
            unpack_views(payload)


def test_big_frame_round_trip_decodes_arrays_as_views() -> None:
    original = big_frame()
    payload = codec.encode(original)
    assert len(payload) >= VIEW_DECODE_MIN_BYTES
    decoded = codec.decode_as(m.RgbdFrame, payload)
    assert decoded == dataclasses.replace(decoded)  # a well-formed instance
    for name in ("K", "world_T_camera", "rgb", "depth"):
        got, want = getattr(decoded, name), getattr(original, name)
        assert got.shape == want.shape and got.dtype == want.dtype
        assert np.array_equal(got, want)
    # RGB and depth are read-only views on the payload, not copies.
    assert not decoded.rgb.flags.writeable and decoded.rgb.base is not None
    assert not decoded.depth.flags.owndata
    assert codec.decode(payload).seq == original.seq


def test_frame_encoding_is_plain_msgpack() -> None:
    payload = codec.encode(big_frame())
    # Byte for byte what msgpack itself writes for the same map.
    assert msgpack.packb(msgpack.unpackb(payload), use_bin_type=True) == payload


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda b: b["K"].update(data=np.full((3, 3), np.inf).tobytes()), "K: contains NaN"),
        (lambda b: b["K"].update(shape=[3, 4]), r"K: shape \(3, 4\)"),
        (lambda b: b["depth"].update(shape=[240, 319]), "depth.data: .* bytes, shape needs"),
        (lambda b: b["depth"].update(shape=[240, -320]), "depth.shape: expected a list"),
        (lambda b: b["depth"].update(shape=[240.0, 320]), "depth.shape: expected a list"),
        (lambda b: b["rgb"].update(dtype="<u2"), "rgb.dtype"),
        (lambda b: b["rgb"].update(codec="bogus"), "rgb.codec"),
        (lambda b: b["rgb"].update(data="text"), "rgb.data: expected bytes"),
        (lambda b: b.update(rgb=[1, 2, 3]), "rgb: expected an array map"),
        (lambda b: b.pop("depth"), "depth: missing"),
        (lambda b: b.update(stamp=float("nan")), "stamp: nan is not finite"),
        (lambda b: b.update(seq=True), "seq: expected an integer"),
        (lambda b: b.update(depth_range=[0.5]), "depth_range: expected a list of 2"),
        (lambda b: b.update(depth_range=[0.5, float("inf")]), r"depth_range\[1\]: inf is not"),
        (lambda b: b.update(depth_range=[0.5, "far"]), r"depth_range\[1\]: expected a number"),
        (lambda b: b.update(_v=2), "version 2"),
    ],
)
def test_big_frame_faults_are_refused(mutate: Any, reason: str) -> None:
    body = body_of(big_frame())
    mutate(body)
    payload = pack(body)
    assert len(payload) >= VIEW_DECODE_MIN_BYTES or "depth" not in body
    with pytest.raises(codec.DecodeError, match=reason):
        codec.decode_as(m.RgbdFrame, payload)


def test_big_frame_sizes_must_agree() -> None:
    body = body_of(big_frame())
    body["rgb"] = {"dtype": "|u1", "shape": [120, 160, 3], "data": bytes(120 * 160 * 3)}
    with pytest.raises(codec.DecodeError, match="sizes differ"):
        codec.decode(pack(body))


def test_truncated_big_frames_are_refused() -> None:
    payload = codec.encode(big_frame())
    for cut in [*range(1, 300, 7), len(payload) - 1, len(payload) // 2]:
        with pytest.raises(codec.DecodeError):
            codec.decode_as(m.RgbdFrame, payload[:cut] + bytes(VIEW_DECODE_MIN_BYTES))


def test_small_float_arrays_with_huge_finite_values_pass() -> None:
    # Their sum overflows to inf; the exact check must still accept them.
    k = np.array([[1e308, 0, 1e308], [0, 1e308, 1e308], [0, 0, 1]])
    decoded = codec.decode(codec.encode(big_frame(K=k)))
    assert np.array_equal(decoded.K, k)
    minus = np.array([[1e308, 0, -1e308], [0, 1e308, -1e308], [1e308, 1e308, -1e308]])
    assert np.array_equal(codec.decode(codec.encode(big_frame(K=minus))).K, minus)


def test_decoded_fields_skip_init_but_keep_its_checks() -> None:
    # Decoding fills slots directly; __post_init__ still runs and defaults still apply.
    body = body_of(big_frame())
    del body["depth_range"], body["sent_wall"]
    decoded = codec.decode(pack(body))
    assert decoded.depth_range == (0.5, 3.5) and decoded.sent_wall == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        decoded.seq = 3  # type: ignore[misc]
    probe = codec.decode(codec.encode(m.Probe(1, 2.0, b"x" * 5000)))
    assert probe == m.Probe(1, 2.0, b"x" * 5000) and type(probe.payload) is bytes


def test_encoder_and_decoder_for_are_encode_and_decode_as() -> None:
    msg = m.Probe(7, 3.5, b"abc", "note")
    assert codec.encoder_for(m.Probe)(msg, False) == codec.encode(msg)
    assert codec.decoder_for(m.Probe)(codec.encode(msg)) == msg
    with pytest.raises(TypeError):
        codec.decoder_for(int)
    with pytest.raises(codec.DecodeError, match="expected schema 'probe'"):
        codec.decoder_for(m.Probe)(codec.encode(big_frame()))


def test_inbox_latest_keeps_the_newest_and_wakes() -> None:
    wake = threading.Event()
    inbox: Inbox[int] = Inbox("latest", wake=wake)
    assert inbox.take() is None and inbox.drain() == []
    inbox.put(1)
    inbox.put(2)
    assert wake.is_set() and len(inbox) == 1
    assert inbox.take() == 2 and inbox.take() is None


def test_inbox_fifo_counts_overflow_and_drains_in_order() -> None:
    inbox: Inbox[int] = Inbox("fifo", depth=3)
    for i in range(5):
        inbox.put(i)
    assert inbox.overflowed == 2
    assert inbox.take() == 2
    assert inbox.drain() == [3, 4] and len(inbox) == 0


def test_inbox_from_many_threads_loses_nothing() -> None:
    inbox: Inbox[int] = Inbox("fifo", depth=100_000)
    got: list[int] = []
    done = threading.Event()

    def consume() -> None:
        while not done.is_set() or len(inbox):
            got.extend(inbox.drain())

    consumer = threading.Thread(target=consume)
    consumer.start()
    producers = [
        threading.Thread(target=lambda k=k: [inbox.put(k * 10_000 + i) for i in range(5000)])
        for k in range(4)
    ]
    for p in producers:
        p.start()
    for p in producers:
        p.join()
    done.set()
    consumer.join()
    assert sorted(got) == sorted(k * 10_000 + i for k in range(4) for i in range(5000))


def test_stats_totals_are_the_rates_counts() -> None:
    stats = BusStats()
    for _ in range(3):
        stats.received("a")
    stats.received("b")
    stats.published("c")
    stats.dropped("a", "malformed", "bad")
    rates, counters = stats.snapshot()
    assert counters["received"] == 4 and counters["published"] == 1
    assert counters["dropped_malformed"] == 1
    assert math.isclose(rates["in:a"], 1.5)  # 3 samples over the 2 s window
