"""scoutworker.budgets.scale: the shaping proxy delays and paces what crosses it, the brc202d scenarios are valid
at every mapper resolution, and the link part runs a split mission through the proxy to the in-process result."""

from __future__ import annotations

import io
import socket
import threading
import time

import numpy as np
import pytest

from scoutworker.budgets.scale import RESOLUTIONS_M, ShapedLink, brc202d_scenario, link_report, split_mission
from scoutworker.sim.scenario import SHIPPED_SCENARIOS, load_scenario


def _echo_server() -> tuple[socket.socket, int]:
    srv = socket.create_server(("127.0.0.1", 0))

    def echo(conn: socket.socket) -> None:
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    def serve() -> None:
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:                                   # closed at the end of the test
                return
            threading.Thread(target=echo, args=(conn,), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


def _round_trip(port: int, payload: bytes) -> tuple[bytes, float]:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        t0 = time.perf_counter()
        s.sendall(payload)
        got = b""
        while len(got) < len(payload):
            part = s.recv(65536)
            assert part, "the link closed before the echo came back"
            got += part
        return got, time.perf_counter() - t0


def test_the_shaped_link_delays_each_way_and_paces_the_bytes():
    srv, port = _echo_server()
    with srv, ShapedLink(port, delay_s=0.05, rate_bps=400_000) as shaped:
        small, t_small = _round_trip(shaped.port, b"ping")
        payload = np.random.default_rng(0).bytes(20_000)          # 0.4 s at 400 kbit/s, each way
        big, t_big = _round_trip(shaped.port, payload)
    assert small == b"ping" and big == payload                    # nothing lost, reordered or changed
    # lower bounds only (a loaded machine is slower, never faster): 50 ms each way, and the bytes paced (the echo
    # starts back while the rest still goes out: one way's pacing at least)
    assert t_small >= 0.1
    assert t_big >= 0.1 + 8 * len(payload) / 400_000 * 0.95
    assert shaped.bytes == 2 * (4 + len(payload))


@pytest.mark.parametrize("resolution_m", RESOLUTIONS_M)
def test_the_brc202d_scenario_is_valid_with_its_goals_on_free_cells(tmp_path, resolution_m):
    scenario = load_scenario(brc202d_scenario(resolution_m, 40, tmp_path))
    assert scenario.map_resolution_m == resolution_m and scenario.planner.max_iterations == 40
    world = scenario.world
    for x, y in [scenario.worker_start[:2], *scenario.goals]:
        col = int((x - world.origin_xy_m[0]) // world.resolution_m)
        row = int((y - world.origin_xy_m[1]) // world.resolution_m)
        assert world.data[row, col] == 0                           # FREE on the ground truth
    assert len({tuple(g) for g in scenario.goals}) == 2


@pytest.mark.slow                              # a split mission over Zenoh processes
def test_a_mission_split_across_the_shaped_link_ends_as_in_process():
    logs = io.StringIO()
    run = split_mission(SHIPPED_SCENARIOS / "single_passage.yaml", delay_s=0.02, rate_bps=4e6, logs=logs)
    assert run.same_result and run.status == "validated", logs.getvalue()[-3000:]
    assert run.link_bytes > 10_000                  # the base's traffic (the validator's) crossed the link


def test_the_link_report_names_a_slow_link_and_a_changed_result():
    run = {"wall_s": 1.0, "same_result": True, "status": "validated", "link_bytes": 0}
    lines, over = link_report({"delay_ms": 50, "rate_kbit": 1000, "direct": run,
                               "shaped": dict(run, wall_s=2.0, same_result=False, link_bytes=5)})
    assert lines[-1] == "shaped / direct: 2.00 x"
    assert over == ["link: mission wall 2.00 x over the shaped link (budget <= 1.3 x)",
                    "link (shaped): the result differs from the in-process one"]


def test_the_cells_report_names_each_budget_over_and_lists_the_parts_when_timed():
    from scoutworker.budgets.scale import cells_report
    row = {"decision_p50_ms": 5.0, "iterations": 40, "peak_rss_mib": 200.0}
    parts = {"Vis refresh": [40, 2.0, 3.0, 2.5], "gains": [40, 1.0, 1.5, 1.6]}
    rows = [dict(row, resolution_m=0.5, cells=1.0e6, decision_p95_ms=10.0, parts=parts),
            dict(row, resolution_m=0.101, cells=25.0e6, decision_p95_ms=110.0,
                 parts={"Vis refresh": [40, 30.0, 50.0, 40.1], "gains": [40, 6.0, 9.0, 7.2]})]
    lines, over = cells_report(rows)
    assert [ln.split() for ln in lines[-2:]] == [["Vis", "refresh", "2.5", "40.1"], ["gains", "1.6", "7.2"]]
    assert any("p95 110.0 ms at 25.0 M cells" in o for o in over) and any("grows 11.00 x" in o for o in over)
    lines, _ = cells_report([dict(r, parts={}) for r in rows])
    assert not any(ln.startswith("Vis refresh") for ln in lines)          # not timed: no part lines
