"""Speed layer: a straight-line encoder and decoder generated for each message type.

They give what a loop over the fields would give, and raise the same DecodeError
texts; plain msgpack reads what they write.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, get_args, get_origin, get_type_hints

import msgpack

from team.codec.arrays import compile_array
from team.codec.contract import MAX_PAYLOAD_BYTES, ArraySpec, DecodeError
from team.codec.packing import PACKERS
from team.codec.reader import VIEW_DECODE_MIN_BYTES, unpack_views

Decoder = Callable[[Any, str], Any]
_Encoder = Callable[[Any], Any]


def holds_arrays(tp: Any) -> bool:
    """Whether any field, at any depth, is an ndarray (then encode takes the blob path)."""
    if get_origin(tp) is typing.Annotated:
        return any(isinstance(e, ArraySpec) for e in get_args(tp)[1:]) or holds_arrays(
            get_args(tp)[0]
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        hints = get_type_hints(tp, include_extras=True)
        return any(holds_arrays(hints[f.name]) for f in dataclasses.fields(tp))
    return any(holds_arrays(a) for a in get_args(tp) if a is not Ellipsis)


def compile_struct(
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
        "take_packer": PACKERS.pop,
        "give_packer": PACKERS.append,
        "unpackb": msgpack.unpackb,
        "unpack_views": unpack_views,
        "MAX_PAYLOAD_BYTES": MAX_PAYLOAD_BYTES,
        "SCHEMA": top[0] if top is not None else None,
        "VERSION": top[1] if top is not None else None,
        "VIEW_DECODE_MIN_BYTES": VIEW_DECODE_MIN_BYTES if holds_arrays(cls) else math.inf,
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
            # unpack, the schema and version checks and decode_fields in one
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


def _compile(tp: Any, name: str) -> tuple[Callable[..., Any], Decoder]:  # noqa: C901
    origin = get_origin(tp)
    args = get_args(tp)

    if origin is typing.Annotated:
        base, *extras = args
        for extra in extras:
            if isinstance(extra, ArraySpec):
                enc, dec = compile_array(extra)
                return _compress_aware(enc), dec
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
        enc_fields, dec_fields, _, _ = compile_struct(tp)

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
# decoder would return; only then is the decoder skipped (see compile_struct).
_FAST_CHECKS: dict[Callable[..., Any], str] = {
    _decode_float: "v.__class__ is not float or v - v != 0.0",  # v - v is nan for nan/inf
    _decode_int: "v.__class__ is not int",
    _decode_bool: "v.__class__ is not bool",
    _decode_str: "v.__class__ is not str or len(v) > 65536",
    _decode_bytes: "v.__class__ is not bytes",
}


def _compile_enum(tp: type[enum.Enum]) -> tuple[_Encoder, Decoder]:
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


def _compile_literal(args: tuple[Any, ...]) -> tuple[_Encoder, Decoder]:
    allowed = frozenset(args)

    def dec(value: Any, where: str) -> Any:
        if isinstance(value, bool) or value not in allowed:
            raise DecodeError(f"{where}: {value!r} is not one of {sorted(map(repr, allowed))}")
        return value

    return _identity, dec


def _compile_sequence(origin: Any, args: tuple[Any, ...], name: str) -> tuple[Any, Decoder]:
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


def _compile_float_tuple(n: int) -> tuple[Any, Decoder]:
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
