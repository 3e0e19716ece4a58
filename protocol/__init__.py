"""What crosses the wire: key expressions, message types, the msgpack codec and the Bus.

``scoutworker.protocol.zenoh_bus`` (the Zenoh transport) is not imported here; import it explicitly.
"""

from scoutworker.protocol.bus import Bus, BusStats, InProcessBus, Subscription
from scoutworker.protocol.codec import ENCODING, MCAP_ENCODING, decode, encode, type_tag
from scoutworker.protocol.errors import (
    BusClosedError,
    DecodeError,
    FieldError,
    KeyExprError,
    ProtocolError,
    UnknownKeyError,
)
from scoutworker.protocol.keys import (
    DEFAULT_MISSION,
    KEY_TYPES,
    MissionKeys,
    check_key,
    expect_message_type,
    key_matches,
    message_type_for,
    split_key,
)
from scoutworker.protocol.messages import (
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
