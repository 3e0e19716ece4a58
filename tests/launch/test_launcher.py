"""The launcher: log prefixes, respawn with a limit, ordered stop of real service processes."""

import io
import time

import pytest

from scoutworker.launch.launcher import Launcher, wait_for_port
from scoutworker.launch.manifest import parse_manifest
from scoutworker.protocol.session import free_tcp_endpoint

pytestmark = pytest.mark.slow                  # launched processes


free_endpoint = free_tcp_endpoint


def wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_dead_process_is_respawned_up_to_its_limit():
    # --mode bogus makes the bridge's argparse exit with status 2 at once, every time.
    manifest = parse_manifest("processes:\n  bridge:\n    host: robot\n    respawn: true\n    respawn_limit: 2\n"
                              "    parameters: {log_level: INFO, mode: bogus}\n")
    out = io.StringIO()
    launcher = Launcher(manifest, endpoint="tcp/127.0.0.1:1", output=out)
    launcher.start()
    gone: list[str] = []
    try:
        assert wait_until(lambda: bool(gone.extend(launcher.poll()) or gone), 30.0)
    finally:
        codes = launcher.stop()
    assert gone == ["bridge"]
    assert launcher.children[0].respawns == 2
    assert codes == {"bridge": 2}
    lines = [ln for ln in out.getvalue().splitlines() if "invalid choice" in ln]
    assert len(lines) == 3 and all(ln.startswith("[bridge] ") for ln in lines)


def test_router_and_service_start_prefix_their_logs_and_stop_cleanly():
    endpoint = free_endpoint()
    manifest = parse_manifest("processes:\n  router: {host: base}\n  mapper: {host: robot}\n"
                              "  recorder: {host: base, optional: true}\n")
    out = io.StringIO()
    launcher = Launcher(manifest, endpoint=endpoint, mission="t", output=out)
    assert launcher.names == ["router", "mapper"]              # optional recorder left out without --record
    served = Launcher(parse_manifest("processes:\n  mapper: {host: robot}\n  foxglove: {host: base, optional: true}\n"),
                      endpoint=endpoint, mission="t", output=out, foxglove=("0.0.0.0", 9876))
    assert served.names == ["mapper", "foxglove"]               # optional, started when asked for
    assert served.children[1].argv[3:7] == ["--host", "0.0.0.0", "--port", "9876"]
    assert launcher.children[1].argv[-6:] == ["--mission", "t", "--mode", "client", "--connect", endpoint]
    with launcher:
        assert wait_for_port(endpoint, 1.0)
        assert wait_until(lambda: "mapper ready" in out.getvalue(), 15.0)
    codes = {c.spec.name: c.proc.returncode for c in launcher.children}
    assert codes == {"router": 0, "mapper": 0}
    text = out.getvalue()
    assert "[mapper] " in text and "[router] " in text
    assert all(ln.startswith(("[router] ", "[mapper] ")) for ln in text.splitlines())


def test_wait_for_port_times_out_on_a_closed_port():
    endpoint = free_endpoint()
    assert not wait_for_port(endpoint, 0.3)
    assert wait_for_port("udp/127.0.0.1:1", 0.1)             # not a TCP endpoint: nothing to probe


def test_a_launch_whose_router_endpoint_is_taken_fails_at_once_with_one_line(capsys):
    """A second launch on a taken port used to go on with the first system's router and mix the two missions."""
    import socket
    from pathlib import Path

    from scoutworker.cli import main
    root = Path(__file__).resolve().parents[2]
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        endpoint = f"tcp/127.0.0.1:{held.getsockname()[1]}"
        t0 = time.monotonic()
        assert main(["launch", str(root / "deploy" / "local.yaml"), "--listen", endpoint,
                     "--scenario", str(root / "sim" / "scenarios" / "single_passage.yaml"), "--quiet"]) == 2
        assert time.monotonic() - t0 < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"scoutworker: cannot start the router: {endpoint} is already taken (another launch or router?); "
                   "stop it, or pass --listen with another port (port 0: a free one)"]


def test_port_taken_and_with_free_port():
    import socket

    from scoutworker.launch.launcher import port_taken, with_free_port
    free = with_free_port("tcp/127.0.0.1:0")
    assert free != "tcp/127.0.0.1:0" and not port_taken(free)
    host, port = free[4:].rsplit(":", 1)
    with socket.socket() as s:
        s.bind((host, int(port)))
        s.listen()
        assert port_taken(free)
    assert not port_taken(free)                               # closed again (SO_REUSEADDR: TIME_WAIT is free)
    assert with_free_port("tcp/127.0.0.1:7447") == "tcp/127.0.0.1:7447"
    kept = with_free_port("tcp/127.0.0.1:0#iface=lo")
    assert kept.startswith("tcp/127.0.0.1:") and kept.endswith("#iface=lo") and ":0#" not in kept
    assert not port_taken("udp/127.0.0.1:7447")               # only tcp endpoints are checked
