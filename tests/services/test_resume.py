"""A service killed at any moment comes back from its journal and the mission ends as if it had not died
(issue 10, item 1); messages lost in flight in the robot's loop (a router restart) are sent again."""

from __future__ import annotations

import pytest

from scoutworker.mission import MissionCollector, mission_spec, run_mission
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.journal import Journal, JournalBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.shell import catch_up, journal_path, resume
from scoutworker.services.validator.node import ValidatorNode
from scoutworker.sim.scenario import load_scenario
from tests.services.conftest import SCENARIOS

pytestmark = pytest.mark.slow                  # whole missions resumed from journals

KEYS = MissionKeys("resume")
NODES = {"bridge": BridgeNode, "mapper": MapperNode, "planner": PlannerNode, "validator": ValidatorNode}
FIELDS = ("status", "termination", "scout_distance_m", "iterations", "route_length_m", "route", "unresolved",
          "phase1_distance_m", "coverage", "scout_path")


@pytest.fixture(scope="module")
def single_passage():
    scenario = load_scenario(SCENARIOS / "single_passage.yaml")
    return scenario, run_mission(scenario, seed=0).result


class _Mission:
    """The four services on one in-process bus, each on a JournalBus under ``state_dir`` (as the shell does with
    ``--state-dir``), and the operator's queryable and collector."""

    def __init__(self, scenario, state_dir):
        self.scenario, self.state_dir = scenario, state_dir
        self.spec = mission_spec(scenario, KEYS, method="ours", seed=0, start_index=0)
        self.bus = InProcessBus()
        self.bus.declare_queryable(KEYS.mission, lambda: self.spec)
        self.nodes = {name: self._start(name) for name in NODES}
        self.collector = MissionCollector(self.bus, KEYS)
        self.deliveries = {name: 0 for name in NODES}

    def _start(self, name: str):
        jbus = JournalBus(self.bus, Journal(journal_path(self.state_dir, KEYS, name)))
        node = NODES[name](jbus, KEYS)
        node._jbus = jbus
        if not resume(jbus, node, name, KEYS):                       # as scoutworker.services.shell.serve does
            catch_up(jbus, KEYS, node, timeout_s=0.1)
        self._count(name, jbus)
        return node

    def _count(self, name: str, jbus: JournalBus) -> None:
        """Count what the node is handed; ``kill_at[name] = n`` kills it on its n-th message, after the journal
        took it and before the node acted on it (the worst moment: the message is journaled, nothing of what
        the node would have made of it got out)."""
        for i, callback in enumerate(jbus._callbacks):
            def counted(key, msg, callback=callback):
                self.deliveries[name] += 1
                if self.deliveries[name] == self.kill_at.get(name):
                    self.kill(name)
                    return
                callback(key, msg)
            jbus._callbacks[i] = counted

    kill_at: dict = {}

    def kill(self, name: str) -> None:
        """The process is gone: none of its subscriptions receives anything any more; its journal stays."""
        node = self.nodes[name]
        for sub in [*node._subs, *([node.lifecycle._sub] if hasattr(node, "lifecycle") else [])]:
            sub.undeclare()
        node._jbus.journal.close()
        self.dead = name

    def respawn(self, name: str):
        self.nodes[name] = self._start(name)
        return self.nodes[name]

    def run(self) -> dict:
        self.bus.publish(KEYS.mission, self.spec)
        self.bus.spin(2_000_000)
        return self.result()

    def result(self) -> dict:
        return self.collector.result(self.scenario, "ours", 0, 0.0)

    def spin_with_retries(self, rounds: int = 4) -> int:
        """Spin to the end, letting the retry periods pass whenever the mission waits (what was published to a
        dead process is lost; the bridge sends its scan again, the planner its components request). Returns
        how many retry periods it took."""
        for passed in range(rounds + 1):
            self.bus.spin(2_000_000)
            if self.collector.done:
                return passed
            _overdue(self.nodes["bridge"])
            self.nodes["planner"]._asked_at -= 10.0
            self.nodes["planner"].tick()
        return rounds + 1


def _assert_same(got: dict, ref: dict) -> None:
    for field in FIELDS:
        assert got[field] == ref[field], field


def test_journaled_services_give_the_result_of_plain_ones(single_passage, tmp_path):
    scenario, ref = single_passage
    mission = _Mission(scenario, tmp_path)
    _assert_same(mission.run(), ref)
    assert all((tmp_path / KEYS.name / f"{name}.journal").stat().st_size > 0 for name in NODES)


@pytest.mark.parametrize("name", sorted(NODES))
@pytest.mark.parametrize("point", [0.1, 0.5, 0.9])
def test_a_service_killed_at_any_point_resumes_from_its_journal(single_passage, tmp_path, name, point):
    """Killed at 10, 50 and 90 % of the messages it is handed in the whole mission, respawned: the same result."""
    scenario, ref = single_passage
    counting = _Mission(scenario, tmp_path / "count")
    counting.run()
    total = counting.deliveries[name]
    mission = _Mission(scenario, tmp_path / "run")
    mission.kill_at = {name: max(1, int(point * total))}
    mission.run()
    assert getattr(mission, "dead", None) == name and not mission.collector.done    # the mission stalled
    mission.kill_at = {}
    node = mission.respawn(name)                                      # the launcher respawns it
    assert node.has_mission
    assert mission.spin_with_retries() <= 1
    _assert_same(mission.result(), ref)


def test_a_service_killed_twice_resumes_both_times(single_passage, tmp_path):
    scenario, ref = single_passage
    mission = _Mission(scenario, tmp_path)
    mission.kill_at = {"planner": 40}
    mission.run()
    mission.kill_at = {"planner": mission.deliveries["planner"] + 15}
    mission.respawn("planner")
    mission.spin_with_retries()
    assert not mission.collector.done                                  # died again
    mission.kill_at = {}
    mission.respawn("planner")
    assert mission.spin_with_retries() <= 1
    _assert_same(mission.result(), ref)


def test_a_respawned_service_without_a_journal_stalls_the_mission(single_passage, tmp_path):
    """What the journal is for: a planner that comes back empty starts the mission over and the lock-step loop
    it was in never resumes (the failure measured at 1715895)."""
    scenario, _ = single_passage
    mission = _Mission(scenario, tmp_path)
    mission.kill_at = {"planner": 60}
    mission.run()
    (tmp_path / KEYS.name / "planner.journal").unlink()
    mission.kill_at = {}
    mission.respawn("planner")
    mission.spin_with_retries()
    assert not mission.collector.done


def _overdue(bridge: BridgeNode) -> None:
    """As if SCAN_RETRY_S had passed since the bridge sent its scan."""
    bridge._sent_at -= 10.0
    bridge.tick()


@pytest.mark.parametrize("key", ["scout/scan", "map/patch", "scout/goal"])
def test_a_message_of_the_robot_loop_lost_in_flight_is_made_good_by_the_scan_sent_again(single_passage, tmp_path,
                                                                                        key):
    """A router that dies loses what it was carrying; in lock-step nothing comes after it until the bridge,
    its goal overdue, sends the scan again: the mapper answers with its patch again, the planner with its goal."""
    scenario, ref = single_passage
    mission = _Mission(scenario, tmp_path)
    bus, lost = mission.bus, []
    real = bus._deliver

    def deliver(k, payload):
        if k.endswith(key) and len(lost) == 0 and mission.nodes["planner"].seq >= 8:
            lost.append(k)
            return 0
        return real(k, payload)

    bus._deliver = deliver
    mission.run()
    assert lost and not mission.collector.done
    bridge = mission.nodes["bridge"]
    bridge.tick()                                                      # not overdue: nothing sent
    assert bus.spin(100) == 0
    _overdue(bridge)
    bus.spin(2_000_000)
    assert mission.collector.done
    _assert_same(mission.result(), ref)


def test_a_torn_last_record_is_cut_off(tmp_path):
    from scoutworker.protocol.messages import NodeState
    path = tmp_path / "j.journal"
    journal = Journal(path)
    msg = NodeState(mission="resume", stamp_ns=1, service="mapper", state="active")
    journal.append("sub", 0, "sw/resume/node/state", msg)
    journal.append("sub", 1, "sw/resume/node/state", msg)
    journal.close()
    whole = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(whole - 3)                                           # killed in the middle of a write
    again = Journal(path)
    assert [e[1] for e in again.entries] == [0]
    again.append("sub", 2, "sw/resume/node/state", msg)
    again.close()
    assert [e[1] for e in Journal(path).entries] == [0, 2]


def test_a_bridge_that_started_on_its_ready_timer_resumes_started(single_passage, tmp_path):
    """The timer's decision is an input like a message: journaled, and taken again at the same point."""
    scenario, _ = single_passage
    spec = mission_spec(scenario, KEYS, method="ours", seed=0, start_index=0)
    bus = InProcessBus()
    bus.declare_queryable(KEYS.mission, lambda: spec)
    path = journal_path(tmp_path, KEYS, "bridge")
    jbus = JournalBus(bus, Journal(path))
    first = BridgeNode(jbus, KEYS, ready_timeout_s=0.0)        # nobody else is up: it starts on its timer
    catch_up(jbus, KEYS, first, timeout_s=0.1)
    first.tick()
    assert first.started and first._last_scan is not None
    jbus.journal.close()
    again = JournalBus(InProcessBus(), Journal(path))
    second = BridgeNode(again, KEYS, ready_timeout_s=0.0)
    assert resume(again, second, "bridge")
    assert second.started and second.seq == first.seq
    assert second._last_scan.pose == first._last_scan.pose


def test_a_journal_of_an_earlier_run_of_the_mission_is_set_aside_not_replayed(single_passage, tmp_path):
    """A --state-dir used again for another MissionSpec under the same name: the old run is kept aside."""
    scenario, ref = single_passage
    earlier = _Mission(scenario, tmp_path)
    earlier.run()                                               # journaled to its end
    again = _Mission(scenario, tmp_path)                        # another MissionSpec (a new stamp), same name
    assert again.spec.stamp_ns != earlier.spec.stamp_ns
    assert again.nodes["planner"].seq == 0 and not again.nodes["planner"].done    # started afresh, not replayed
    _assert_same(again.run(), ref)                              # replayed, the old run would end at once, done
    for name in NODES:
        assert len(list((tmp_path / KEYS.name).glob(f"{name}.journal.*"))) == 1, name
