"""The fault table of docs/reliability.md: faults injected into real missions, what happened and what was lost.

    python -m scoutworker.faults [--parts kills cuts attacks files journals] [--scenario indoor] [--out FILE.md]

kills    each of the six processes of deploy/local.yaml killed with SIGKILL at three iterations of one mission
         (the launcher respawns it); against the same mission uninterrupted, over Zenoh and in process
cuts     the robot-base link cut for 5, 30 and 120 s during a mission of deploy/robot.yaml + deploy/base.yaml in two
         network namespaces (root and iproute2; left out with the reason otherwise)
attacks  a client of the open and of the secure profile answering every scan with a goal and a fake "finished",
         MissionSpecs the services must refuse, a 50 MB string, a client without a certificate
files    the bad scenario files measured at 1715895: exit status, lines printed, time, peak memory
journals what a restart costs: each service's journal at the end of a mission (size, records) and the time to
         hand it to a new node (in process, on indoor and urban_large)

Prints the tables as Markdown (and writes them to ``--out``). Every mission runs on this machine; a run takes
several minutes per part.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import yaml
import zenoh

from scoutworker.cli.services import (
    MISSION_SERVICES,
    MissionStalled,
    MissionTimeout,
    ProtocolMismatch,
    run_zenoh_mission,
)
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import SHIPPED_MANIFESTS, load_manifest
from scoutworker.launch.security import make_certificates
from scoutworker.mission import MissionFailed, mission_nodes, mission_spec, run_mission
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, MissionStatus, NodeState, ScoutGoal, ScoutScan
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import SHIPPED_SCENARIOS, load_scenario

DEPLOY = SHIPPED_MANIFESTS
SCENARIOS = SHIPPED_SCENARIOS
PROCESSES = ("router", "bridge", "mapper", "planner", "validator", "recorder")
#: What a result must repeat to count as "the same" (timing aside).
FIELDS = ("status", "termination", "scout_distance_m", "iterations", "route_length_m", "route", "unresolved")
CUTS_S = (5.0, 30.0, 120.0)


def _same(got: dict, ref: dict) -> str:
    differs = [f for f in FIELDS if got.get(f) != ref.get(f)]
    if not differs:
        return "same as uninterrupted"
    return (f"**differs** ({', '.join(differs)}): {got['status']}, {got['scout_distance_m']:.1f} m, "
            f"{got['iterations']} iterations")


def _recorded_statuses(path: Path) -> int:
    from mcap.reader import make_reader
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    ids = [c.id for c in summary.channels.values() if c.topic.endswith("/mission/status")]
    return sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids)


def _zenoh_mission(scenario, workdir: Path, mission: str, *, manifest: str = "local.yaml", certs: Path | None = None,
                   during=None, record: bool = True) -> tuple[dict | str, float, Launcher, Path]:
    """One mission through a launcher of ``manifest`` (respawning what dies), as the operator; ``during(status,
    launcher)`` on every status. Returns (result or what ended it, wall s, launcher, recording)."""
    endpoint = free_tcp_endpoint()
    if certs is not None:
        endpoint = endpoint.replace("tcp/", "tls/")
    recording = workdir / f"{mission}.mcap"
    launcher = Launcher(load_manifest(DEPLOY / manifest), endpoint=endpoint, mission=mission, output=io.StringIO(),
                        state_dir=workdir / mission, record=str(recording) if record else None, certs=certs)
    stop = threading.Event()

    def respawn() -> None:
        while not stop.wait(0.2):
            launcher.poll()

    t0 = time.monotonic()
    with launcher, zenoh.open(make_config(mode="client", connect=[endpoint], certs=certs,
                                          identity="operator" if certs else None)) as session:
        threading.Thread(target=respawn, daemon=True).start()
        bus = ZenohBus(session)
        try:
            services = (*MISSION_SERVICES, "recorder") if record else MISSION_SERVICES
            got: dict | str = run_zenoh_mission(
                bus, scenario, mission=mission, on_status=None if during is None else (lambda s: during(s, launcher)),
                services=services, wait_s=30.0, timeout_s=600.0, stall_s=60.0)
        except (MissionStalled, MissionTimeout, MissionFailed, ProtocolMismatch) as exc:
            got = f"{type(exc).__name__}: {exc}"
        finally:
            stop.set()
            bus.close()
    return got, time.monotonic() - t0, launcher, recording


# -- kills ------------------------------------------------------------------------------------------------------
def kills(scenario_name: str, workdir: Path) -> list[str]:
    scenario = load_scenario(SCENARIOS / f"{scenario_name}.yaml")
    ref = run_mission(scenario, seed=0).result
    pauses = {"gap": 0.0}

    def pause(status, launcher) -> None:
        now = time.monotonic()
        pauses["gap"] = max(pauses["gap"], now - pauses.get("last", now))
        pauses["last"] = now

    base, base_wall, _, base_rec = _zenoh_mission(scenario, workdir, "uninterrupted", during=pause)
    n = ref["iterations"]
    points = (max(1, n // 10), n // 2, max(1, n - n // 8))
    rows = [f"Scenario `{scenario_name}`, seed 0: {ref['status']}, {ref['scout_distance_m']:.1f} m, {n} iterations "
            f"in process. Uninterrupted over Zenoh: "
            f"{_same(base, ref).replace('uninterrupted', 'in process') if isinstance(base, dict) else base}, "
            f"{base_wall:.1f} s, longest pause between two statuses {pauses['gap']:.1f} s, "
            f"{_recorded_statuses(base_rec)} statuses recorded. Killed when the operator hears the planner's status of "
            "that iteration; the launcher respawns within 0.2 s.", "",
            "| process killed (SIGKILL) | at iteration (phase) | result | longest pause after the kill "
            "| mission wall | "
            "statuses recorded | lost |", "|---|---|---|---|---|---|---|"]
    for name in PROCESSES:
        for at in points:
            hit: dict = {"gap": 0.0}

            def during(status, launcher, name=name, at=at, hit=hit) -> None:
                now = time.monotonic()
                if "t" not in hit and status.seq == at:
                    hit.update(t=now, phase=status.phase)
                    child = next(c for c in launcher.children if c.spec.name == name)
                    os.kill(child.proc.pid, signal.SIGKILL)
                elif "t" in hit:
                    hit["gap"] = max(hit["gap"], now - hit.get("last", hit["t"]))
                hit["last"] = now

            got, wall, _, rec = _zenoh_mission(scenario, workdir, f"kill-{name}-{at}", during=during)
            recorded = _recorded_statuses(rec) if rec.exists() else 0
            lost = "nothing"
            if name == "recorder":
                lost = f"{max(0, _recorded_statuses(base_rec) - recorded)} statuses not recorded while it was down"
            elif not isinstance(got, dict) or _same(got, ref) != "same as uninterrupted":
                lost = "the mission"
            result = _same(got, ref) if isinstance(got, dict) else f"**{got}**"
            rows.append(f"| {name} | {at} ({hit.get('phase', '?')}) | {result} | {hit['gap']:.1f} s | {wall:.1f} s | "
                        f"{recorded} | {lost} |")
            print(rows[-1], flush=True)
    return rows


# -- link cuts --------------------------------------------------------------------------------------------------
def cuts(workdir: Path, lengths_s=CUTS_S) -> list[str]:
    from scoutworker.launch.netns import NetnsError, netns_pair, skip_reason, wait_alive, wait_for_iteration
    why = skip_reason()
    if why is not None:
        return [f"Left out on this machine: {why}."]
    path = SCENARIOS / "double_passage.yaml"
    ref = run_mission(load_scenario(path), seed=0).result
    cli = [sys.executable, "-m", "scoutworker"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    rows = [f"Scenario `double_passage`, seed 0 ({ref['status']}, {ref['iterations']} iterations in process); "
            "deploy/base.yaml (router, validator, recorder) and deploy/robot.yaml (router, bridge, mapper, planner) "
            "in two network namespaces joined by a veth pair; the operator (`scoutworker start --stall 0`) on the "
            "base; the robot's end of the link set down after iteration 2.", "",
            "| cut | result | mission wall | statuses recorded at the base | lost |", "|---|---|---|---|---|"]
    for cut_s in lengths_s:
        try:
            with netns_pair(f"f{cut_s:.0f}") as pair:
                base_ep = f"tcp/{pair.base_ip}:7447"
                rec, out = workdir / f"cut-{cut_s:.0f}.mcap", workdir / f"cut-{cut_s:.0f}.json"
                base = subprocess.Popen(pair.exec(pair.base, *cli, "launch", str(DEPLOY / "base.yaml"), "--record",
                                                  str(rec)), env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
                robot = subprocess.Popen(pair.exec(pair.robot, *cli, "launch", str(DEPLOY / "robot.yaml"),
                                                   "--connect", base_ep), env=env,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                try:
                    local = "tcp/127.0.0.1:7447"
                    if not wait_alive(pair, pair.base, local, MISSION_SERVICES, 60.0):
                        raise NetnsError("the robot's services never reached the base within 60 s")
                    t0 = time.monotonic()
                    op = subprocess.Popen(pair.exec(pair.base, *cli, "start", str(path), "--config",
                                                    str(DEPLOY / "zenoh-base.json5"), "--mode", "client",
                                                    "--result", str(out), "--quiet", "--wait", "30",
                                                    "--timeout", "600", "--stall", "0"),
                                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True)
                    if not wait_for_iteration(pair, pair.base, local, 2, 60.0):
                        op.kill()
                        raise NetnsError("the mission did not reach iteration 2 within a minute")
                    pair.link(up=False)
                    time.sleep(cut_s)
                    pair.link(up=True)
                    _, err = op.communicate(timeout=600)
                    wall = time.monotonic() - t0
                finally:
                    for proc in (robot, base):
                        proc.send_signal(signal.SIGINT)
                    for proc in (robot, base):
                        try:
                            proc.wait(timeout=15)
                        except subprocess.TimeoutExpired:
                            proc.kill()
            import json
            if op.returncode == 0:
                got = json.loads(out.read_text())
                result = _same(got, ref)
            else:
                result = f"**exit {op.returncode}**: {err.strip().splitlines()[-1] if err.strip() else ''}"
            recorded = _recorded_statuses(rec) if rec.exists() else 0
            lost = ("nothing" if result == "same as uninterrupted" else "the mission") + \
                   f"; {max(0, ref['iterations'] + 2 - recorded)} statuses missing from the base's recording"
            rows.append(f"| {cut_s:.0f} s | {result} | {wall:.1f} s | {recorded} | {lost} |")
        except NetnsError as exc:
            rows.append(f"| {cut_s:.0f} s | not run: {exc} | | | |")
        print(rows[-1], flush=True)
    return rows


# -- attacks ----------------------------------------------------------------------------------------------------
def _steer(endpoint: str, certs: Path | None, mission: str, stop: threading.Event, seen: list) -> None:
    """Answer each scan with a goal of the same seq and run and a fake finished status (as measured at 1715895; the
    run is copied from the scan: it tells runs apart, it is no credential)."""
    keys = MissionKeys(mission)
    try:
        session = zenoh.open(make_config(mode="client", connect=[endpoint], certs=certs,
                                         identity="recorder" if certs else None))
    except zenoh.ZError:
        return
    with session:
        bus = ZenohBus(session)

        def on_scan(key, scan: ScoutScan) -> None:
            seen.append(scan.seq)
            x, y = scan.pose[0], scan.pose[1]
            bus.publish(keys.scout_goal, ScoutGoal(mission=mission, stamp_ns=1, run=scan.run, seq=scan.seq, node_id=0,
                                                   path=np.array([[x, y, 0.0], [x + 0.5, y, 0.0]])))
            bus.publish(keys.status, MissionStatus(
                mission=mission, stamp_ns=1, run=scan.run, seq=scan.seq, phase=1, state="finished", reason="validated",
                error_code=0, error_msg="", coverage=1.0, scout_distance_m=0.0, phase1_distance_m=0.0, iterations=0,
                decision_ms=0.0, scout_path=np.zeros((0, 2))))

        bus.subscribe(keys.scan, on_scan)
        while not stop.is_set():
            bus.spin_once(0.05)
        bus.close()


def attacks(workdir: Path) -> list[str]:
    scenario = load_scenario(SCENARIOS / "single_passage.yaml")
    ref = run_mission(scenario, seed=0).result
    certs = workdir / "certs"
    make_certificates(certs)
    rows = ["Scenario `single_passage`, seed 0, on deploy/local.yaml (open) and deploy/secure-local.yaml "
            "(TLS, access control; the attacker holds the recorder's certificate, which reads every key).", "",
            "| attack | profile | what happened | lost |", "|---|---|---|---|"]
    for manifest, profile, c in (("local.yaml", "open", None), ("secure-local.yaml", "secure", certs)):
        stop, seen, started = threading.Event(), [], []
        mission = f"steer-{profile}"

        def during(status, launcher, c=c, stop=stop, seen=seen, started=started, mission=mission) -> None:
            if not started:                                     # the router listens by now
                started.append(threading.Thread(target=_steer, args=(launcher.endpoint, c, mission, stop, seen),
                                                daemon=True))
                started[0].start()

        got, wall, _, _ = _zenoh_mission(scenario, workdir, mission, manifest=manifest, certs=c, during=during,
                                         record=False)
        stop.set()
        what = _same(got, ref) if isinstance(got, dict) else f"**{got}**"
        rows.append(f"| a goal for every scan and a fake `finished` status ({len(seen)} scans answered) | {profile} | "
                    f"{what} ({wall:.1f} s) | {'nothing' if what == 'same as uninterrupted' else 'the mission'} |")
        print(rows[-1], flush=True)
    rows.append(_earlier_run_row(scenario, ref))
    print(rows[-1], flush=True)
    rows += _refusals(scenario, ref)
    endpoint = free_tcp_endpoint().replace("tcp/", "tls/")
    launcher = Launcher(load_manifest(DEPLOY / "secure-local.yaml"), endpoint=endpoint, mission="anon",
                        output=io.StringIO(), state_dir=workdir / "anon", certs=certs, hosts=["base"])
    with launcher:
        outcomes = []
        for label, conf in (("plain TCP", make_config(mode="client", connect=[endpoint.replace("tls/", "tcp/")])),
                            ("TLS without a certificate", _ca_only(endpoint, certs))):
            try:
                zenoh.open(conf).close()
                outcomes.append(f"{label}: connected")
            except zenoh.ZError:
                outcomes.append(f"{label}: refused")
    rows.append(f"| a client without a certificate of the CA | secure | {'; '.join(outcomes)} | nothing |")
    return rows


def _ca_only(endpoint: str, certs: Path) -> zenoh.Config:
    conf = make_config(mode="client", connect=[endpoint])
    conf.insert_json5("transport/link/tls/root_ca_certificate", f'"{certs / "ca.pem"}"')
    return conf


def _next_mission(bus, keys: MissionKeys, scenario, ref: dict) -> str:
    """Run a valid mission on services that just took a hostile message; how its result compares."""
    from scoutworker.mission import MissionCollector
    spec = mission_spec(scenario, keys, method="ours", seed=0, start_index=0)
    collector = MissionCollector(bus, keys, run=spec.run)
    bus.publish(keys.mission, spec)
    bus.spin(2_000_000)
    return _same(collector.result(scenario, "ours", 0, 0.0), ref) if collector.done else "**hung**"


def recorded_run(scenario, keys: MissionKeys) -> list:
    """Every (key, message) of one whole in-process run of ``scenario`` under ``keys``, in the order published."""
    heard: list = []
    run_mission(scenario, mission=keys.name, tap=lambda bus, spec: lambda key, msg: heard.append((key, msg)))
    return heard


def earlier_run_played_back(scenario, earlier, keys: MissionKeys, *, before: bool = False):
    """A mission of ``scenario`` while every message of an earlier run under the same mission name (of the
    scenario ``earlier``, whose messages would steer it) is published again each time the live run publishes on
    that key, in process; with ``before``, the earlier run's lifecycle states are published first, before the
    services hear of the live run. Returns the result (None when the mission did not end), the messages played
    back and those dropped as stale, per key, and the nodes."""
    by_key: dict[str, list] = {}
    for key, msg in recorded_run(earlier, keys):
        if not isinstance(msg, MissionSpec):
            by_key.setdefault(key, []).append(msg)
    sent = dict.fromkeys(by_key, 0)

    def tap(bus, spec):
        if before:
            for msg in by_key.get(keys.node_state, []):
                bus.publish(keys.node_state, msg)

        def play_back(key, msg):
            if msg.run == spec.run and by_key.get(key):
                bus.publish(key, by_key[key][sent[key] % len(by_key[key])])
                sent[key] += 1
        return play_back
    try:
        run = run_mission(scenario, mission=keys.name, tap=tap)
    except MissionFailed:
        return None, sent, {}, {}
    return run.result, sent, dict(run.bus.stats.stale), run.nodes


def _earlier_run_row(scenario, ref: dict) -> str:
    t0 = time.perf_counter()
    got, sent, stale, _ = earlier_run_played_back(scenario, load_scenario(SCENARIOS / "double_passage.yaml"),
                                                  MissionKeys("default"))
    took = time.perf_counter() - t0
    what = _same(got, ref) if got is not None else "**hung**"
    return (f"| an earlier run of the same mission name (double_passage) played back in step, "
            f"{sum(sent.values())} messages on {len(sent)} keys | any | {what} ({took:.1f} s in process); "
            f"{sum(stale.values())} deliveries dropped as another run's and counted | "
            f"{'nothing' if what == 'same as uninterrupted' else 'the mission'} |")


def _refusals(scenario, ref: dict) -> list[str]:
    """MissionSpecs the services must refuse, then a valid one; a NodeState with a 50 MB string. In process."""
    from scoutworker.mission import MissionCollector
    from scoutworker.protocol.bus import InProcessBus
    from scoutworker.protocol.codec import encode

    rows = []
    cases = (("a MissionSpec with a goal outside the map", lambda d: d.update(goals=[[1000.0, 5.0]])),
             ("a MissionSpec with a scout footprint radius of 1e6 m",
              lambda d: d["scout"]["footprint"].update(radius=1e6)),
             ("a MissionSpec with map_resolution 1e-4 m", lambda d: d.update(map_resolution=1e-4)))
    for label, edit in cases:
        keys = MissionKeys("default")
        bus = InProcessBus()
        for node in mission_nodes().values():
            node(bus, keys)
        doc = scenario.to_dict()
        edit(doc)
        refused = MissionCollector(bus, keys)
        t0 = time.perf_counter()
        bus.publish(keys.mission, MissionSpec(mission=keys.name, stamp_ns=1, seed=0, method="ours",
                                              scout_start_index=0, scenario=doc))
        bus.spin(10_000)
        took = time.perf_counter() - t0
        nxt = _next_mission(bus, keys, scenario, ref)
        rows.append(f"| {label} | any | refused in {took * 1e3:.0f} ms on `mission/status`: "
                    f"\"{refused.failed[:90]}...\"; the next mission: {nxt} | nothing |")
    keys = MissionKeys("default")
    bus = InProcessBus()
    nodes = [cls(bus, keys) for cls in mission_nodes().values()]
    fields = msgpack.unpackb(encode(NodeState(mission="default", stamp_ns=1, service="mapper", state="active")))
    payload = msgpack.packb({**fields, "service": "x" * 50_000_000})     # a well-formed NodeState, but for that
    bus.publish_raw(keys.node_state, payload)
    bus.spin(100)
    dropped = bus.stats.total("dropped")
    nxt = _next_mission(bus, keys, scenario, ref)
    rows.append(f"| a NodeState with a 50 MB string | any | dropped before any service saw it ({dropped} drop), "
                f"msgpack refusing the string from its header; the mission after it: {nxt} | nothing |")
    del nodes
    return rows


# -- bad files --------------------------------------------------------------------------------------------------
def _bad_files(d: Path) -> list[tuple[str, Path]]:
    src = SCENARIOS / "single_passage.yaml"
    for f in SCENARIOS.glob("single_passage_map.*"):
        shutil.copy(f, d / f.name)
    cases: list[tuple[str, Path]] = []

    def edited(name: str, label: str, edit) -> None:
        doc = yaml.safe_load(src.read_text())
        edit(doc)
        (d / name).write_text(yaml.safe_dump(doc))
        cases.append((label, d / name))

    (d / "bomb.pgm").write_bytes(b"P5\n2000000 2000000\n255\n" + bytes(1000))
    (d / "bomb_map.yaml").write_text("image: bomb.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    edited("pgm_bomb.yaml", "a PGM header claiming 2000000 x 2000000", lambda doc: doc["world"].update(
        map="bomb_map.yaml"))
    (d / "deep.yaml").write_text("[" * 100_000)
    cases.append(("100000 `[`", d / "deep.yaml"))
    edited("res.yaml", "map_resolution: 0.0001", lambda doc: doc.update(map_resolution=0.0001))
    edited("beams.yaml", "beams: 100000000", lambda doc: doc["scout"]["sensor"].update(beams=100_000_000))
    edited("radius.yaml", "footprint radius 1e6", lambda doc: doc["scout"]["footprint"].update(radius=1e6))
    edited("bins.yaml", "heading_bins: 100000000", lambda doc: doc["planner"].update(heading_bins=100_000_000))
    edited("goals.yaml", "200000 goals", lambda doc: doc.update(goals=[[46.0, 18.2]] * 200_000))
    edited("spacing.yaml", "candidate_spacing_m: 1e-6", lambda doc: doc["planner"].update(candidate_spacing_m=1e-6))
    doc = yaml.safe_load(src.read_text())
    doc.pop("goals")
    anchors = ["&a0 [1.0, 2.0]"] + [f"&a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    (d / "alias.yaml").write_text(yaml.safe_dump(doc) + f"goals: [[{', '.join(anchors)}]]\n")
    cases.append(("a YAML alias bomb (9^9 pairs expanded)", d / "alias.yaml"))
    return cases


_MEASURED = """
import resource, subprocess, sys, time
t0 = time.monotonic()
p = subprocess.run(sys.argv[1:], capture_output=True, text=True)
print(p.returncode, time.monotonic() - t0, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
sys.stderr.write(p.stderr)
"""


def files(workdir: Path) -> list[str]:
    d = workdir / "files"
    d.mkdir(exist_ok=True)
    rows = ["`scoutworker mission FILE --quiet`, each in a fresh process.", "",
            "| bad file | exit | lines printed | time | peak memory | the line |", "|---|---|---|---|---|---|"]
    for label, path in _bad_files(d):
        proc = subprocess.run([sys.executable, "-c", _MEASURED, sys.executable, "-m", "scoutworker", "mission",
                               str(path), "--quiet"], capture_output=True, text=True, timeout=300)
        code, took, rss_kb = proc.stdout.split()
        lines = proc.stderr.strip().splitlines()
        line = (lines[-1] if lines else "").replace(str(d) + "/", "").replace("|", "\\|")
        rows.append(f"| {label} | {code} | {len(lines)} | {float(took):.1f} s | {int(rss_kb) / 1024:.0f} MiB | "
                    f"{line[:160]} |")
        print(rows[-1], flush=True)
    return rows


def journals(workdir: Path, scenarios=("indoor", "urban_large")) -> list[str]:
    from scoutworker.mission import MissionCollector
    from scoutworker.protocol.bus import InProcessBus
    from scoutworker.protocol.journal import Journal, JournalBus
    from scoutworker.services.bridge.node import BridgeNode
    from scoutworker.services.mapper.node import MapperNode
    from scoutworker.services.planner.node import PlannerNode
    from scoutworker.services.shell import catch_up, journal_path, resume
    from scoutworker.services.validator.node import ValidatorNode

    nodes = {"bridge": BridgeNode, "mapper": MapperNode, "planner": PlannerNode, "validator": ValidatorNode}
    rows = ["Each service journaled a whole mission in process (seed 0); then a new node is handed the journal, as "
            "a respawned process is.", "", "| scenario | service | journal | records | replay |",
            "|---|---|---|---|---|"]
    for name in scenarios:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml")
        keys = MissionKeys(f"journal-{name}")
        bus = InProcessBus()
        spec = mission_spec(scenario, keys, method="ours", seed=0, start_index=0)
        bus.declare_queryable(keys.mission, lambda spec=spec: spec)
        for service, cls in nodes.items():
            jbus = JournalBus(bus, Journal(journal_path(workdir, keys, service)))
            catch_up(jbus, keys, cls(jbus, keys), timeout_s=0.1)
        collector = MissionCollector(bus, keys, run=spec.run)
        bus.publish(keys.mission, spec)
        bus.spin(2_000_000)
        assert collector.done, name
        for service, cls in nodes.items():
            path = journal_path(workdir, keys, service)
            jbus = JournalBus(InProcessBus(), Journal(path))
            node = cls(jbus, keys)
            t0 = time.perf_counter()
            resume(jbus, node, service)
            took = time.perf_counter() - t0
            rows.append(f"| {name} ({collector.status.iterations} iterations) | {service} | "
                        f"{path.stat().st_size / 1e6:.1f} MB | {len(jbus.journal.entries)} | {took:.2f} s |")
            jbus.journal.close()
            print(rows[-1], flush=True)
    return rows


PARTS = {"kills": "Kill -9 of each process", "cuts": "Robot-base link cuts", "attacks": "Attacker cases",
         "files": "Bad scenario files", "journals": "What a restart costs"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", choices=list(PARTS), default=list(PARTS))
    ap.add_argument("--scenario", default="indoor", help="the mission of the kills (default: indoor)")
    ap.add_argument("--cuts", nargs="+", type=float, default=list(CUTS_S), metavar="S",
                    help="link cut lengths [s] (default: 5 30 120)")
    ap.add_argument("--out", help="also write the tables to this Markdown file")
    args = ap.parse_args(argv)
    workdir = Path(tempfile.mkdtemp(prefix="scoutworker-faults-"))
    out: list[str] = []
    try:
        for part in args.parts:
            print(f"## {PARTS[part]}\n", flush=True)
            rows = {"kills": lambda: kills(args.scenario, workdir), "cuts": lambda: cuts(workdir, args.cuts),
                    "attacks": lambda: attacks(workdir), "files": lambda: files(workdir),
                    "journals": lambda: journals(workdir)}[part]()
            out += [f"## {PARTS[part]}", "", *rows, ""]
            print("\n".join(rows) + "\n", flush=True)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    if args.out:
        Path(args.out).write_text("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
