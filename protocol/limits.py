"""Bounds on what the wire carries, checked while a payload is decoded, before a message is built from it.

A payload larger than :data:`MAX_PAYLOAD_BYTES` is refused before msgpack reads it. While it reads, msgpack
refuses a string of more than 4 x :data:`MAX_STRING_CHARS` bytes (UTF-8) before allocating it, and decoding
stops once the payload has built more than :data:`MAX_CONTAINER_ITEMS` list and map entries (a payload of
empty lists would otherwise cost some 70 bytes of memory per byte). The message fields then check
:data:`MAX_STRING_CHARS` itself, also when a message is built in process. What a scenario may ask the
services to allocate is bounded by :mod:`scoutworker.sim.limits`, which the services apply to ``MissionSpec.scenario``
exactly as to a scenario file.
"""

from __future__ import annotations

#: One payload [bytes]: a map snapshot of scoutworker.sim.limits.MAX_GRID_CELLS one-byte cells is 25 MB.
MAX_PAYLOAD_BYTES = 64 * 2**20
#: One string field or string inside a dict field [characters]: names, reasons, map paths.
MAX_STRING_CHARS = 4096
#: How deep a dict field (``MissionSpec.scenario``) may nest (the scenario schema needs 3).
MAX_DICT_NESTING = 32
#: List and map entries one payload may build (arrays travel as bytes and count as one; a scenario with a
#: thousand goals is about 5 000).
MAX_CONTAINER_ITEMS = 200_000
