"""A message type's fields as a JSON Schema, for the MCAP schema record.

The payloads stay the team's msgpack maps (DESIGN §2); the schema record tells
a reader of the file what each field is without this project's code: names,
types, nesting, enum values, the array maps, and the schema's name and version
as constants of `_schema` and `_v`. Built from the dataclass declaration alone,
so it cannot drift from `team.messages`.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import types
import typing
from typing import Any, get_args, get_origin, get_type_hints

import numpy as np

from team.codec import ArraySpec


def json_schema(cls: type) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one registered message type."""
    schema_name: str = cls.SCHEMA  # type: ignore[attr-defined]
    version: int = cls.VERSION  # type: ignore[attr-defined]
    body = _struct(cls)
    body["properties"] = {
        "_schema": {"const": schema_name},
        "_v": {"const": version},
        **body["properties"],
    }
    body["required"] = ["_schema", "_v", *body["required"]]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": schema_name,
        "description": f"{cls.__module__}.{cls.__qualname__}, version {version}, msgpack",
        **body,
    }


def json_schema_bytes(cls: type) -> bytes:
    return json.dumps(json_schema(cls), sort_keys=False).encode()


def _struct(cls: type) -> dict[str, Any]:
    hints = get_type_hints(cls, include_extras=True)
    properties: dict[str, Any] = {}
    required: list[str] = []
    for f in dataclasses.fields(cls):
        properties[f.name] = _field(hints[f.name])
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            required.append(f.name)
    return {"type": "object", "properties": properties, "required": required}


def _array(spec: ArraySpec) -> dict[str, Any]:
    return {
        "type": "object",
        "description": (
            f"ndarray {spec.dtype} of shape {list(spec.shape)} (null: any length); "
            "raw little-endian bytes, or codec jpeg / mm16 (uint16 millimetres)"
        ),
        "properties": {
            "dtype": {"const": np.dtype(spec.dtype).newbyteorder("<").str},
            "codec": {"enum": ["raw", "jpeg", "mm16"]},
            "shape": {"type": "array", "items": {"type": "integer", "minimum": 0}},
            "data": {"type": "string", "contentEncoding": "binary"},
        },
        "required": ["shape", "data"],
    }


def _field(tp: Any) -> dict[str, Any]:  # noqa: C901 - one branch per kind of annotation
    origin, args = get_origin(tp), get_args(tp)
    if origin is typing.Annotated:
        for extra in args[1:]:
            if isinstance(extra, ArraySpec):
                return _array(extra)
        return _field(args[0])
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_field(a) for a in args]}
    if tp is type(None):
        return {"type": "null"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        return {"type": "number"}
    if tp is str:
        return {"type": "string"}
    if tp is bytes:
        return {"type": "string", "contentEncoding": "binary"}
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return {"enum": [m.value for m in tp]}
    if origin is typing.Literal:
        return {"enum": list(args)}
    if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
        items = [_field(a) for a in args]
        n = len(items)
        return {"type": "array", "prefixItems": items, "minItems": n, "maxItems": n}
    if origin in (list, tuple):
        return {"type": "array", "items": _field(args[0])}
    if origin is dict:
        return {"type": "object", "additionalProperties": _field(args[1])}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _struct(tp)
    return {}  # a type this file cannot describe: any value
