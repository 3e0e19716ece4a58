"""Tests of scoutworker.protocol.codec: wire format, round trips of every message type, strict decoding."""

from __future__ import annotations

import dataclasses
import re

import msgpack
import numpy as np
import pytest
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from scoutworker.protocol import limits
from scoutworker.protocol.codec import COMPRESS_MIN_BYTES, ENCODING, MCAP_ENCODING, decode, encode, type_tag
from scoutworker.protocol.errors import DecodeError
from scoutworker.protocol.messages import (
    MESSAGE_TYPES,
    MapPatch,
    MapSnapshot,
    MissionSpec,
    MissionStatus,
    NodeState,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)

# ---------------------------------------------------------------- hypothesis strategies

common = {"mission": st.text(min_size=1, max_size=8), "stamp_ns": st.integers(0, 2**63 - 1)}
real = st.floats(-1e6, 1e6)
non_neg = st.floats(0, 1e6)
pose = st.tuples(real, real, st.floats(-np.pi, np.pi))
sizes = st.integers(0, 6)
ids = st.lists(st.integers(0, 2**40), unique=True, max_size=6)


def floats_2d(columns: int, min_rows: int = 0):
    return st.integers(min_rows, 6).flatmap(lambda n: hnp.arrays(np.float64, (n, columns),
                                                                 elements=real))


def int_array(values, shape):
    return hnp.arrays(np.int64, shape, elements=values)


@st.composite
def scout_scans(draw):
    n = draw(sizes)
    ranges = st.one_of(st.floats(0, 100, width=32), st.just(np.inf))
    return ScoutScan(**{k: draw(v) for k, v in common.items()}, seq=draw(st.integers(0, 10**6)),
                     pose=draw(pose),
                     angles_rad=draw(hnp.arrays(np.float32, n, elements=st.floats(
                         -4, 4, width=32))),
                     ranges_m=draw(hnp.arrays(np.float32, n, elements=ranges)),
                     range_max_m=draw(st.floats(0.1, 100)), scout_distance_m=draw(non_neg),
                     motion_ok=draw(st.booleans()), error=draw(st.text(max_size=10)))


def ternary(shape):
    return hnp.arrays(np.int8, shape, elements=st.sampled_from([-1, 0, 100]))


@st.composite
def map_patches(draw):
    rows, cols = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    h, w = draw(st.integers(0, rows)), draw(st.integers(0, cols))
    return MapPatch(**{k: draw(v) for k, v in common.items()}, seq=draw(st.integers(0, 99)),
                    version=draw(st.integers(0, 99)), row0=draw(st.integers(0, rows - h)),
                    col0=draw(st.integers(0, cols - w)), cells=draw(ternary((h, w))), rows=rows,
                    cols=cols, resolution_m=draw(st.floats(0.01, 1.0)),
                    origin_xy_m=draw(st.tuples(real, real)))


map_snapshots = st.builds(MapSnapshot, **common, version=st.integers(0, 99),
                          cells=st.tuples(sizes, sizes).flatmap(ternary),
                          resolution_m=st.floats(0.01, 1.0), origin_xy_m=st.tuples(real, real))
scout_goals = st.builds(ScoutGoal, **common, seq=st.integers(0, 99),
                        node_id=st.integers(-2**63, 2**63 - 1), path=floats_2d(3))
mission_statuses = st.builds(
    MissionStatus, **common, seq=st.integers(0, 99), phase=st.integers(0, 2),
    state=st.sampled_from(MissionStatus.STATES), reason=st.text(max_size=10),
    error_code=st.integers(-2**63, 2**63 - 1), error_msg=st.text(max_size=10),
    coverage=st.floats(0, 1), scout_distance_m=non_neg, phase1_distance_m=non_neg,
    iterations=st.integers(0, 10**6), decision_ms=non_neg, scout_path=floats_2d(2))
plain = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**63 - 1) | real | st.text(max_size=5),
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(st.text(max_size=5), children, max_size=3), max_leaves=10)
mission_specs = st.builds(MissionSpec, **common, seed=st.integers(0, 2**32),
                          method=st.text(min_size=1, max_size=8), scout_start_index=sizes,
                          scenario=st.dictionaries(st.text(max_size=5), plain, max_size=4))


def pairs_of(values: list[int]):
    if not values:
        return st.just(np.zeros((0, 2), np.int64))
    return st.integers(0, 6).flatmap(lambda e: int_array(st.sampled_from(values), (e, 2)))


@st.composite
def scout_graphs(draw):
    node_ids = draw(ids)
    n = len(node_ids)
    return ScoutGraph(**{k: draw(v) for k, v in common.items()}, seq=draw(sizes),
                      map_version=draw(sizes), phase=draw(st.sampled_from([1, 2])),
                      node_ids=node_ids, poses=draw(hnp.arrays(np.float64, (n, 3), elements=real)),
                      visited=draw(hnp.arrays(np.bool_, n)),
                      gains=draw(hnp.arrays(np.float64, n)),  # NaN and inf included
                      edges=draw(pairs_of(node_ids)),
                      request=draw(st.sampled_from(ScoutGraph.REQUESTS)), scout_pose=draw(pose))


@st.composite
def worker_components(draw):
    node_ids = draw(ids)
    goals = draw(st.integers(0, 4))
    return WorkerComponents(
        **{k: draw(v) for k, v in common.items()}, seq=draw(sizes), map_version=draw(sizes),
        node_ids=node_ids, labels=draw(int_array(st.integers(0, 9), len(node_ids))),
        goal_labels=draw(int_array(st.integers(-1, 9), goals)),
        edges=draw(pairs_of(node_ids + [-1 - i for i in range(goals)])),
        bridges=draw(sizes), all_connected=draw(st.booleans()))


@st.composite
def route_statuses(draw):
    status = draw(st.sampled_from(RouteStatus.STATUSES))
    route = draw(floats_2d(2, min_rows=1 if status == "validated" else 0))
    n = len(route)
    indices = int_array(st.integers(0, n - 1), draw(sizes)) if n else st.just([])
    unresolved = st.just([]) if status == "validated" else int_array(st.integers(0, 5), (
        draw(sizes), 2))
    return RouteStatus(**{k: draw(v) for k, v in common.items()}, seq=draw(sizes), status=status,
                       route=route, route_length_m=draw(st.floats(0, np.inf)),
                       goal_indices_on_route=draw(indices), unresolved=draw(unresolved),
                       final=draw(st.booleans()))


node_states = st.builds(NodeState, **common, service=st.sampled_from(["bridge", "mapper", "planner"]),
                        state=st.sampled_from(NodeState.STATES))


STRATEGIES = {MissionSpec: mission_specs, ScoutScan: scout_scans(), MapPatch: map_patches(),
              MapSnapshot: map_snapshots, ScoutGoal: scout_goals, ScoutGraph: scout_graphs(),
              WorkerComponents: worker_components(), RouteStatus: route_statuses(),
              MissionStatus: mission_statuses, NodeState: node_states}


def test_a_strategy_for_every_message_type():
    assert set(STRATEGIES) == set(MESSAGE_TYPES.values())


@pytest.mark.parametrize("cls", list(STRATEGIES), ids=lambda c: c.__name__)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_round_trip(cls, data):
    msg = data.draw(STRATEGIES[cls])
    back = decode(encode(msg), expected=cls)
    assert type(back) is cls
    assert back == msg
    assert encode(back) == encode(msg)


def test_round_trip_of_samples(samples):
    for cls, msg in samples.items():
        back = decode(encode(msg))
        assert back == msg, cls
        for spec in cls.ARRAYS:
            assert not getattr(back, spec).flags.writeable


# ---------------------------------------------------------------- wire format


def wire(msg) -> dict:
    return msgpack.unpackb(encode(msg), raw=False)


def test_constants_and_type_tag(samples):
    assert ENCODING == "application/msgpack" and MCAP_ENCODING == "msgpack"
    assert type_tag(samples[ScoutScan]) == "sw.ScoutScan/2"
    assert type_tag(MapPatch) == "sw.MapPatch/2"
    with pytest.raises(TypeError, match="^dict is not a protocol message type$"):
        type_tag({})
    with pytest.raises(TypeError, match="^int is not a protocol message type$"):
        encode(3)


def test_wire_layout_of_a_scan(samples):
    obj = wire(samples[ScoutScan])
    assert list(obj) == ["_type", "mission", "stamp_ns", "run", "seq", "pose", "angles_rad", "ranges_m",
                         "range_max_m", "scout_distance_m", "motion_ok", "error"]
    assert obj["_type"] == "sw.ScoutScan/2"
    assert obj["pose"] == [1.5, -2.0, 0.25]
    assert obj["ranges_m"] == {"dtype": "float32", "shape": [3],
                               "data": np.array([1.25, np.inf, 4.5], "<f4").tobytes()}


def test_arrays_travel_little_endian_c_order():
    cells = np.asfortranarray(np.array([[0, 100, -1], [-1, 0, 0]], np.int8))
    path = np.array([[1.0, 2.0, 3.0]], dtype=">f8")
    snap = MapSnapshot(mission="m", stamp_ns=0, version=1, cells=cells[:, ::-1],
                       resolution_m=0.5, origin_xy_m=(0.0, 0.0))
    goal = ScoutGoal(mission="m", stamp_ns=0, seq=0, node_id=2, path=path)
    assert wire(snap)["cells"] == {"dtype": "int8", "shape": [2, 3],
                                   "data": bytes([0xFF, 100, 0, 0, 0, 0xFF])}
    assert wire(goal)["path"]["data"] == np.array([1.0, 2.0, 3.0], "<f8").tobytes()
    assert decode(encode(goal)) == goal


# ---------------------------------------------------------------- strict decoding


def tampered(msg, **changes) -> bytes:
    obj = wire(msg)
    for key, value in changes.items():
        if value is KeyError:
            del obj[key]
        else:
            obj[key] = value
    return msgpack.packb(obj, use_bin_type=True)


def array_wire(dtype: str, shape: list[int], data: bytes) -> dict:
    return {"dtype": dtype, "shape": shape, "data": data}


def expect(message: str):
    return pytest.raises(DecodeError, match=f"^{re.escape(message)}$")


@pytest.mark.parametrize("data, tag, message", [
    (b"\xc1", None, "payload: not valid msgpack (FormatError)"),
    (b"\x01\x02", None, "payload: not valid msgpack (ExtraData: unpack(b) received extra data.)"),
    (b"", None, "payload: not valid msgpack (ValueError: Unpack failed: incomplete input)"),
    (msgpack.packb([1, 2]), None, "payload: expected a msgpack map, got list"),
    (msgpack.packb({"seq": 1}), None, "payload: field '_type': missing"),
    (msgpack.packb({"_type": 1}), None, "payload: field '_type': expected str, got int"),
    (msgpack.packb({"_type": "sw.Nope/2"}), "sw.Nope/2", "sw.Nope/2: unknown message type"),
    (msgpack.packb({"_type": "ScoutScan"}), "ScoutScan", "ScoutScan: unknown message type"),
    (msgpack.packb({"_type": "sw.ScoutScan/3"}), "sw.ScoutScan/3",
     "sw.ScoutScan/3: unsupported version (this build reads sw.ScoutScan/2 and version 1)"),
])
def test_undecodable_envelopes(data, tag, message):
    with expect(message) as info:
        decode(data)
    assert info.value.type_tag == tag


def test_decode_error_fields(samples):
    with expect("sw.MapPatch/2: field 'seq': missing") as info:
        decode(tampered(samples[MapPatch], seq=KeyError))
    assert (info.value.type_tag, info.value.field, info.value.reason) == (
        "sw.MapPatch/2", "seq", "missing")


@pytest.mark.parametrize("cls, changes, message", [
    (MapPatch, {"extra": 1}, "sw.MapPatch/2: field 'extra': unexpected field"),
    (MapPatch, {"rows": "5"}, "sw.MapPatch/2: field 'rows': expected int, got str"),
    (MapPatch, {"rows": 5.0}, "sw.MapPatch/2: field 'rows': expected int, got float"),
    (MapPatch, {"resolution_m": None},
     "sw.MapPatch/2: field 'resolution_m': expected float, got None"),
    (MapPatch, {"origin_xy_m": [1.0]},
     "sw.MapPatch/2: field 'origin_xy_m': expected 2 floats, got length 1"),
    (MapPatch, {"cells": array_wire("float32", [4], bytes(16))},
     "sw.MapPatch/2: field 'cells': expected ndarray int8 2-D, got float32 1-D"),
    (MapPatch, {"cells": array_wire("int8", [6], bytes(6))},
     "sw.MapPatch/2: field 'cells': expected ndarray int8 2-D, got int8 1-D"),
    (MapPatch, {"cells": [[0, 0]]},
     "sw.MapPatch/2: field 'cells': expected ndarray int8 2-D, got list"),
    (MapPatch, {"cells": {"dtype": "int8", "shape": [1, 1]}},
     "sw.MapPatch/2: field 'cells': expected ndarray int8 2-D, got a map with keys "
     "['dtype', 'shape']"),
    (MapPatch, {"cells": array_wire("int8", [1, -1], b"")},
     "sw.MapPatch/2: field 'cells': malformed array: dtype must be str, shape a list of "
     "ints >= 0, data bytes"),
    (MapPatch, {"cells": array_wire("int8", [2, 3], bytes(5))},
     "sw.MapPatch/2: field 'cells': data is 5 bytes, but shape [2, 3] of int8 needs 6"),
    (MapPatch, {"cells": array_wire("int8", [2, 3], bytes([0, 1, 0, 0, 0, 0]))},
     "sw.MapPatch/2: field 'cells': values must be in (-1, 0, 100) (unknown/free/occupied)"),
    (MapPatch, {"row0": 4}, "sw.MapPatch/2: field 'cells': window at (4, 2) of shape (2, 3) "
                            "exceeds grid shape (5, 6)"),
    (ScoutScan, {"ranges_m": array_wire("float32", [2], bytes(8))},
     "sw.ScoutScan/2: field 'ranges_m': length 2 does not match angles_rad length 3"),
    (ScoutScan, {"ranges_m": array_wire("float64", [3], bytes(24))},
     "sw.ScoutScan/2: field 'ranges_m': expected ndarray float32 1-D, got float64 1-D"),
    (ScoutScan, {"motion_ok": 1}, "sw.ScoutScan/2: field 'motion_ok': expected bool, got int"),
    (ScoutScan, {"pose": {"x": 1}}, "sw.ScoutScan/2: field 'pose': expected 3 floats, got dict"),
    (ScoutGraph, {"visited": array_wire("bool", [3], bytes([1, 0, 2]))},
     "sw.ScoutGraph/2: field 'visited': bool data bytes must be 0 or 1"),
    (MissionSpec, {"scenario": "corridor.yaml"},
     "sw.MissionSpec/2: field 'scenario': expected dict, got str"),
    (MissionSpec, {"scenario": {"name": b"raw"}},
     "sw.MissionSpec/2: field 'scenario': value at name has unsupported type bytes (plain "
     "str/int/float/bool/None/list/dict only)"),
])
def test_strict_field_decoding(samples, cls, changes, message):
    with expect(message):
        decode(tampered(samples[cls], **changes))


def test_float_fields_accept_wire_ints(samples):
    back = decode(tampered(samples[MapPatch], resolution_m=1, origin_xy_m=[0, 1]))
    assert type(back.resolution_m) is float and back.resolution_m == 1.0
    assert back.origin_xy_m == (0.0, 1.0)


def test_expected_type_is_enforced(samples):
    data = encode(samples[ScoutGoal])
    assert decode(data, expected=ScoutGoal) == samples[ScoutGoal]
    with expect("sw.ScoutGoal/2: expected sw.ScoutScan/2"):
        decode(data, expected=ScoutScan)


def test_decode_rejects_non_bytes():
    with pytest.raises(TypeError, match="^decode expects bytes, got str$"):
        decode("{}")


# -- scoutworker.protocol.limits: refused while decoding, before anything is built from the payload
# -------------------------

def _mission_spec_with(scenario_bytes: bytes) -> bytes:
    """A MissionSpec payload whose ``scenario`` field is the raw msgpack ``scenario_bytes``."""
    head = msgpack.packb({"_type": "sw.MissionSpec/2", "mission": "m", "stamp_ns": 1, "run": "", "seed": 0,
                          "method": "ours", "scout_start_index": 0})
    assert head[0] == 0x87                                    # a fixmap of 7 entries: make it 8
    return bytes([0x88]) + head[1:] + msgpack.packb("scenario") + scenario_bytes


@pytest.mark.parametrize("depth", [33, 900, 1020, 5000])
def test_a_dict_field_nested_too_deep_is_a_decode_error(depth):
    """Depth 1020 once escaped as RecursionError from the field copy; 5000 is refused by msgpack itself."""
    with pytest.raises(DecodeError) as err:
        decode(_mission_spec_with(b"\x81\xa1a" * depth + b"\x80"))
    assert "nested deeper than 32" in str(err.value) or "StackError" in str(err.value)


def test_a_dict_field_nested_within_the_limit_decodes():
    msg = decode(_mission_spec_with(b"\x81\xa1a" * 31 + b"\x80"))
    assert isinstance(msg, MissionSpec)


def test_long_strings_are_refused_before_and_after_msgpack():
    huge = msgpack.packb({"_type": "sw.NodeState/2", "mission": "m", "stamp_ns": 1, "run": "",
                          "service": "x" * 50_000_000,
                          "state": "active"})
    with pytest.raises(DecodeError, match="exceeds max_str_len"):
        decode(huge)
    long = msgpack.packb({"_type": "sw.NodeState/2", "mission": "m", "stamp_ns": 1, "run": "", "service": "x" * 5000,
                          "state": "active"})
    with pytest.raises(DecodeError, match="'service': 5,000 characters, more than 4096"):
        decode(long)
    with pytest.raises(DecodeError, match="str at name has 5,000 characters"):
        decode(_mission_spec_with(msgpack.packb({"name": "x" * 5000})))


def test_a_payload_larger_than_the_limit_is_refused_unread():
    with pytest.raises(DecodeError, match="larger than 67,108,864"):
        decode(b"\xc1" * (64 * 2**20 + 1))


# -- fuzzing: whatever arrives, decode returns a message or raises DecodeError, nothing else ----------------------

#: Any msgpack-able value: what a hostile client can put in a field.
_JUNK = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**63), max_value=2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20) | st.binary(max_size=40),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8) | st.integers(-2**31, 2**31),
                                                                inner, max_size=4),
    max_leaves=12)


def _decodes_or_refuses(payload: bytes) -> None:
    try:
        msg = decode(payload)
    except DecodeError:
        return
    assert type(msg) in MESSAGE_TYPES.values()


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=256))
def test_fuzz_random_bytes(payload):
    _decodes_or_refuses(payload)


@pytest.mark.parametrize("cls", list(STRATEGIES), ids=lambda c: c.__name__)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_fuzz_one_field_replaced_by_anything(cls, data):
    """A valid message with one field (or the type tag, or an array's dtype/shape/data) replaced by any msgpack
    value, or a field dropped or added."""
    obj = msgpack.unpackb(encode(data.draw(STRATEGIES[cls])), raw=False)
    key = data.draw(st.sampled_from(sorted(obj)))
    action = data.draw(st.sampled_from(["replace", "drop", "add", "array part"]))
    if action == "replace":
        obj[key] = data.draw(_JUNK)
    elif action == "drop":
        del obj[key]
    elif action == "add":
        obj[data.draw(st.text(max_size=8))] = data.draw(_JUNK)
    elif isinstance(obj[key], dict) and {"dtype", "shape", "data"} <= set(obj[key]):
        obj[key][data.draw(st.sampled_from(["dtype", "shape", "data"]))] = data.draw(_JUNK)
    _decodes_or_refuses(msgpack.packb(obj, use_bin_type=True))


@pytest.mark.parametrize("cls", list(STRATEGIES), ids=lambda c: c.__name__)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_fuzz_bytes_flipped_or_cut(cls, data):
    payload = bytearray(encode(data.draw(STRATEGIES[cls])))
    for _ in range(data.draw(st.integers(1, 4))):
        payload[data.draw(st.integers(0, len(payload) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(1, len(payload)))
    _decodes_or_refuses(bytes(payload[:cut]))


def test_version_1_payloads_decode_without_a_run(samples):
    """Recordings and journals written before the run id (version 1) still read: the same fields but ``run``,
    which decodes as ``""``; a version 1 payload that has one is malformed, and encoding writes version 2."""
    for cls, msg in samples.items():
        obj = wire(msg)
        assert obj["_type"] == cls.TYPE and cls.TYPE.endswith("/2")
        legacy = {k: v for k, v in obj.items() if k != "run"}
        legacy["_type"] = cls.TYPE[:-2] + "/1"
        old = decode(msgpack.packb(legacy, use_bin_type=True), expected=cls)
        assert old.run == "" and old == dataclasses.replace(msg, run="")
        with expect(f"{legacy['_type']}: field 'run': unexpected field"):
            decode(msgpack.packb(dict(legacy, run="r1"), use_bin_type=True))


def test_decode_tagged_gives_the_payloads_own_tag(samples):
    from scoutworker.protocol.codec import decode_tagged
    msg = samples[ScoutScan]
    assert decode_tagged(encode(msg)) == (msg, "sw.ScoutScan/2")
    legacy = {k: v for k, v in wire(msg).items() if k != "run"} | {"_type": "sw.ScoutScan/1"}
    old, tag = decode_tagged(msgpack.packb(legacy, use_bin_type=True))
    assert tag == "sw.ScoutScan/1" and type(old) is ScoutScan and old.run == ""


# ---------------------------------------------------------------- compressed arrays


def _patch(cells: np.ndarray) -> MapPatch:
    return MapPatch(mission="m", stamp_ns=0, seq=0, version=1, row0=0, col0=0, cells=cells, rows=cells.shape[0],
                    cols=cells.shape[1], resolution_m=0.2, origin_xy_m=(0.0, 0.0))


def test_an_array_that_compresses_travels_as_zstd_and_decodes_the_same():
    cells = np.zeros((60, 80), np.int8)
    cells[10:50, 10:70] = 100
    cells[30, :] = -1
    patch = _patch(cells)
    obj = wire(patch)
    assert set(obj["cells"]) == {"dtype", "shape", "zstd"}
    assert len(encode(patch)) < cells.nbytes / 10
    assert decode(encode(patch)) == patch


def test_an_array_that_does_not_compress_or_is_small_travels_raw():
    goal = ScoutGoal(mission="m", stamp_ns=0, seq=0, node_id=1, path=np.random.default_rng(0).uniform(0, 9, (40, 3)))
    assert wire(goal)["path"].keys() == {"dtype", "shape", "data"}             # random floats: no fifth saved
    assert decode(encode(goal)) == goal
    small = _patch(np.zeros((4, 4), np.int8))
    assert small.cells.nbytes < COMPRESS_MIN_BYTES and wire(small)["cells"].keys() == {"dtype", "shape", "data"}


def _with_zstd(shape: list[int], data: bytes) -> bytes:
    obj = wire(_patch(np.zeros((2, 2), np.int8)))
    obj["rows"], obj["cols"] = 2**20, 2**20
    obj["cells"] = {"dtype": "int8", "shape": shape, "zstd": data}
    return msgpack.packb(obj, use_bin_type=True)


def test_a_compressed_array_is_checked_before_it_is_decompressed():
    zc = zstandard.ZstdCompressor()
    with expect("sw.MapPatch/2: field 'cells': compressed data states 16 bytes, but shape [3, 3] of int8 needs 9"):
        decode(_with_zstd([3, 3], zc.compress(bytes(16))))
    with pytest.raises(DecodeError, match="field 'cells': not a Zstandard frame"):
        decode(_with_zstd([3, 3], b"not zstd at all"))
    stream = zstandard.ZstdCompressor(write_content_size=False).compress(bytes(9))
    with pytest.raises(DecodeError, match="field 'cells': compressed data states -1 bytes"):
        decode(_with_zstd([3, 3], stream))                    # a frame that does not say its size
    broken = bytearray(zc.compress(bytes(range(200)) * 2))
    broken[-6:] = b"\x00" * 6
    with pytest.raises(DecodeError, match="field 'cells'"):
        decode(_with_zstd([20, 20], bytes(broken)))


def _zeros_frame(nbytes: int) -> bytes:
    """One Zstandard frame of ``nbytes`` zeros stating its size, made a MiB at a time."""
    chunk = bytes(2**20)
    z = zstandard.ZstdCompressor().compressobj(size=nbytes)
    parts = [z.compress(chunk) for _ in range(nbytes // len(chunk))]
    return b"".join(parts) + z.flush()


def test_a_decompression_bomb_is_refused_before_any_allocation():
    nbytes = limits.MAX_PAYLOAD_BYTES + 2**20                  # more than a payload's arrays may take
    bomb = _zeros_frame(nbytes)
    assert len(bomb) < 16_000                                  # a few kB on the wire
    with expect(f"sw.MapPatch/2: field 'cells': shape [{nbytes}, 1] of int8 would decompress to {nbytes:,} bytes, "
                "more than the payload's arrays may take (scoutworker.protocol.limits)"):
        decode(_with_zstd([nbytes, 1], bomb))


def test_the_arrays_of_a_payload_share_one_decompression_budget():
    half = limits.MAX_PAYLOAD_BYTES // 2 + 2**20                # each alone fits; the two together do not
    frame = _zeros_frame(half)
    n = half // 8
    obj = wire(WorkerComponents(mission="m", stamp_ns=0, seq=0, map_version=0, node_ids=[], labels=[],
                                goal_labels=[], edges=np.zeros((0, 2)), bridges=0, all_connected=False))
    obj["node_ids"] = {"dtype": "int64", "shape": [n], "zstd": frame}
    obj["labels"] = {"dtype": "int64", "shape": [n], "zstd": frame}
    with pytest.raises(DecodeError, match="field 'labels': shape .* more than the payload's arrays may take"):
        decode(msgpack.packb(obj, use_bin_type=True))
