"""Strict msgpack codec for protocol messages; numpy arrays travel as (dtype, shape, bytes).

Wire format of one message: a msgpack map with ``"_type"`` (the versioned tag, e.g.
``"sw.ScoutScan/2"``) and one entry per dataclass field. Tuples travel as lists; arrays as maps
``{"dtype": "float32", "shape": [360], "data": <bytes>}`` holding the little-endian, C-order
buffer, or, where Zstandard makes that buffer at least a fifth smaller (:data:`COMPRESS_MIN_BYTES` and more),
``{"dtype", "shape", "zstd": <one Zstandard frame of it, its size in the frame header>}``: a patch of the
ternary map, the worker components' ids, the graph's edges. The decoder checks the frame's stated size against the
shape (and the payload's arrays together against :data:`~scoutworker.protocol.limits.MAX_PAYLOAD_BYTES`) before
it allocates anything. A build before compressed arrays refuses such a payload as a map with unexpected keys.
Decoding accepts exactly that and nothing else: any deviation raises
:class:`~scoutworker.protocol.errors.DecodeError` naming the tag, the field and the reason. Payloads of version 1
(``"sw.ScoutScan/1"``: the same fields but ``run``) still decode, with ``run=""``, so older recordings and
journals can be read; encoding always writes the current version.
"""

from __future__ import annotations

import math
import threading
from typing import Any, TypeVar

import msgpack
import numpy as np
import zstandard

from scoutworker.protocol import limits
from scoutworker.protocol.errors import DecodeError, FieldError
from scoutworker.protocol.messages import LEGACY_TYPES, MESSAGE_TYPES, FieldSpec, Message, message_fields

__all__ = ["COMPRESS_MIN_BYTES", "ENCODING", "MCAP_ENCODING", "encode", "decode", "decode_tagged", "type_tag"]

#: Zenoh encoding string of every payload.
ENCODING = "application/msgpack"
#: MCAP channel ``message_encoding`` (foxglove's well-known ``MessageEncoding.MessagePack``).
MCAP_ENCODING = "msgpack"

#: Arrays of this many bytes or more are sent compressed when Zstandard saves a fifth of them.
COMPRESS_MIN_BYTES = 256
_ZSTD_LEVEL = 3

_ARRAY_KEYS = frozenset(("dtype", "shape", "data"))
_ZSTD_KEYS = frozenset(("dtype", "shape", "zstd"))
_zstd = threading.local()            # a (de)compressor serves one operation at a time: one of each per thread


def _compressor() -> zstandard.ZstdCompressor:
    if not hasattr(_zstd, "c"):
        _zstd.c = zstandard.ZstdCompressor(level=_ZSTD_LEVEL, write_content_size=True)
    return _zstd.c


def _decompressor() -> zstandard.ZstdDecompressor:
    if not hasattr(_zstd, "d"):
        _zstd.d = zstandard.ZstdDecompressor()
    return _zstd.d
M = TypeVar("M", bound=Message)

# Unversioned name -> the tag this build reads, to tell "unsupported version" from "unknown".
_KNOWN_NAMES = {tag.rpartition("/")[0]: tag for tag in MESSAGE_TYPES}


def type_tag(msg_or_cls: Message | type[Message]) -> str:
    """Return the versioned type tag (``"sw.ScoutScan/2"``) of a message or message class."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    if not issubclass(cls, Message) or not cls.TYPE:
        raise TypeError(f"{cls.__name__} is not a protocol message type")
    return cls.TYPE


def _kind_name(value: Any) -> str:
    return "None" if value is None else type(value).__name__


def _encode_array(arr: np.ndarray) -> dict[str, Any]:
    little = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
    data = little.tobytes(order="C")
    if len(data) >= COMPRESS_MIN_BYTES:
        packed = _compressor().compress(data)
        if len(packed) <= 0.8 * len(data):
            return {"dtype": arr.dtype.name, "shape": list(arr.shape), "zstd": packed}
    return {"dtype": arr.dtype.name, "shape": list(arr.shape), "data": data}


def encode(msg: Message) -> bytes:
    """Serialise ``msg`` to msgpack bytes.

    Raises
    ------
    TypeError
        If ``msg`` is not a protocol message.
    """
    tag = type_tag(msg)
    payload: dict[str, Any] = {"_type": tag}
    extensions = type(msg).EXTENSIONS
    for spec in message_fields(type(msg)):
        value = getattr(msg, spec.name)
        if spec.name in extensions and value == extensions[spec.name]:
            continue                                     # absent means this value (messages.py, EXTENSIONS)
        if spec.kind == "array":
            value = _encode_array(value)
        elif spec.kind == "tuple":
            value = list(value)
        payload[spec.name] = value
    return msgpack.packb(payload, use_bin_type=True)


def _decode_array(tag: str, spec: FieldSpec, value: Any, budget: list[int]) -> np.ndarray:
    """The array of field ``spec``; ``budget[0]``: the bytes the payload's arrays may still take (decreased)."""
    want = f"expected ndarray {spec.dtype} {spec.ndim}-D"
    if not isinstance(value, dict):
        raise DecodeError(tag, spec.name, f"{want}, got {_kind_name(value)}")
    packed = value.keys() == _ZSTD_KEYS
    if value.keys() != _ARRAY_KEYS and not packed:
        keys = sorted(str(k) for k in value)
        raise DecodeError(tag, spec.name, f"{want}, got a map with keys {keys}")
    dtype, shape, data = value["dtype"], value["shape"], value["zstd" if packed else "data"]
    if not (isinstance(dtype, str) and isinstance(shape, list) and isinstance(data, bytes)
            and all(type(d) is int and d >= 0 for d in shape)):
        raise DecodeError(tag, spec.name, "malformed array: dtype must be str, "
                                          "shape a list of ints >= 0, data bytes")
    if dtype != spec.dtype or len(shape) != spec.ndim:
        raise DecodeError(tag, spec.name, f"{want}, got {dtype} {len(shape)}-D")
    wire = np.dtype(spec.dtype).newbyteorder("<")
    need = math.prod(shape) * wire.itemsize
    if packed:
        if need > budget[0]:
            raise DecodeError(tag, spec.name, f"shape {shape} of {dtype} would decompress to {need:,} bytes, more "
                                              f"than the payload's arrays may take (scoutworker.protocol.limits)")
        try:
            stated = zstandard.frame_content_size(data)
        except zstandard.ZstdError as exc:
            raise DecodeError(tag, spec.name, f"not a Zstandard frame ({exc})") from None
        if stated != need:
            raise DecodeError(tag, spec.name, f"compressed data states {stated} bytes, but shape {shape} of "
                                              f"{dtype} needs {need}")
        try:
            data = _decompressor().decompress(data, max_output_size=need)
        except zstandard.ZstdError as exc:
            raise DecodeError(tag, spec.name, f"compressed data does not decompress ({exc})") from None
    if len(data) != need:
        raise DecodeError(tag, spec.name, f"data is {len(data)} bytes, but shape {shape} of "
                                          f"{dtype} needs {need}")
    budget[0] -= need
    if wire.kind == "b" and data and np.frombuffer(data, np.uint8).max() > 1:
        raise DecodeError(tag, spec.name, "bool data bytes must be 0 or 1")
    # Read-only view on the payload buffer; no copy on little-endian hosts.
    return np.frombuffer(data, dtype=wire).reshape(shape).astype(spec.dtype, copy=False)


def _resolve(obj: Any) -> tuple[type[Message], bool]:
    """The message class of a decoded map and whether its tag is of version 1 (:data:`LEGACY_TYPES`)."""
    if not isinstance(obj, dict):
        raise DecodeError(None, None, f"expected a msgpack map, got {_kind_name(obj)}")
    if "_type" not in obj:
        raise DecodeError(None, "_type", "missing")
    tag = obj["_type"]
    if not isinstance(tag, str):
        raise DecodeError(None, "_type", f"expected str, got {_kind_name(tag)}")
    cls = MESSAGE_TYPES.get(tag)
    if cls is not None:
        return cls, False
    if tag in LEGACY_TYPES:
        return LEGACY_TYPES[tag], True
    known = _KNOWN_NAMES.get(tag.rpartition("/")[0])
    if known is not None:
        raise DecodeError(tag, None, f"unsupported version (this build reads {known} and version 1)")
    raise DecodeError(tag, None, "unknown message type")


class _TooManyItems(Exception):
    """Raised from inside msgpack's hooks to stop an amplifying payload."""


def decode(data: bytes, expected: type[M] | None = None) -> M | Message:
    """Deserialise msgpack bytes into a message, strictly (:func:`decode_tagged` without the tag).

    Parameters
    ----------
    data
        One payload as produced by :func:`encode`.
    expected
        If given, the payload must be of exactly this message class.

    Raises
    ------
    DecodeError
        If ``data`` is not msgpack, not a map, has a missing, unknown or unsupported ``_type``,
        is not of type ``expected``, misses a field or has an extra one, holds a value of the
        wrong type, an array of the wrong dtype/ndim or whose data length disagrees with its
        shape, or fails the message's own validation; or if it exceeds a bound of :mod:`scoutworker.protocol.limits`.
    """
    return decode_tagged(data, expected)[0]


def decode_tagged(data: bytes, expected: type[M] | None = None) -> tuple[M | Message, str]:
    """:func:`decode`, and the payload's own type tag (``"sw.ScoutScan/1"`` for a version 1 payload, whose message
    is of today's class)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"decode expects bytes, got {type(data).__name__}")
    if len(data) > limits.MAX_PAYLOAD_BYTES:
        raise DecodeError(None, None, f"payload of {len(data):,} bytes is larger than {limits.MAX_PAYLOAD_BYTES:,} "
                                      "(scoutworker.protocol.limits)")
    budget = [limits.MAX_CONTAINER_ITEMS]

    def count(container):                                # called on every list and map msgpack builds
        budget[0] -= len(container) + 1
        if budget[0] < 0:
            raise _TooManyItems
        return container
    try:
        obj = msgpack.unpackb(data, raw=False, max_str_len=limits.MAX_STRING_CHARS * 4,   # UTF-8: 4 bytes a char
                              max_array_len=limits.MAX_CONTAINER_ITEMS, max_map_len=limits.MAX_CONTAINER_ITEMS,
                              list_hook=count, object_hook=count)
    except _TooManyItems:
        raise DecodeError(None, None, f"more than {limits.MAX_CONTAINER_ITEMS:,} list and map entries "
                                      "(scoutworker.protocol.limits)") from None
    except Exception as exc:  # msgpack raises ValueError subclasses, UnicodeDecodeError, ...
        detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise DecodeError(None, None, f"not valid msgpack ({detail})") from exc
    cls, legacy = _resolve(obj)
    tag = obj["_type"]
    if expected is not None and cls is not expected:
        raise DecodeError(tag, None, f"expected {type_tag(expected)}")
    specs = message_fields(cls)
    if legacy:
        specs = tuple(spec for spec in specs if spec.name != "run")      # version 1 had no run
    names = {spec.name for spec in specs}
    for spec in specs:
        if spec.name not in obj and spec.name not in cls.EXTENSIONS:
            raise DecodeError(tag, spec.name, "missing")
    for key in obj:
        if key != "_type" and key not in names:
            raise DecodeError(tag, str(key), "unexpected field")
    arrays = [limits.MAX_PAYLOAD_BYTES]          # what the arrays may take once decompressed, together
    kwargs = {spec.name: _decode_array(tag, spec, obj[spec.name], arrays) if spec.kind == "array"
              else obj[spec.name] for spec in specs if spec.name in obj}
    try:
        return cls(**kwargs), tag
    except FieldError as exc:  # the field normalisers also check scalar types
        raise DecodeError(tag, exc.field, exc.reason) from exc
    except (TypeError, ValueError) as exc:
        raise DecodeError(tag, None, str(exc)) from exc
