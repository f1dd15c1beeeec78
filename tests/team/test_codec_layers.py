"""Each speed layer of team.codec against plain msgpack: the bytes and values it must give.

(The reader's own check, `unpack_views` reading what msgpack reads on random trees,
is in test_codec_fast_paths.py.)
"""

from __future__ import annotations

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from team import codec
from team import messages as m
from team.codec.compiled import compile_struct
from team.codec.packing import Blob, pack_with_blobs

blob_bytes = st.binary(min_size=0, max_size=3000)
leaves = st.one_of(st.integers(-(2**31), 2**31), st.text(max_size=20), st.none(), st.booleans())


@settings(max_examples=60, deadline=None)
@given(
    blobs=st.lists(blob_bytes, min_size=1, max_size=4),
    extra=st.dictionaries(st.text(min_size=1, max_size=8), leaves, max_size=5),
)
def test_packing_with_blobs_writes_exactly_what_packb_writes(
    blobs: list[bytes], extra: dict[str, object]
) -> None:
    def body(as_blob: bool) -> dict[str, object]:
        arrays = [{"data": Blob(memoryview(b)) if as_blob else b, "n": len(b)} for b in blobs]
        return {
            **extra,
            "_arrays": arrays,
            "_last": Blob(memoryview(blobs[0])) if as_blob else blobs[0],
        }

    assert pack_with_blobs(body(True), lambda: body(True)) == msgpack.packb(
        body(False), use_bin_type=True
    )


def test_a_generated_encoder_writes_the_plain_map_and_its_decoder_reads_one() -> None:
    msg = m.WorkerCommand(7, 1.5, 0.3, -0.2, [0.1, 0.2], 1.0, source="teleop")
    plain = {
        "seq": 7, "sent_wall": 1.5, "linear": 0.3, "angular": -0.2, "arm": [0.1, 0.2],
        "gripper": 1.0, "source": "teleop", "_schema": "worker_cmd", "_v": 1,
    }  # fmt: skip
    assert msgpack.unpackb(codec.encode(msg)) == plain
    # Written by plain msgpack, in another key order: the same message.
    reordered = dict(reversed(list(plain.items())))
    assert codec.decode_as(m.WorkerCommand, msgpack.packb(reordered)) == msg
    # The generated field encoder gives the same map without the header.
    encode_fields, decode_fields, _, _ = compile_struct(m.WorkerCommand)
    fields = encode_fields(msg, False)
    assert fields == {k: v for k, v in plain.items() if not k.startswith("_")}
    assert decode_fields(fields, "worker_cmd") == msg


def frame() -> m.RgbdFrame:
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.5, 3.5, (48, 64)).astype(np.float32)
    depth[0, 0] = 0.0  # no return
    return m.RgbdFrame(
        "wide", 1.0, 2, np.eye(3), np.eye(4),
        rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), depth,
    )  # fmt: skip


def test_raw_arrays_are_plain_dtype_shape_data_maps() -> None:
    f = frame()
    body = msgpack.unpackb(codec.encode(f))
    assert body["rgb"] == {"dtype": "|u1", "shape": [48, 64, 3], "data": f.rgb.tobytes()}
    assert body["depth"] == {"dtype": "<f4", "shape": [48, 64], "data": f.depth.tobytes()}
    assert body["K"] == {"dtype": "<f8", "shape": [3, 3], "data": np.eye(3).tobytes()}


def test_compressed_colour_is_a_jpeg_and_depth_is_millimetres_for_plain_msgpack() -> None:
    f = frame()
    body = msgpack.unpackb(codec.encode(f, compress=True))
    rgb, depth = body["rgb"], body["depth"]
    assert rgb["codec"] == "jpeg" and rgb["shape"] == [48, 64, 3]
    assert rgb["data"][:2] == b"\xff\xd8"  # a JPEG's start-of-image marker
    assert depth["codec"] == "mm16" and depth["shape"] == [48, 64]
    mm = np.frombuffer(depth["data"], "<u2").reshape(48, 64)
    assert np.array_equal(mm, np.rint(f.depth * 1000.0).astype(np.uint16))
    assert mm[0, 0] == 0
    back = codec.decode_as(m.RgbdFrame, codec.encode(f, compress=True))
    assert np.abs(back.depth - f.depth).max() <= 0.0005 + 1e-6  # half a millimetre
    assert (back.seq, back.stamp) == (f.seq, f.stamp) and np.array_equal(back.K, f.K)
