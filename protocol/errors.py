"""Exception tree of the wire protocol: one root, subclasses that build messages from fields."""

from __future__ import annotations

__all__ = [
    "ProtocolError",
    "DecodeError",
    "FieldError",
    "KeyExprError",
    "UnknownKeyError",
    "BusClosedError",
]


class ProtocolError(Exception):
    """Root of every error raised by the ``protocol`` package."""


class DecodeError(ProtocolError):
    """A payload could not be decoded into a message.

    Parameters
    ----------
    type_tag
        Versioned type tag of the payload (``"sw.MapPatch/2"``), or None when the tag itself is
        missing or unreadable.
    field
        Name of the offending field, or None when the problem is not tied to one field.
    reason
        What was wrong, e.g. ``"expected ndarray int8 2-D, got float32 1-D"``.

    Examples
    --------
    >>> str(DecodeError("sw.MapPatch/2", "cells", "expected ndarray int8 2-D, got float32 1-D"))
    "sw.MapPatch/2: field 'cells': expected ndarray int8 2-D, got float32 1-D"
    >>> str(DecodeError(None, None, "expected a msgpack map, got list"))
    'payload: expected a msgpack map, got list'
    """

    def __init__(self, type_tag: str | None, field: str | None, reason: str) -> None:
        self.type_tag = type_tag
        self.field = field
        self.reason = reason
        where = type_tag if type_tag is not None else "payload"
        if field is not None:
            where = f"{where}: field {field!r}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self):  # keep pickling (multiprocessing, pytest-xdist) working
        return (type(self), (self.type_tag, self.field, self.reason))


class FieldError(ProtocolError, ValueError):
    """A message was constructed with an invalid field value.

    Raised from the messages' ``__post_init__``; it is a ``ValueError`` so callers that validate
    user input can catch the built-in type. The codec turns it into a :class:`DecodeError`.

    Examples
    --------
    >>> str(FieldError("ScoutScan", "ranges_m", "length 3 does not match angles_rad length 4"))
    'ScoutScan.ranges_m: length 3 does not match angles_rad length 4'
    """

    def __init__(self, message_name: str, field: str, reason: str) -> None:
        self.message_name = message_name
        self.field = field
        self.reason = reason
        super().__init__(f"{message_name}.{field}: {reason}")

    def __reduce__(self):
        return (type(self), (self.message_name, self.field, self.reason))


class KeyExprError(ProtocolError, ValueError):
    """A key expression or mission name is malformed or not allowed where it was used."""

    def __init__(self, expr: str, reason: str) -> None:
        self.expr = expr
        self.reason = reason
        super().__init__(f"key expression {expr!r}: {reason}")

    def __reduce__(self):
        return (type(self), (self.expr, self.reason))


class UnknownKeyError(ProtocolError, KeyError):
    """A key is not one of the keys defined in :mod:`scoutworker.protocol.keys`.

    A ``KeyError`` so mapping-style lookups can be caught as usual, but with a readable message
    (``KeyError`` alone would print the repr of its argument).
    """

    def __init__(self, key: str, reason: str = "not a scoutworker key") -> None:
        self.key = key
        self.reason = reason
        super().__init__(key)

    def __str__(self) -> str:
        return f"{self.key!r}: {self.reason}"

    def __reduce__(self):
        return (type(self), (self.key, self.reason))


class BusClosedError(ProtocolError):
    """An operation was attempted on a bus after :meth:`scoutworker.protocol.bus.Bus.close`."""
