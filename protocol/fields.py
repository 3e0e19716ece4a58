"""Field schemas of wire messages and the checks that normalise field values (:mod:`scoutworker.protocol.messages`)."""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from scoutworker.protocol import limits
from scoutworker.protocol.errors import FieldError

if TYPE_CHECKING:
    from scoutworker.protocol.messages import Message

__all__ = ["FieldSpec", "NORMALISERS", "fail", "message_fields", "messages_equal"]


class FieldSpec(NamedTuple):
    """Wire schema of one message field.

    ``kind`` is one of ``"int" "float" "str" "bool" "dict" "tuple" "array"``; ``length`` is the
    tuple length (``"tuple"`` only); ``dtype``/``ndim``/``columns`` describe arrays.
    """

    name: str
    kind: str
    length: int | None = None
    dtype: str | None = None
    ndim: int | None = None
    columns: int | None = None


_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_SCALAR_KINDS = {int: "int", float: "float", str: "str", bool: "bool"}


def _message_fields(cls: type) -> tuple[FieldSpec, ...]:
    """Return the wire schema of message class ``cls``, in declaration order."""
    hints = typing.get_type_hints(cls)
    schema: Any = cls                                   # a Message subclass: its ARRAYS and ARRAY_COLUMNS
    specs = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        origin = typing.get_origin(hint)
        if hint in _SCALAR_KINDS:
            specs.append(FieldSpec(f.name, _SCALAR_KINDS[hint]))
        elif hint is dict or origin is dict:
            specs.append(FieldSpec(f.name, "dict"))
        elif origin is tuple:
            specs.append(FieldSpec(f.name, "tuple", length=len(typing.get_args(hint))))
        elif hint is np.ndarray:
            dtype, ndim = schema.ARRAYS[f.name]
            specs.append(FieldSpec(f.name, "array", dtype=dtype, ndim=ndim,
                                   columns=schema.ARRAY_COLUMNS.get(f.name)))
        else:  # a programming error in this module, caught by the tests
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported field type {hint!r}")
    return tuple(specs)


#: The wire schema of a message class, computed once per class (:func:`_message_fields`).
message_fields: typing.Callable[[type], tuple[FieldSpec, ...]] = functools.cache(_message_fields)


def fail(msg: Message, field: str, reason: str) -> typing.NoReturn:
    raise FieldError(type(msg).__name__, field, reason)


def _kind_name(value: Any) -> str:
    return "None" if value is None else type(value).__name__


_BOOLS = (bool, np.bool_)
# kind -> (accepted Python/numpy types, converter); bools are never accepted as numbers.
_SCALARS = {"int": ((int, np.integer), int),
            "float": ((int, float, np.integer, np.floating), float),
            "str": ((str,), str), "bool": (_BOOLS, bool)}


def _as_scalar(msg: Message, spec: FieldSpec, value: Any) -> Any:
    accepted, convert = _SCALARS[spec.kind]
    if not isinstance(value, accepted) or (spec.kind != "bool" and isinstance(value, _BOOLS)):
        fail(msg, spec.name, f"expected {spec.kind}, got {_kind_name(value)}")
    value = convert(value)
    if spec.kind == "int" and not _INT64_MIN <= value <= _INT64_MAX:
        fail(msg, spec.name, f"{value} does not fit in int64")
    if spec.kind == "str" and len(value) > limits.MAX_STRING_CHARS:
        fail(msg, spec.name, f"{len(value):,} characters, more than {limits.MAX_STRING_CHARS} "
                             "(scoutworker.protocol.limits)")
    return value


def _as_tuple(msg: Message, spec: FieldSpec, value: Any) -> tuple[float, ...]:
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim == 1 else value
    if not isinstance(value, (tuple, list)):
        fail(msg, spec.name, f"expected {spec.length} floats, got {_kind_name(value)}")
    if len(value) != spec.length:
        fail(msg, spec.name, f"expected {spec.length} floats, got length {len(value)}")
    out = tuple(_as_scalar(msg, spec._replace(kind="float"), v) for v in value)
    if not all(math.isfinite(v) for v in out):
        fail(msg, spec.name, f"must be finite, got {out}")
    return out


def _plain(msg: Message, field: str, value: Any, path: str, depth: int = 0) -> Any:
    """Deep-copy ``value`` as plain msgpack-able data (tuples become lists), within scoutworker.protocol.limits."""
    if isinstance(value, int) and not isinstance(value, bool) and not (
            _INT64_MIN <= value <= _INT64_MAX):
        fail(msg, field, f"int at {path or 'top level'} does not fit in int64")
    if isinstance(value, str) and len(value) > limits.MAX_STRING_CHARS:
        fail(msg, field, f"str at {path or 'top level'} has {len(value):,} characters, more than "
                         f"{limits.MAX_STRING_CHARS} (scoutworker.protocol.limits)")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if depth >= limits.MAX_DICT_NESTING:
        fail(msg, field, f"nested deeper than {limits.MAX_DICT_NESTING} at {path[:60]}... "
                         "(scoutworker.protocol.limits)")
    if isinstance(value, (list, tuple)):
        return [_plain(msg, field, v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                fail(msg, field, f"key {_short(k)} at {path or 'top level'} is not a str")
            out[k] = _plain(msg, field, v, f"{path}.{k}" if path else k, depth + 1)
        return out
    fail(msg, field, f"value at {path or 'top level'} has unsupported type {_kind_name(value)} "
                      "(plain str/int/float/bool/None/list/dict only)")


def _short(value: Any, most: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= most else f"{text[:most]}... ({len(text)} characters)"


def _as_dict(msg: Message, spec: FieldSpec, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        fail(msg, spec.name, f"expected dict, got {_kind_name(value)}")
    return _plain(msg, spec.name, value, "")


def _as_array(msg: Message, spec: FieldSpec, value: Any) -> np.ndarray:
    target = np.dtype(spec.dtype)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        fail(msg, spec.name, f"not array-like: {exc}")
    if arr.size == 0 and arr.ndim != spec.ndim:
        arr = arr.reshape((0,) * int(spec.ndim or 0) if spec.columns is None else (0, spec.columns))
    if arr.dtype != target:
        src = arr.dtype
        if arr.size == 0:
            arr = arr.astype(target)
        elif target.kind == "f" and src.kind in "biuf":
            arr = arr.astype(target)
        elif target.kind in "iu" and src.kind in "biu":
            cast = arr.astype(target)
            if not np.array_equal(cast, arr):
                fail(msg, spec.name, f"values do not fit in {spec.dtype}")
            arr = cast
        else:
            fail(msg, spec.name, f"expected ndarray {spec.dtype} {spec.ndim}-D, "
                                  f"got {src.name} {arr.ndim}-D")
    if arr.ndim != spec.ndim:
        fail(msg, spec.name, f"expected ndarray {spec.dtype} {spec.ndim}-D, "
                              f"got {arr.dtype.name} {arr.ndim}-D")
    if spec.columns is not None and arr.shape[1] != spec.columns:
        fail(msg, spec.name, f"expected shape (n, {spec.columns}), got {arr.shape}")
    view = arr.view()
    view.flags.writeable = False
    return view


#: field kind -> the function that checks and casts a value of that kind
NORMALISERS = {"int": _as_scalar, "float": _as_scalar, "str": _as_scalar, "bool": _as_scalar,
                "tuple": _as_tuple, "dict": _as_dict, "array": _as_array}


def _floats_equal(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def messages_equal(a: Message, b: Message) -> bool:
    """Return True when ``a`` and ``b`` are the same message type with equal fields.

    Arrays compare by dtype, shape and value, with NaN equal to NaN; so do floats.
    """
    if type(a) is not type(b):
        return False
    for spec in message_fields(type(a)):
        x, y = getattr(a, spec.name), getattr(b, spec.name)
        if spec.kind == "array":
            if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(
                    x, y, equal_nan=x.dtype.kind == "f"):
                return False
        elif spec.kind == "float":
            if not _floats_equal(x, y):
                return False
        elif x != y:
            return False
    return True
