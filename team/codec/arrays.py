"""Speed layer: ndarray fields, raw (read as views), JPEG colour or millimetre depth.

A raw array travels as `{"dtype", "shape", "data"}`; with compression asked for,
uint8 HxWx3 colour as `{"codec": "jpeg", ...}` and float32 metres as
`{"codec": "mm16", ...}` (uint16 millimetres, 0 for no return). Plain msgpack
reads every one of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from team.codec.contract import ArraySpec, DecodeError
from team.codec.packing import Blob
from team.codec.reader import VIEW_MIN_BIN_BYTES

# JPEG quality of compressed colour frames: high enough that perception sees no
# difference (test_frame_compression_round_trip_within_tolerance), far smaller than raw.
_JPEG_QUALITY = 90


def compile_array(
    spec: ArraySpec,
) -> tuple[Callable[[Any, bool], Any], Callable[[Any, str], np.ndarray]]:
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
        return {"dtype": dtype_str, "shape": list(arr.shape), "data": Blob(view)}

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

    return enc, dec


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
