"""Hypothesis strategies that build any registered message from its annotations."""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from typing import Any, get_args, get_origin, get_type_hints

import numpy as np
from hypothesis import strategies as st

from team.codec import ArraySpec

finite_floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
small_text = st.text(max_size=12)


def for_type(tp: Any) -> st.SearchStrategy[Any]:  # noqa: C901
    origin, args = get_origin(tp), get_args(tp)
    if origin is typing.Annotated:
        base, *extras = args
        for extra in extras:
            if isinstance(extra, ArraySpec):
                return arrays(extra)
        return for_type(base)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*(for_type(a) if a is not type(None) else st.none() for a in args))
    if tp is float:
        return finite_floats
    if tp is int:
        return st.integers(-(2**62), 2**62)
    if tp is bool:
        return st.booleans()
    if tp is str:
        return small_text
    if tp is bytes:
        return st.binary(max_size=32)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return st.sampled_from(list(tp))
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin is list:
        return st.lists(for_type(args[0]), max_size=3)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return st.lists(for_type(args[0]), max_size=3).map(tuple)
        return st.tuples(*(for_type(a) for a in args))
    if origin is dict:
        return st.dictionaries(small_text, for_type(args[1]), max_size=3)
    if dataclasses.is_dataclass(tp):
        return message(tp)  # type: ignore[arg-type]
    raise TypeError(f"no strategy for {tp!r}")


def arrays(spec: ArraySpec) -> st.SearchStrategy[np.ndarray]:
    dims = [st.just(n) if n is not None else st.integers(1, 5) for n in spec.shape]
    dtype = np.dtype(spec.dtype)

    def fill(shape: tuple[int, ...]) -> st.SearchStrategy[np.ndarray]:
        size = int(np.prod(shape))
        if dtype.kind == "f":
            elems = st.floats(-1e6, 1e6, width=dtype.itemsize * 8)
        else:
            info = np.iinfo(dtype)
            elems = st.integers(int(info.min), int(info.max))
        return st.lists(elems, min_size=size, max_size=size).map(
            lambda v: np.array(v, dtype=dtype).reshape(shape)
        )

    return st.tuples(*dims).flatmap(fill)


def message(cls: type) -> st.SearchStrategy[Any]:
    hints = get_type_hints(cls, include_extras=True)
    fields = {f.name: for_type(hints[f.name]) for f in dataclasses.fields(cls) if f.init}
    if cls.__name__ == "RgbdFrame":
        # rgb and depth must share a size: draw the size once.
        def frame(hw: tuple[int, int]) -> st.SearchStrategy[Any]:
            h, w = hw
            rgb = arrays(ArraySpec("uint8", (h, w, 3)))
            depth = arrays(ArraySpec("float32", (h, w)))
            return st.builds(cls, **{**fields, "rgb": rgb, "depth": depth})

        return st.tuples(st.integers(1, 4), st.integers(1, 4)).flatmap(frame)
    return st.builds(cls, **fields)
