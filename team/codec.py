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
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar, get_args, get_origin, get_type_hints

import msgpack
import numpy as np

__all__ = [
    "ArraySpec",
    "DecodeError",
    "Message",
    "decode",
    "decode_as",
    "encode",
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

    `codec` is how it travels when compression is asked for: "raw", "jpeg"
    (uint8 HxWx3 colour) or "mm16" (float32 metres as uint16 millimetres).
    """

    dtype: str
    shape: tuple[int | None, ...]
    max_elements: int = 16 * 1024 * 1024
    allow_nonfinite: bool = False


@dataclass(frozen=True, slots=True)
class _Finite:
    """Marker: a float field that may hold NaN/inf (default: it may not)."""


MaybeNonFinite = _Finite()

M = TypeVar("M")
_Decoder = Callable[[Any, str], Any]
_Encoder = Callable[[Any], Any]


@dataclass(slots=True)
class _Registered:
    cls: type
    encode_fields: Callable[[Any, bool], dict[str, Any]]
    decode_fields: Callable[[Mapping[Any, Any], str], Any]
    has_blobs: bool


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
        enc, dec = _compile_struct(cls)
        registry[schema] = _Registered(cls, enc, dec, _holds_arrays(cls))
        return cls

    return wrap


def encode(msg: Any, *, compress: bool = False) -> bytes:
    """Encode a registered message to msgpack bytes (compress: JPEG rgb, mm16 depth)."""
    schema = getattr(type(msg), "SCHEMA", None)
    if schema is None or schema not in registry:
        raise TypeError(f"{type(msg).__name__} is not a registered message type")
    body = registry[schema].encode_fields(msg, compress)
    body["_schema"] = schema
    body["_v"] = type(msg).VERSION
    if not registry[schema].has_blobs:
        return msgpack.packb(body, use_bin_type=True)
    chunks: list[Any] = []
    _pack_into(body, chunks)
    return b"".join(chunks)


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
        n = value.view.nbytes
        header = (
            b"\xc4" + n.to_bytes(1, "big")
            if n < 256
            else b"\xc5" + n.to_bytes(2, "big")
            if n < 65536
            else b"\xc6" + n.to_bytes(4, "big")
        )
        chunks.append(header)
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
    body = _unpack(payload)
    schema = body.get("_schema")
    if not isinstance(schema, str):
        raise DecodeError("missing or non-string _schema")
    reg = registry.get(schema)
    if reg is None:
        raise DecodeError(f"unknown schema {schema!r}")
    return _decode_body(reg, body)


def decode_as(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Decode a payload that must be of type `cls`; raises DecodeError otherwise."""
    body = _unpack(payload)
    schema = getattr(cls, "SCHEMA", None)
    if body.get("_schema") != schema or schema is None:
        raise DecodeError(f"expected schema {schema!r}, got {body.get('_schema')!r}")
    result: M = _decode_body(registry[schema], body)
    return result


def _unpack(payload: bytes | bytearray | memoryview) -> dict[Any, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(body, dict):
        raise DecodeError(f"top level is {type(body).__name__}, expected a map")
    return body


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
    cls: type,
) -> tuple[Callable[[Any, bool], dict[str, Any]], Callable[[Mapping[Any, Any], str], Any]]:
    hints = get_type_hints(cls, include_extras=True)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    compiled = [(f.name, *_compile(hints[f.name], f.name)) for f in fields]
    defaults = {
        f.name
        for f in fields
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    }

    def encode_fields(obj: Any, compress: bool) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, enc, _dec in compiled:
            value = getattr(obj, name)
            out[name] = enc(value, compress) if _takes_compress(enc) else enc(value)
        return out

    def decode_fields(body: Mapping[Any, Any], where: str) -> Any:
        if not isinstance(body, Mapping):
            raise DecodeError(f"{where}: expected a map, got {type(body).__name__}")
        kwargs: dict[str, Any] = {}
        for name, _enc, dec in compiled:
            if name not in body:
                if name in defaults:
                    continue
                raise DecodeError(f"{where}.{name}: missing")
            kwargs[name] = dec(body[name], f"{where}.{name}")
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:  # __post_init__ checks
            raise DecodeError(f"{where}: {exc}") from None

    return encode_fields, decode_fields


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
            if isinstance(extra, _Finite):
                return _identity, _decode_float_any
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
        enc_fields, dec_fields = _compile_struct(tp)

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


def _decode_float_any(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DecodeError(f"{where}: expected a number, got {type(value).__name__}")
    return float(value)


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
    if not isinstance(value, bytes):
        raise DecodeError(f"{where}: expected bytes, got {type(value).__name__}")
    return value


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
        view = memoryview(arr.data).cast("B")
        return {"dtype": dtype.str, "shape": list(arr.shape), "data": _Blob(view)}

    def dec(value: Any, where: str) -> np.ndarray:
        if not isinstance(value, dict):
            raise DecodeError(f"{where}: expected an array map, got {type(value).__name__}")
        shape = value.get("shape")
        data = value.get("data")
        if not isinstance(shape, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
        ):
            raise DecodeError(f"{where}.shape: expected a list of non-negative integers")
        if not isinstance(data, bytes):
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


def _from_buffer(data: bytes, dtype: np.dtype[Any], shape: list[int], where: str) -> np.ndarray:
    expected = math.prod(shape) * dtype.itemsize
    if len(data) != expected:
        raise DecodeError(f"{where}.data: {len(data)} bytes, shape needs {expected}")
    # A read-only view on the payload: no copy on the hot path.
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _jpeg_encode(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf)


def _jpeg_decode(data: bytes, shape: list[int], where: str) -> np.ndarray:
    import cv2

    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or list(bgr.shape) != shape:
        raise DecodeError(f"{where}: JPEG does not decode to shape {tuple(shape)}")
    return np.ascontiguousarray(bgr[:, :, ::-1])
