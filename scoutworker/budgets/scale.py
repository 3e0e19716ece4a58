"""Scale and bandwidth budgets in one run: map size, bytes on the wire, a thin link between robot and base.

    python -m scoutworker.budgets.scale [--parts cells wire link] [--decisions 40] [--rate-kbit 1000]
                                        [--delay-ms 50] [--json FILE]

``cells``
    The same mission on the MovingAI ``brc202d`` map (530 x 481 m, world 1 m/cell) with the mapper at 0.5, 0.2
    and 0.101 m (1.0, 6.4 and 25.0 M cells, the scenario limit), ``--decisions`` decisions each, every run in a
    subprocess of its own (``python -m scoutworker.budgets.planner --child``) so that its peak RSS is its own:
    decision p50/p95 and peak RSS. Budgets: at 25 M cells p95 < 50 ms and peak RSS < 2 GiB, and p95 there within
    1.5 x the p95 at 1 M cells. A 10 m, 360 deg scan, candidates 2 m apart. The start is the free cell farthest
    from any obstacle, the goals the free cells of its region (3 m from obstacles) farthest from it along x and
    along y, drawn from the map, not chosen by hand.
``wire``
    Bytes per mission iteration per key on ``single_passage`` (``python -m scoutworker.budgets.wire``). Budget:
    at most 10 kB per iteration in all.
``link``
    ``single_passage`` split as deploy/robot.yaml and deploy/base.yaml (each with its router, on free loopback
    ports), the operator on the base, twice: the robot's router linked to the base's directly, then through a
    shaping TCP proxy (:class:`ShapedLink`: each direction holds every chunk for ``--delay-ms`` and sends at most
    ``--rate-kbit``; 50 ms each way and 1 Mbit/s are a 100 ms round trip on a thin radio). Both routers use
    explicit endpoints only (no multicast scouting), so everything between robot and base crosses the proxy.
    This kernel has no ``netem`` qdisc, so the shaping is done in user space on loopback. Budget: mission wall
    over the shaped link at most 1.3 x the direct one.

Figures depend on the machine and on what else runs on it: compare runs of one hour.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from scoutworker.sim.scenario import SHIPPED_SCENARIOS

#: The mapper resolutions of the ``cells`` part [m]: 1.0, 6.4 and 25.0 M cells on brc202d at 1 m/cell (0.1 m
#: would make 25.5 M, over the scenario limit of 25 M cells, scoutworker.sim.limits).
RESOLUTIONS_M = (0.5, 0.2, 0.101)
#: The shaping proxy's read size [bytes].
_CHUNK = 16384
CELLS_P95_MS, CELLS_RSS_MIB, CELLS_GROWTH = 50.0, 2048.0, 1.5
WIRE_BYTES_PER_ITERATION = 10_000
LINK_RATIO = 1.3


# -- cells --------------------------------------------------------------------------------------------------------
def brc202d_scenario(resolution_m: float, decisions: int, out_dir: Path) -> Path:
    """A scenario YAML on brc202d with the mapper at ``resolution_m``, ending after ``decisions`` decisions."""
    import numpy as np
    import yaml
    from scipy import ndimage

    from scoutworker.sim.maps import FREE, load_world

    world_path = SHIPPED_SCENARIOS.parent / "worlds" / "movingai_brc202d.map"
    world = load_world({"map": str(world_path), "resolution": 1.0}, out_dir)
    free = world.data == FREE
    clear = ndimage.distance_transform_edt(free)
    start = np.unravel_index(int(np.argmax(clear)), clear.shape)
    labels, _ = ndimage.label(free)
    region = (labels == labels[start]) & (clear >= 3)             # room for the worker to turn
    rows, cols = np.nonzero(region)
    # the farthest cells of the region from the start along x, then along y
    g1 = int(np.argmax(np.abs(cols - start[1]))), int(np.argmax(np.abs(rows - start[0])))

    def centre(r: int, c: int) -> list[float]:
        return [round(float((c + 0.5) * world.resolution_m + world.origin_xy_m[0]), 3),
                round(float((r + 0.5) * world.resolution_m + world.origin_xy_m[1]), 3)]

    s = centre(*start)
    doc = {"name": f"brc202d_at_{resolution_m:g}", "world": {"map": str(world_path), "resolution": 1.0},
           "map_resolution": resolution_m,
           "scout": {"start": [*s, 0.0], "footprint": {"type": "disk", "radius": 0.6},
                     "sensor": {"range": 10.0, "fov_deg": 360, "beams": 360}},
           "worker": {"start": [*s, 0.0], "footprint": {"type": "rectangle", "length": 2.4, "width": 1.6}},
           "goals": [centre(rows[g1[0]], cols[g1[0]]), centre(rows[g1[1]], cols[g1[1]])],
           # candidates a fifth of the sensor range apart, as in the paper's settings (5 m at 1 m, 20 m at 4 m)
           "planner": {"max_iterations": decisions, "candidate_spacing_m": 2.0}}
    path = out_dir / f"brc202d_{resolution_m:g}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def cells(decisions: int, parts: bool = False) -> list[dict]:
    """Decision p50/p95 and peak RSS of the brc202d mission at each of :data:`RESOLUTIONS_M`; with ``parts``, also
    where a decision's time goes (``python -m scoutworker.budgets.planner --parts``)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="sw-scale-") as tmp:
        for res in RESOLUTIONS_M:
            path = brc202d_scenario(res, decisions, Path(tmp))
            out = subprocess.run([sys.executable, "-m", "scoutworker.budgets.planner", "--child", str(path),
                                  *(["--parts"] if parts else [])], capture_output=True, text=True)
            if out.returncode != 0:
                raise RuntimeError(f"{path.name}: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else ''}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append({"resolution_m": res, "cells": math.ceil(530 / res - 1e-9) * math.ceil(481 / res - 1e-9), **r})
    return rows


def cells_report(rows: list[dict]) -> tuple[list[str], list[str]]:
    lines = ["cells: brc202d, world 1 m/cell", f"{'mapper':>8} {'cells':>8} {'decisions':>9} {'p50 ms':>8} "
             f"{'p95 ms':>8} {'peak MiB':>9}"]
    for r in rows:
        lines.append(f"{r['resolution_m']:>7g}m {r['cells'] / 1e6:>7.1f}M {r['iterations']:>9d} "
                     f"{r['decision_p50_ms']:>8.1f} {r['decision_p95_ms']:>8.1f} {r['peak_rss_mib']:>9.0f}")
    small, big = rows[0], rows[-1]
    growth = big["decision_p95_ms"] / max(small["decision_p95_ms"], 1e-9)
    over = []
    if big["decision_p95_ms"] >= CELLS_P95_MS:
        over.append(f"cells: p95 {big['decision_p95_ms']:.1f} ms at {big['cells'] / 1e6:.1f} M cells "
                    f"(budget < {CELLS_P95_MS:.0f} ms)")
    if big["peak_rss_mib"] >= CELLS_RSS_MIB:
        over.append(f"cells: peak RSS {big['peak_rss_mib']:.0f} MiB (budget < {CELLS_RSS_MIB:.0f} MiB)")
    if growth > CELLS_GROWTH:
        over.append(f"cells: p95 grows {growth:.2f} x from {small['cells'] / 1e6:.1f} M to "
                    f"{big['cells'] / 1e6:.1f} M cells (budget <= {CELLS_GROWTH} x)")
    lines.append(f"p95 at {big['cells'] / 1e6:.1f} M / at {small['cells'] / 1e6:.1f} M cells: {growth:.2f} x")
    if any(r.get("parts") for r in rows):
        lines.append(f"{'ms per decision':<18}" + "".join(f"{r['cells'] / 1e6:>8.1f}M" for r in rows))
        for label in rows[0]["parts"]:
            lines.append(f"{label:<18}" + "".join(f"{r['parts'][label][3]:>9.1f}" for r in rows))
    return lines, over


# -- wire ---------------------------------------------------------------------------------------------------------
def wire() -> dict:
    from scoutworker.budgets.wire import measure

    r = measure(SHIPPED_SCENARIOS / "single_passage.yaml")
    return {"iterations": r.iterations, "same_result": r.same_result, "traffic": r.traffic}


def wire_report(w: dict) -> tuple[list[str], list[str]]:
    total = sum(t["bytes"] for t in w["traffic"].values()) / max(w["iterations"], 1)
    lines = [f"wire: single_passage, {w['iterations']} iterations, result "
             f"{'equals' if w['same_result'] else 'DIFFERS FROM'} the in-process one",
             f"{'key':<20} {'bytes/iteration':>16}"]
    for key, t in sorted(w["traffic"].items(), key=lambda kv: -kv[1]["bytes"]):
        lines.append(f"{key:<20} {t['bytes_per_iteration']:>16.0f}")
    lines.append(f"{'total':<20} {total:>16.0f}")
    over = [f"wire: {total:.0f} bytes per iteration (budget <= {WIRE_BYTES_PER_ITERATION})"] \
        if total > WIRE_BYTES_PER_ITERATION else []
    if not w["same_result"]:
        over.append("wire: the Zenoh result differs from the in-process one")
    return lines, over


# -- link ---------------------------------------------------------------------------------------------------------
class ShapedLink:
    """A TCP proxy on 127.0.0.1 (``port``) to ``upstream``, in a thread of its own: each direction of each
    connection sends a chunk once the link is free of the chunks before it (``rate_bps``: its bytes take
    8 x len / rate) and delivers it ``delay_s`` later. A thin radio link as a router sees it, in user space."""

    def __init__(self, upstream_port: int, *, delay_s: float, rate_bps: float):
        self.upstream_port, self.delay_s, self.rate_bps = upstream_port, delay_s, rate_bps
        self.port = 0
        self.bytes = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._writers: list[asyncio.StreamWriter] = []
        self._thread = threading.Thread(target=self._run, name="shaped-link", daemon=True)

    def __enter__(self) -> "ShapedLink":
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError("the shaping proxy did not start")
        return self

    def __exit__(self, *exc) -> None:
        loop = self._loop
        if loop is not None:
            asyncio.run_coroutine_threadsafe(self._shutdown(), loop).result(10)
            loop.call_soon_threadsafe(loop.stop)
        self._thread.join(10)

    async def _shutdown(self) -> None:
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for writer in self._writers:
            writer.close()

    def _run(self) -> None:
        loop = self._loop = asyncio.new_event_loop()
        server = loop.run_until_complete(asyncio.start_server(self._connection, "127.0.0.1", 0))
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            server.close()
            loop.close()

    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.append(writer)
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        except OSError:
            writer.close()
            return
        self._writers.append(up_writer)
        await asyncio.gather(self._pipe(reader, up_writer), self._pipe(up_reader, writer), return_exceptions=True)

    async def _pipe(self, src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        loop = asyncio.get_running_loop()
        # at most what the link holds in flight and a second more: beyond it the sender waits (TCP back-pressure),
        # as on a radio link whose buffer is full
        room = asyncio.Semaphore(max(4, math.ceil(self.rate_bps * (self.delay_s + 1.0) / 8 / _CHUNK)))
        queue: asyncio.Queue = asyncio.Queue()

        async def deliver() -> None:
            while True:
                due, data = await queue.get()
                if data is None:
                    break
                wait = due - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
                dst.write(data)
                await dst.drain()
                room.release()
            if dst.can_write_eof():                          # half-close: the other way may still run
                dst.write_eof()

        sender = asyncio.create_task(deliver())
        free_at = 0.0
        try:
            while data := await src.read(_CHUNK):
                self.bytes += len(data)
                await room.acquire()                         # the link's buffer full: the sender waits
                free_at = max(loop.time(), free_at) + 8 * len(data) / self.rate_bps
                queue.put_nowait((free_at + self.delay_s, data))
        finally:
            queue.put_nowait((0.0, None))
            await sender


@dataclass
class LinkRun:
    wall_s: float
    same_result: bool
    status: str
    link_bytes: int


def _free_port() -> int:
    from scoutworker.protocol.session import free_tcp_endpoint
    return int(free_tcp_endpoint().rsplit(":", 1)[1])


def split_mission(scenario_path: Path, *, delay_s: float | None, rate_bps: float | None,
                  logs: io.StringIO, expected: dict | None = None) -> LinkRun:
    """``scenario_path`` over deploy/base.yaml and deploy/robot.yaml on loopback, the robot's router linked to the
    base's directly (``delay_s`` None) or through a :class:`ShapedLink`; the operator is a client of the base's
    router."""
    import contextlib

    import zenoh

    from scoutworker.cli.services import MISSION_SERVICES, run_zenoh_mission, wait_for_services
    from scoutworker.launch.manifest import SHIPPED_MANIFESTS as DEPLOY
    from scoutworker.mission import run_mission
    from scoutworker.protocol.keys import MissionKeys
    from scoutworker.protocol.session import make_config
    from scoutworker.protocol.zenoh_bus import ZenohBus
    from scoutworker.sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    if expected is None:                                  # the in-process result, to compare with
        expected = run_mission(scenario, seed=0).result
    base_port, robot_port = _free_port(), _free_port()
    cli = [sys.executable, "-m", "scoutworker", "launch"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with contextlib.ExitStack() as stack:
        link = stack.enter_context(ShapedLink(base_port, delay_s=delay_s, rate_bps=rate_bps)) \
            if delay_s is not None and rate_bps is not None else None
        via = link.port if link is not None else base_port
        # the launchers' output (they relay their processes') goes to a file: a pipe read only at the end fills up
        out = stack.enter_context(tempfile.TemporaryFile(mode="w+"))
        procs: list[subprocess.Popen] = []
        try:
            procs.append(subprocess.Popen([*cli, str(DEPLOY / "base.yaml"), "--listen", f"tcp/127.0.0.1:{base_port}"],
                                          env=env, stdout=out, stderr=subprocess.STDOUT))
            procs.append(subprocess.Popen([*cli, str(DEPLOY / "robot.yaml"), "--listen",
                                           f"tcp/127.0.0.1:{robot_port}", "--connect", f"tcp/127.0.0.1:{via}"],
                                          env=env, stdout=out, stderr=subprocess.STDOUT))
            deadline = time.monotonic() + 60
            while True:
                if any(p.poll() is not None for p in procs):
                    raise RuntimeError("a launch ended before the mission started")
                try:
                    session = zenoh.open(make_config(mode="client", connect=[f"tcp/127.0.0.1:{base_port}"]))
                    break
                except zenoh.ZError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.2)
            bus = ZenohBus(session)
            try:
                wait_for_services(bus, MissionKeys("default"), MISSION_SERVICES, timeout_s=60.0)
                result = run_zenoh_mission(bus, scenario, seed=0, wait_s=30.0, timeout_s=600.0)
            finally:
                bus.close()
                session.close()
        finally:
            # SIGINT: each launcher stops its processes (in sessions of their own) and exits; then harder
            for p in procs:
                p.send_signal(signal.SIGINT)
            for p in procs:
                for sig, wait_s in ((None, 20), (signal.SIGTERM, 10), (signal.SIGKILL, 10)):
                    if sig is not None:
                        p.send_signal(sig)
                    try:
                        p.wait(timeout=wait_s)
                        break
                    except subprocess.TimeoutExpired:
                        continue
            out.seek(0)
            logs.write(out.read())
    same = {k: v for k, v in result.items() if k != "timing_ms"} == \
        {k: v for k, v in expected.items() if k != "timing_ms"}
    return LinkRun(result["timing_ms"]["total_wall"] / 1e3, same, result["status"],
                   link.bytes if link is not None else 0)


def link(delay_ms: float, rate_kbit: float) -> dict:
    logs = io.StringIO()
    path = SHIPPED_SCENARIOS / "single_passage.yaml"
    try:
        from scoutworker.mission import run_mission
        from scoutworker.sim.scenario import load_scenario

        expected = run_mission(load_scenario(path), seed=0).result
        direct = split_mission(path, delay_s=None, rate_bps=None, logs=logs, expected=expected)
        shaped = split_mission(path, delay_s=delay_ms / 1e3, rate_bps=rate_kbit * 1e3, logs=logs, expected=expected)
    except Exception:
        sys.stderr.write(logs.getvalue()[-4000:])
        raise
    return {"delay_ms": delay_ms, "rate_kbit": rate_kbit, "direct": direct.__dict__, "shaped": shaped.__dict__}


def link_report(r: dict) -> tuple[list[str], list[str]]:
    d, s = r["direct"], r["shaped"]
    ratio = s["wall_s"] / max(d["wall_s"], 1e-9)
    lines = [f"link: single_passage, robot and base each with its router, {r['delay_ms']:g} ms each way and "
             f"{r['rate_kbit']:g} kbit/s between them",
             f"direct: {d['wall_s']:.2f} s ({d['status']}, result {'equals' if d['same_result'] else 'DIFFERS FROM'}"
             f" in process)",
             f"shaped: {s['wall_s']:.2f} s ({s['status']}, result {'equals' if s['same_result'] else 'DIFFERS FROM'}"
             f" in process), {s['link_bytes']} bytes crossed the link",
             f"shaped / direct: {ratio:.2f} x"]
    over = [f"link: mission wall {ratio:.2f} x over the shaped link (budget <= {LINK_RATIO} x)"] \
        if ratio > LINK_RATIO else []
    over += [f"link ({name}): the result differs from the in-process one" for name, run in (("direct", d),
             ("shaped", s)) if not run["same_result"]]
    return lines, over


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print; 0 when every budget holds, 1 when one is over (each named in a line)."""
    ap = argparse.ArgumentParser(prog="python -m scoutworker.budgets.scale", description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", choices=("cells", "wire", "link"), default=["cells", "wire", "link"])
    ap.add_argument("--decisions", type=int, default=40, help="decisions of each brc202d run (default 40)")
    ap.add_argument("--cells-parts", action="store_true",
                    help="cells: also where a decision's time goes, per part (the timers slow it a little)")
    ap.add_argument("--delay-ms", type=float, default=50.0, help="the shaped link's one-way delay (default 50)")
    ap.add_argument("--rate-kbit", type=float, default=1000.0, help="the shaped link's rate (default 1000)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if args.decisions < 1 or not (math.isfinite(args.delay_ms) and args.delay_ms >= 0) or \
            not (math.isfinite(args.rate_kbit) and args.rate_kbit > 0):
        ap.error("--decisions must be >= 1, --delay-ms >= 0 and --rate-kbit > 0")
    figures: dict = {}
    over: list[str] = []
    for part in args.parts:
        if part == "cells":
            figures["cells"] = cells(args.decisions, args.cells_parts)
            lines, bad = cells_report(figures["cells"])
        elif part == "wire":
            figures["wire"] = wire()
            lines, bad = wire_report(figures["wire"])
        else:
            figures["link"] = link(args.delay_ms, args.rate_kbit)
            lines, bad = link_report(figures["link"])
        print("\n".join(lines) + "\n", flush=True)
        over += bad
    print("\n".join(f"OVER BUDGET: {line}" for line in over) if over else "every budget holds")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
