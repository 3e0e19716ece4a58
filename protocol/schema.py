"""JSON Schemas of the wire messages, generated from their definitions (:func:`message_fields`).

A recording declares each channel's schema with MCAP's ``jsonschema`` schema encoding beside the ``msgpack``
message encoding, so generic tools (``mcap doctor``, ``mcap info``, Foxglove's raw message view) know every
field's name and type. The schema describes the payload as :mod:`scoutworker.protocol.codec` writes it: a map
with ``_type`` and one entry per field, tuples as lists, arrays as ``{dtype, shape, data}`` maps whose ``data``
is the little-endian C-order buffer (a msgpack ``bin``; JSON has no bytes type, so the schema names it and
leaves its type open), or ``{dtype, shape, zstd}`` with that buffer as one Zstandard frame. Floats may be NaN,
which msgpack carries and JSON cannot write.

The schema of a legacy tag (``sw.ScoutScan/1``) is the current one without ``run``, which version 1 lacked.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

from scoutworker.protocol import limits
from scoutworker.protocol.messages import LEGACY_TYPES, MESSAGE_TYPES, FieldSpec, message_fields

__all__ = ["SCHEMA_ENCODING", "json_schema", "schema_data", "known_tag"]

#: MCAP ``Schema.encoding`` of the schemas below (the registry's well-known ``jsonschema``).
SCHEMA_ENCODING = "jsonschema"

_DIALECT = "https://json-schema.org/draft/2020-12/schema"
_INT64 = {"type": "integer", "minimum": -2**63, "maximum": 2**63 - 1}


def _field(spec: FieldSpec) -> dict[str, Any]:
    if spec.kind == "int":
        return dict(_INT64)
    if spec.kind == "float":
        return {"type": "number"}
    if spec.kind == "bool":
        return {"type": "boolean"}
    if spec.kind == "str":
        return {"type": "string", "maxLength": limits.MAX_STRING_CHARS}
    if spec.kind == "dict":
        return {"type": "object", "description": "plain data: maps with string keys, lists, numbers, strings, "
                                                 "booleans and nil"}
    if spec.kind == "tuple":
        return {"type": "array", "items": {"type": "number"}, "minItems": spec.length, "maxItems": spec.length}
    if spec.kind == "array":
        shape: dict[str, Any] = {"type": "array", "items": {"type": "integer", "minimum": 0},
                                 "minItems": spec.ndim, "maxItems": spec.ndim}
        if spec.columns is not None:
            shape["prefixItems"] = [{"type": "integer", "minimum": 0}, {"const": spec.columns}]
        return {"type": "object",
                "description": f"a {spec.ndim}-D {spec.dtype} array",
                "properties": {"dtype": {"const": spec.dtype}, "shape": shape,
                               "data": {"description": "the little-endian C-order buffer (msgpack bin) of "
                                                       "prod(shape) elements"},
                               "zstd": {"description": "that buffer as one Zstandard frame stating its size "
                                                       "(msgpack bin)"}},
                "required": ["dtype", "shape"], "oneOf": [{"required": ["data"]}, {"required": ["zstd"]}],
                "additionalProperties": False}
    raise ValueError(f"no JSON Schema for field kind {spec.kind!r}")


def _plain(value: Any) -> Any:
    """A default as JSON has it (a tuple is a list)."""
    return list(value) if isinstance(value, tuple) else value


def known_tag(tag: str) -> bool:
    """True when ``tag`` names a message type this build reads (current or legacy)."""
    return tag in MESSAGE_TYPES or tag in LEGACY_TYPES


@cache
def json_schema(tag: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the payload of message type ``tag``.

    Raises
    ------
    KeyError
        If ``tag`` is no message type of this build.
    """
    cls = MESSAGE_TYPES.get(tag) or LEGACY_TYPES.get(tag)
    if cls is None:
        raise KeyError(f"unknown message type {tag!r}")
    specs = [s for s in message_fields(cls) if tag in MESSAGE_TYPES or s.name != "run"]
    properties: dict[str, Any] = {"_type": {"const": tag}}
    properties.update((s.name, _field(s) | ({"default": _plain(cls.EXTENSIONS[s.name])} if s.name in cls.EXTENSIONS
                                           else {})) for s in specs)
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    return {"$schema": _DIALECT, "$id": f"urn:scoutworker:{tag}", "title": tag,
            "description": " ".join(doc.split()), "type": "object", "properties": properties,
            "required": ["_type", *(s.name for s in specs if s.name not in cls.EXTENSIONS)],
            "additionalProperties": False}


@cache
def schema_data(tag: str) -> bytes:
    """:func:`json_schema` as the bytes of an MCAP Schema record (compact, sorted keys: the same every time)."""
    return json.dumps(json_schema(tag), sort_keys=True, separators=(",", ":")).encode()
