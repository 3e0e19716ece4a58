"""Tests of scoutworker.protocol.keys: mission key layout, key -> type lookup and Zenoh key matching."""

from __future__ import annotations

import re

import pytest

from scoutworker.protocol.errors import KeyExprError, UnknownKeyError
from scoutworker.protocol.keys import (
    DEFAULT_MISSION,
    KEY_TYPES,
    MissionKeys,
    announced,
    check_key,
    expect_message_type,
    key_matches,
    message_type_for,
    split_key,
)
from scoutworker.protocol.messages import (
    MESSAGE_TYPES,
    PROTOCOL_VERSION,
    MapPatch,
    MapSnapshot,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)


def test_mission_key_layout():
    keys = MissionKeys("m1")
    assert keys.name == "m1"
    assert (keys.prefix, keys.all, keys.mission, keys.status) == (
        "sw/m1", "sw/m1/**", "sw/m1/mission", "sw/m1/mission/status")
    assert (keys.scan, keys.scout_goal, keys.scout_graph) == (
        "sw/m1/scout/scan", "sw/m1/scout/goal", "sw/m1/scout/graph")
    assert (keys.map_patch, keys.map_snapshot) == ("sw/m1/map/patch", "sw/m1/map/snapshot")
    assert (keys.worker_components, keys.worker_route) == (
        "sw/m1/worker/components", "sw/m1/worker/route")
    assert keys.alive("mapper") == "sw/m1/alive/mapper"
    assert keys.alive_all == "sw/m1/alive/*"
    assert DEFAULT_MISSION == "default"
    assert MissionKeys(DEFAULT_MISSION).scan == "sw/default/scout/scan"


def test_mission_keys_are_values():
    assert MissionKeys("a") == MissionKeys("a") and MissionKeys("a") != MissionKeys("b")
    assert len({MissionKeys("a"), MissionKeys("a")}) == 1
    assert repr(MissionKeys("a")) == "MissionKeys('a')"
    with pytest.raises(AttributeError, match="^MissionKeys.scan is read-only$"):
        MissionKeys("a").scan = "x"


@pytest.mark.parametrize("mission, reason", [
    ("", "mission name must be non-empty"),
    ("a/b", "mission name must not contain /"),
    ("run*", "mission name must not contain *"),
    ("$x#?", "mission name must not contain # $ ?"),
])
def test_invalid_mission_names(mission, reason):
    message = f"key expression {mission!r}: {reason}"
    with pytest.raises(KeyExprError, match=f"^{re.escape(message)}$"):
        MissionKeys(mission)


def test_invalid_service_and_type_errors():
    with pytest.raises(KeyExprError, match="service name must not contain /"):
        MissionKeys("m").alive("a/b")
    with pytest.raises(TypeError, match="^mission name must be a str, got int$"):
        MissionKeys(3)
    assert issubclass(KeyExprError, ValueError)


def test_every_message_type_has_a_key_and_only_the_scout_graph_two():
    typed = MissionKeys("m").typed()
    assert set(typed.values()) == set(MESSAGE_TYPES.values())
    # the scout graph's deltas on one key, the whole graph a snapshot query answers on the other
    assert sorted(k for k, cls in typed.items() if list(typed.values()).count(cls) > 1) == [
        "sw/m/scout/graph", "sw/m/scout/graph/snapshot"]
    assert typed == {f"sw/m/{suffix}": cls for suffix, cls in KEY_TYPES.items()}


def test_message_type_for_each_key():
    keys = MissionKeys("m")
    assert [message_type_for(k) for k in (
        keys.mission, keys.scan, keys.map_patch, keys.map_snapshot, keys.scout_goal,
        keys.scout_graph, keys.scout_graph_snapshot, keys.worker_components, keys.worker_route, keys.status)] == [
        MissionSpec, ScoutScan, MapPatch, MapSnapshot, ScoutGoal, ScoutGraph, ScoutGraph, WorkerComponents,
        RouteStatus, MissionStatus]
    assert message_type_for(keys.alive("mapper")) is None
    assert message_type_for("other/m/scout/scan") is None
    assert message_type_for("sw/m/scout/scan/extra") is None
    assert expect_message_type(keys.scan) is ScoutScan


def test_unknown_keys():
    with pytest.raises(UnknownKeyError) as info:
        expect_message_type("sw/m/alive/mapper")
    assert str(info.value) == "'sw/m/alive/mapper': no message type is published on this key"
    assert isinstance(info.value, KeyError)
    with pytest.raises(UnknownKeyError, match=r"^'sw/m/foo': unknown suffix 'foo'$"):
        split_key("sw/m/foo")
    with pytest.raises(UnknownKeyError, match=r"^'rt/m/scout/scan': not under sw/<mission>/$"):
        split_key("rt/m/scout/scan")
    with pytest.raises(UnknownKeyError, match="unknown suffix 'alive/a/b'"):
        split_key("sw/m/alive/a/b")


def test_split_key():
    assert split_key("sw/m1/scout/scan") == ("m1", "scout/scan")
    assert split_key("sw/m1/alive/planner") == ("m1", "alive/planner")


@pytest.mark.parametrize("expr, key, expected", [
    ("sw/m/scout/scan", "sw/m/scout/scan", True),
    ("sw/m/scout/scan", "sw/m/scout/goal", False),
    ("sw/m/**", "sw/m/scout/scan", True),
    ("sw/m/**", "sw/m", True),
    ("sw/m/**", "sw/other/scout/scan", False),
    ("sw/m/*", "sw/m/scout/scan", False),
    ("sw/m/*", "sw/m/mission", True),
    ("sw/m/scout/*", "sw/m/scout/graph", True),
    ("sw/*/scout/scan", "sw/m2/scout/scan", True),
    ("sw/m/alive/*", "sw/m/alive/mapper", True),
    ("sw/m/alive/*", "sw/m/mission/status", False),
    ("sw/*/scan", "sw/m/*", True),
    ("sw/**/status", "sw/m/mission/status", True),
])
def test_key_matches(expr, key, expected):
    assert key_matches(expr, key) is expected
    assert key_matches(key, expr) is expected  # intersection is symmetric


def test_invalid_key_expressions():
    with pytest.raises(KeyExprError, match=r"^key expression 'sw//m': rejected by zenoh: ") as info:
        key_matches("sw//m", "sw/m")
    assert ".rs:" not in str(info.value)  # zenoh's Rust source location is stripped
    with pytest.raises(KeyExprError, match="rejected by zenoh"):
        key_matches("sw/m", "sw/m/")
    assert check_key("sw/m/**") == "sw/m/**"
    with pytest.raises(KeyExprError, match="^key expression 'sw/m/\\*': a concrete key is "
                                           "required here, not a wildcard expression$"):
        check_key("sw/m/*", concrete=True)


def test_unique_mission_names_are_valid_keys_and_differ():
    from scoutworker.protocol.keys import MissionKeys, unique_mission
    names = {unique_mission("single_passage") for _ in range(50)}
    assert len(names) == 50 and all(n.startswith("single_passage-") and len(n) == len("single_passage-") + 8
                                    for n in names)
    odd = unique_mission("a/b*c d")                          # key-unsafe characters are replaced
    assert odd.startswith("a_b_c_d-")
    MissionKeys(odd)                                         # a valid mission name


def test_each_service_announces_its_protocol_version_under_a_key_of_its_own():
    keys = MissionKeys("m1")
    assert keys.protocol("planner") == f"sw/m1/protocol/{PROTOCOL_VERSION}/planner"
    assert keys.protocol_all == "sw/m1/protocol/*/*"
    assert split_key(keys.protocol("planner", 7)) == ("m1", "protocol/7/planner")
    assert message_type_for(keys.protocol("planner")) is None
    with pytest.raises(UnknownKeyError):
        split_key("sw/m1/protocol/two/planner")
    tokens = [keys.protocol("planner", 2), keys.protocol("planner", 3), keys.protocol("mapper", 2),
              keys.alive("planner"), MissionKeys("other").protocol("validator", 9), "sw/m1/protocol/x/bridge"]
    assert announced(keys, tokens) == {"planner": {2, 3}, "mapper": {2}}


def test_every_type_tag_ends_in_the_protocol_version():
    assert {tag.rpartition("/")[2] for tag in MESSAGE_TYPES} == {str(PROTOCOL_VERSION)}
