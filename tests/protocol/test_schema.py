"""scoutworker.protocol.schema: the JSON Schema of every message type, checked against the codec's payloads."""

from __future__ import annotations

import json

import jsonschema
import msgpack
import pytest

from scoutworker.protocol.codec import decode, encode
from scoutworker.protocol.messages import LEGACY_TYPES, MESSAGE_TYPES, message_fields
from scoutworker.protocol.schema import json_schema, known_tag, schema_data

from .conftest import STAMP_NS
from .conftest import sample_messages as _shared_samples


def sample_messages() -> dict:
    """The shared samples and a NodeState: one message of every type."""
    from scoutworker.protocol.messages import NodeState
    samples = _shared_samples()
    samples[NodeState] = NodeState(mission="m1", stamp_ns=STAMP_NS, run="0123456789abcdef", service="mapper",
                                   state="active")
    return samples


def _payload(message) -> dict:
    return msgpack.unpackb(encode(message), raw=False)


@pytest.mark.parametrize("tag", sorted(MESSAGE_TYPES) + sorted(LEGACY_TYPES))
def test_every_schema_is_a_valid_draft_2020_12_schema_naming_every_field(tag):
    schema = json_schema(tag)
    jsonschema.Draft202012Validator.check_schema(schema)
    cls = MESSAGE_TYPES.get(tag) or LEGACY_TYPES[tag]
    names = {s.name for s in message_fields(cls)} - ({"run"} if tag in LEGACY_TYPES else set())
    assert set(schema["properties"]) == names | {"_type"}
    assert set(schema["required"]) == names - set(cls.EXTENSIONS) | {"_type"}
    for name, absent in cls.EXTENSIONS.items():                     # added later: optional, with their default
        assert schema["properties"][name]["default"] == (list(absent) if isinstance(absent, tuple) else absent)
    assert schema["title"] == tag and schema["description"]
    assert json.loads(schema_data(tag)) == schema and schema_data(tag) == schema_data(tag)


def test_every_type_has_a_sample():
    assert set(sample_messages()) == set(MESSAGE_TYPES.values())


@pytest.mark.parametrize("cls", sorted(sample_messages(), key=lambda c: c.TYPE), ids=lambda c: c.TYPE)
def test_the_codec_payload_of_each_sample_validates(cls):
    message = sample_messages()[cls]
    jsonschema.validate(_payload(message), json_schema(cls.TYPE), cls=jsonschema.Draft202012Validator)


def test_a_payload_that_breaks_the_definition_fails_its_schema():
    """Wrong type, missing field, extra field, wrong array dtype or column count, wrong tuple length: each one
    is caught, so the schema says something."""
    from scoutworker.protocol.messages import ScoutGraph, ScoutScan
    validator = jsonschema.Draft202012Validator
    scan = _payload(sample_messages()[ScoutScan])
    broken = [dict(scan, seq="3"), {k: v for k, v in scan.items() if k != "pose"}, dict(scan, extra=1),
              dict(scan, pose=[0.0, 1.0]), dict(scan, ranges_m=dict(scan["ranges_m"], dtype="float64")),
              dict(scan, _type="sw.MapPatch/2")]
    schema = json_schema(ScoutScan.TYPE)
    for payload in broken:
        assert not validator(schema).is_valid(payload), payload
    graph = _payload(sample_messages()[ScoutGraph])
    arrays = [k for k, v in graph.items() if isinstance(v, dict) and len(v.get("shape", [])) == 2]
    fixed = [s.name for s in message_fields(ScoutGraph) if s.columns is not None]
    assert fixed and set(fixed) <= set(arrays)
    wide = dict(graph)
    wide[fixed[0]] = dict(graph[fixed[0]], shape=[graph[fixed[0]]["shape"][0], 99])
    assert not validator(json_schema(ScoutGraph.TYPE)).is_valid(wide)


def test_a_streaming_scan_validates_and_a_lock_step_one_leaves_the_extensions_out():
    """The fields added to version 2 (messages.py, EXTENSIONS) are sent only when they are not at their default:
    a lock-step scan is the payload of before, a streaming one carries them, and both validate."""
    import dataclasses

    from scoutworker.protocol.messages import MapPatch, ScoutScan
    validator = jsonschema.Draft202012Validator(json_schema(ScoutScan.TYPE))
    scan = sample_messages()[ScoutScan]
    assert not {"frame", "arrived"} & set(_payload(scan))
    streamed = dataclasses.replace(scan, frame=17, arrived=False)
    assert {"frame", "arrived"} <= set(_payload(streamed))
    for message in (scan, streamed):
        assert validator.is_valid(_payload(message))
        assert decode(encode(message)) == message
    assert not validator.is_valid(dict(_payload(streamed), frame="17"))
    patch = dataclasses.replace(sample_messages()[MapPatch], frame=17)
    assert _payload(patch)["frame"] == 17 and decode(encode(patch)).mark == 17
    assert "frame" not in _payload(sample_messages()[MapPatch])


def test_a_legacy_tag_has_no_run_and_unknown_tags_have_no_schema():
    legacy = next(iter(LEGACY_TYPES))
    assert known_tag(legacy) and "run" not in json_schema(legacy)["properties"]
    assert not known_tag("sw.Nothing/2")
    with pytest.raises(KeyError, match="unknown message type"):
        json_schema("sw.Nothing/2")


def test_a_compressed_array_validates_and_one_with_both_buffers_does_not():
    import numpy as np

    from scoutworker.protocol.messages import MapPatch
    cells = np.zeros((40, 40), np.int8)
    patch = _payload(MapPatch(mission="m", stamp_ns=STAMP_NS, seq=0, version=1, row0=0, col0=0, cells=cells,
                              rows=40, cols=40, resolution_m=0.2, origin_xy_m=(0.0, 0.0)))
    assert set(patch["cells"]) == {"dtype", "shape", "zstd"}
    validator = jsonschema.Draft202012Validator(json_schema(MapPatch.TYPE))
    assert validator.is_valid(patch)
    assert not validator.is_valid(dict(patch, cells=dict(patch["cells"], data=cells.tobytes())))
    assert not validator.is_valid(dict(patch, cells={"dtype": "int8", "shape": [40, 40]}))
