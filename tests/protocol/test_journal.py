"""scoutworker.protocol.journal: a journal reads back what was written, cuts off damage, and replays a node
faithfully."""

from __future__ import annotations

import os

import pytest

from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.journal import Journal, JournalBus
from scoutworker.protocol.messages import NodeState

KEY = "sw/j/node/state"


def _state(service: str) -> NodeState:
    return NodeState(mission="j", stamp_ns=1, service=service, state="active")


def test_damaged_bytes_end_the_journal_at_the_last_good_record(tmp_path):
    path = tmp_path / "n.journal"
    j = Journal(path)
    j.append("sub", 0, KEY, _state("a"))
    j.close()
    good = path.stat().st_size
    with open(path, "ab") as f:
        f.write(b"\xc1\xc1 not msgpack")                    # 0xc1 is never used by msgpack
    again = Journal(path)
    assert [e[3].service for e in again.entries] == ["a"] and path.stat().st_size == good
    again.append("sub", 0, KEY, _state("b"))
    again.close()
    assert [e[3].service for e in Journal(path).entries] == ["a", "b"]


def test_a_write_that_fails_half_way_leaves_no_torn_record(tmp_path, monkeypatch):
    path = tmp_path / "n.journal"
    j = Journal(path)
    j.append("sub", 0, KEY, _state("a"))
    size = path.stat().st_size
    real = os.write

    def full(fd, data):                                    # the disk fills up in the middle of a record
        real(fd, bytes(data[: len(data) // 2]))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OSError):
        j.append("sub", 0, KEY, _state("b"))
    monkeypatch.setattr(os, "write", real)
    assert path.stat().st_size == size
    j.append("sub", 0, KEY, _state("c"))
    j.close()
    assert [e[3].service for e in Journal(path).entries] == ["a", "c"]


class _Asker:
    """A node whose handler queries the bus (as MapMirror asks for a snapshot)."""

    def __init__(self, bus):
        self.bus, self.got = bus, []
        bus.subscribe(KEY, self._on_state)

    def _on_state(self, key, msg):
        self.got.append(self.bus.get("sw/j/node/state", timeout_s=0.1))


def test_a_process_killed_while_its_query_was_out_asks_again_on_replay(tmp_path):
    path = tmp_path / "n.journal"
    bus = InProcessBus()
    jbus = JournalBus(bus, Journal(path))
    jbus.journal.append("sub", 0, KEY, _state("a"))       # the message was journaled, then the process died
    jbus.journal.close()                                  # waiting for the answer: none in the journal
    bus.declare_queryable(KEY, lambda: _state("answer"))
    again = JournalBus(bus, Journal(path))
    node = _Asker(again)
    assert again.replay(node) == 1
    assert [m.service for m in node.got] == ["answer"]     # asked live, and journaled for the next time
    assert [e[0] for e in Journal(path).entries] == ["sub", "get"]
