"""Key expressions of a mission (``sw/<mission>/...``): the only place key strings are built.

Every key of a mission is ``sw/<mission>/<suffix>``; :data:`KEY_TYPES` maps each suffix to the
message type published there, so tools (recorder, manifest checks) can type-check traffic.
Liveliness tokens live under ``sw/<mission>/alive/<service>`` and carry no message; beside it each service
declares ``sw/<mission>/protocol/<version>/<service>``, the protocol version it speaks (:func:`announced`).
"""

from __future__ import annotations

import functools
import re
from types import MappingProxyType
from typing import Mapping

import zenoh

from scoutworker.protocol.errors import KeyExprError, UnknownKeyError
from scoutworker.protocol.messages import (
    PROTOCOL_VERSION,
    MapPatch,
    MapSnapshot,
    Message,
    MissionSpec,
    MissionStatus,
    NodeState,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)

__all__ = ["DEFAULT_MISSION", "EVERY_KEY", "KEY_ROOT", "KEY_TYPES", "MissionKeys", "announced", "any_mission",
           "key_matches", "unique_mission", "message_type_for", "expect_message_type", "split_key", "check_key"]

#: Mission name used when none is given on the command line.
DEFAULT_MISSION = "default"
#: First chunk of every scoutworker key.
KEY_ROOT = "sw"
#: Every key of every mission.
EVERY_KEY = f"{KEY_ROOT}/**"


def any_mission(suffix: str) -> str:
    """The key expression of ``suffix`` (``scout/goal``, ``alive/planner``) in any mission."""
    return f"{KEY_ROOT}/*/{suffix}"


_ALIVE = "alive"
_PROTOCOL = "protocol"
_FORBIDDEN_CHARS = frozenset("/*$#?")

#: Key suffix (after ``sw/<mission>/``) -> message type published on it.
KEY_TYPES: Mapping[str, type[Message]] = MappingProxyType({
    "mission": MissionSpec,
    "scout/scan": ScoutScan,
    "map/patch": MapPatch,
    "map/snapshot": MapSnapshot,
    "scout/goal": ScoutGoal,
    "scout/graph": ScoutGraph,
    "scout/graph/snapshot": ScoutGraph,
    "worker/components": WorkerComponents,
    "worker/route": RouteStatus,
    "mission/status": MissionStatus,
    "node/state": NodeState,
})


def unique_mission(prefix: str) -> str:
    """A mission name no other launch will pick: ``prefix`` (its key-unsafe characters replaced) and 8 random
    hex digits, e.g. ``single_passage-3f9a0c1d``."""
    import secrets
    safe = "".join("_" if ch in _FORBIDDEN_CHARS or ch.isspace() else ch for ch in prefix)[:64] or "mission"
    return f"{safe}-{secrets.token_hex(4)}"


def _check_chunk(what: str, name: str) -> None:
    if not isinstance(name, str):
        raise TypeError(f"{what} must be a str, got {type(name).__name__}")
    if not name:
        raise KeyExprError(name, f"{what} must be non-empty")
    bad = sorted(_FORBIDDEN_CHARS.intersection(name))
    if bad:
        raise KeyExprError(name, f"{what} must not contain {' '.join(bad)}")


class MissionKeys:
    """All key expressions of one mission.

    Examples
    --------
    >>> keys = MissionKeys("demo")
    >>> keys.scan, keys.alive("mapper")
    ('sw/demo/scout/scan', 'sw/demo/alive/mapper')
    """

    __slots__ = ("name", "prefix", "all", "mission", "scan", "map_patch", "map_snapshot",
                 "scout_goal", "scout_graph", "scout_graph_snapshot", "worker_components", "worker_route", "status",
                 "node_state", "alive_all", "protocol_all")

    def __init__(self, mission: str) -> None:
        _check_chunk("mission name", mission)
        p = f"{KEY_ROOT}/{mission}"
        _keyexpr(p)  # let zenoh reject anything else it does not accept
        self.name = mission
        self.prefix = p
        self.all = f"{p}/**"
        self.mission = f"{p}/mission"  # MissionSpec; also a queryable
        self.scan = f"{p}/scout/scan"
        self.map_patch = f"{p}/map/patch"
        self.map_snapshot = f"{p}/map/snapshot"  # queryable
        self.scout_goal = f"{p}/scout/goal"
        self.scout_graph = f"{p}/scout/graph"   # whole graphs and deltas (protocol/graphs.py)
        self.scout_graph_snapshot = f"{p}/scout/graph/snapshot"  # queryable: the whole graph
        self.worker_components = f"{p}/worker/components"
        self.worker_route = f"{p}/worker/route"
        self.status = f"{p}/mission/status"
        self.node_state = f"{p}/node/state"  # NodeState: services active for the mission (lifecycle)
        self.alive_all = f"{p}/{_ALIVE}/*"
        self.protocol_all = f"{p}/{_PROTOCOL}/*/*"

    def alive(self, service: str) -> str:
        """Liveliness token key of ``service`` (``sw/<m>/alive/<service>``)."""
        _check_chunk("service name", service)
        return f"{self.prefix}/{_ALIVE}/{service}"

    def protocol(self, service: str, version: int = PROTOCOL_VERSION) -> str:
        """Liveliness token key by which ``service`` announces the protocol version it speaks
        (``sw/<m>/protocol/<version>/<service>``).

        >>> MissionKeys("demo").protocol("planner", 2)
        'sw/demo/protocol/2/planner'
        """
        _check_chunk("service name", service)
        return f"{self.prefix}/{_PROTOCOL}/{int(version)}/{service}"

    def typed(self) -> dict[str, type[Message]]:
        """Full key -> message type, for every typed key of this mission."""
        return {f"{self.prefix}/{suffix}": cls for suffix, cls in KEY_TYPES.items()}

    def __repr__(self) -> str:
        return f"MissionKeys({self.name!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MissionKeys) and other.name == self.name

    def __hash__(self) -> int:
        return hash(self.name)

    def __setattr__(self, name: str, value: object) -> None:
        if hasattr(self, name):
            raise AttributeError(f"MissionKeys.{name} is read-only")
        object.__setattr__(self, name, value)


def split_key(key: str) -> tuple[str, str]:
    """Split a concrete scoutworker key into ``(mission, suffix)``.

    Raises
    ------
    UnknownKeyError
        If ``key`` is not ``sw/<mission>/<suffix>`` with a suffix of :data:`KEY_TYPES`, ``alive/<service>`` or
        ``protocol/<version>/<service>``.
    """
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != KEY_ROOT or not parts[1]:
        raise UnknownKeyError(key, f"not under {KEY_ROOT}/<mission>/")
    mission, suffix = parts[1], parts[2]
    head, _, service = suffix.partition("/")
    if suffix in KEY_TYPES or (head == _ALIVE and service and "/" not in service):
        return mission, suffix
    if head == _PROTOCOL and _announcement(suffix) is not None:
        return mission, suffix
    raise UnknownKeyError(key, f"unknown suffix {suffix!r}")


def _announcement(suffix: str) -> tuple[str, int] | None:
    """(service, version) of a ``protocol/<version>/<service>`` suffix, else None."""
    parts = suffix.split("/")
    if len(parts) != 3 or parts[0] != _PROTOCOL or not parts[1].isdigit() or not parts[2]:
        return None
    return parts[2], int(parts[1])


def announced(keys: MissionKeys, tokens) -> dict[str, set[int]]:
    """Service -> the protocol versions announced by the liveliness tokens ``tokens`` (keys, as
    :meth:`~scoutworker.protocol.zenoh_bus.ZenohBus.alive` returns them) of the mission of ``keys``; tokens of
    other missions or of another form are left out.

    >>> k = MissionKeys("demo")
    >>> announced(k, [k.protocol("planner", 2), k.protocol("validator", 3), k.alive("planner")])
    {'planner': {2}, 'validator': {3}}
    """
    out: dict[str, set[int]] = {}
    head = keys.prefix + "/"
    for token in tokens:
        if str(token).startswith(head):
            found = _announcement(str(token)[len(head):])
            if found is not None:
                out.setdefault(found[0], set()).add(found[1])
    return out


def message_type_for(key: str) -> type[Message] | None:
    """Message type published on ``key``, or None for liveliness and foreign keys."""
    try:
        _, suffix = split_key(key)
    except UnknownKeyError:
        return None
    return KEY_TYPES.get(suffix)


def expect_message_type(key: str) -> type[Message]:
    """Message type published on ``key``; :class:`UnknownKeyError` if the key carries none."""
    cls = message_type_for(key)
    if cls is None:
        raise UnknownKeyError(key, "no message type is published on this key")
    return cls


@functools.lru_cache(maxsize=4096)
def _keyexpr(expr: str) -> zenoh.KeyExpr:
    if not isinstance(expr, str):
        raise TypeError(f"key expression must be a str, got {type(expr).__name__}")
    try:
        return zenoh.KeyExpr(expr)
    except zenoh.ZError as exc:
        reason = re.sub(r" at \S+:\d+\.?$", "", str(exc))  # drop zenoh's Rust source location
        raise KeyExprError(expr, f"rejected by zenoh: {reason}") from exc


def check_key(key: str, *, concrete: bool = False) -> str:
    """Return ``key`` if Zenoh accepts it (and, with ``concrete``, it has no wildcard).

    Raises
    ------
    KeyExprError
        If ``key`` is malformed, or has a ``*`` chunk although ``concrete`` was asked for.
    """
    _keyexpr(key)
    if concrete and "*" in key:
        raise KeyExprError(key, "a concrete key is required here, not a wildcard expression")
    return key


def key_matches(expr: str, key: str) -> bool:
    """True if key expressions ``expr`` and ``key`` intersect (Zenoh semantics of ``*``, ``**``).

    ``*`` matches exactly one chunk, ``**`` zero or more; e.g. ``sw/m/**`` matches ``sw/m``.

    Raises
    ------
    KeyExprError
        If either is not a valid Zenoh key expression.
    """
    return _keyexpr(expr).intersects(_keyexpr(key))
