"""What crosses the wire: key expressions, message types, the msgpack codec and the Bus.

``protocol.zenoh_bus`` (the Zenoh transport) is not imported here; import it explicitly.
"""

from protocol.bus import Bus, BusStats, InProcessBus, Subscription
from protocol.codec import ENCODING, MCAP_ENCODING, decode, encode, type_tag
from protocol.errors import BusClosedError, DecodeError, FieldError, KeyExprError, ProtocolError, UnknownKeyError
from protocol.keys import (
    DEFAULT_MISSION,
    KEY_TYPES,
    MissionKeys,
    check_key,
    expect_message_type,
    key_matches,
    message_type_for,
    split_key,
)
from protocol.messages import (
    MESSAGE_TYPES,
    MapPatch,
    MapSnapshot,
    Message,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
    messages_equal,
)

__all__ = [
    "Bus", "BusStats", "InProcessBus", "Subscription",
    "ENCODING", "MCAP_ENCODING", "decode", "encode", "type_tag",
    "BusClosedError", "DecodeError", "FieldError", "KeyExprError", "ProtocolError",
    "UnknownKeyError",
    "DEFAULT_MISSION", "KEY_TYPES", "MissionKeys", "check_key", "expect_message_type",
    "key_matches", "message_type_for", "split_key",
    "MESSAGE_TYPES", "MapPatch", "MapSnapshot", "Message", "MissionSpec", "MissionStatus",
    "RouteStatus", "ScoutGoal", "ScoutGraph", "ScoutScan", "WorkerComponents", "messages_equal",
]
