"""Zenoh alone, none of our code: how long the first publications of a key take through a router.

    python -m scoutworker.budgets.zenoh_ping [--messages 12] [--size 3128] [--warm-up 0] [--period 0.03] [--repeat 3]

Starts a router, a subscriber client and a publisher client as three processes on a free loopback port (as
``deploy/local.yaml`` does), declares the publisher (reliable, congestion control BLOCK, as ZenohBus does),
waits a second for discovery, then publishes ``--messages`` payloads of ``--size`` bytes every ``--period``
seconds. ``--warm-up N`` first publishes N payloads of the same size that the subscriber recognises and ignores.
Printed per message: how long ``put`` took in the publisher and the latency from before ``put`` to the
subscriber's callback [ms]. With zenoh's default configuration (shared memory on, used for payloads over 3072
bytes) one of the first two 3 kB messages takes 5-6 ms to ``put`` and arrives 9-11 ms late; ``--no-shm`` (our
services' setting, see ``scoutworker.protocol.session.make_config``) removes that.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import struct
import time

from scoutworker.protocol.session import free_tcp_endpoint, make_config

KEY = "sw/ping/probe"
_STAMP = struct.Struct("<q")            # ns since the epoch; 0 marks a warm-up payload


def _config(shm: bool, **kw):
    return make_config(shared_memory=shm, **kw)


def _router(endpoint: str, shm: bool, ready, stop) -> None:
    import zenoh
    with zenoh.open(_config(shm, mode="router", listen=[endpoint])):
        ready.set()
        stop.wait()


def _subscriber(endpoint: str, shm: bool, ready, stop, out) -> None:
    import zenoh
    got: list[float] = []

    def on_sample(sample) -> None:
        data = bytes(sample.payload)
        (stamp,) = _STAMP.unpack_from(data)
        if stamp:
            got.append((time.time_ns() - stamp) / 1e6)

    with zenoh.open(_config(shm, mode="client", connect=[endpoint])) as session:
        session.declare_subscriber(KEY, on_sample)
        ready.set()
        stop.wait()
    out.put(got)


def _publisher(endpoint: str, args, out) -> None:
    import zenoh
    with zenoh.open(_config(args.shm, mode="client", connect=[endpoint])) as session:
        pub = session.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.BLOCK,
                                        reliability=zenoh.Reliability.RELIABLE)
        for _ in range(args.warm_up):
            pub.put(bytes(args.size))
        time.sleep(1.0)
        puts = []
        for _ in range(args.messages):
            t0 = time.time_ns()
            pub.put(_STAMP.pack(t0) + bytes(args.size - _STAMP.size))
            puts.append((time.time_ns() - t0) / 1e6)
            time.sleep(args.period)
        time.sleep(0.5)
    out.put(puts)


def run_once(args) -> tuple[list[float], list[float]]:
    """One router + subscriber + publisher session; (put times, latencies) [ms] per message."""
    ctx = mp.get_context("spawn")
    endpoint = free_tcp_endpoint()
    stop, r_ready, s_ready = ctx.Event(), ctx.Event(), ctx.Event()
    sub_out, pub_out = ctx.Queue(), ctx.Queue()
    router = ctx.Process(target=_router, args=(endpoint, args.shm, r_ready, stop))
    router.start()
    r_ready.wait(10)
    sub = ctx.Process(target=_subscriber, args=(endpoint, args.shm, s_ready, stop, sub_out))
    sub.start()
    s_ready.wait(10)
    pub = ctx.Process(target=_publisher, args=(endpoint, args, pub_out))
    pub.start()
    puts = pub_out.get(timeout=60)
    pub.join()
    stop.set()
    latencies = sub_out.get(timeout=10)
    sub.join()
    router.join()
    return puts, latencies


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=12)
    ap.add_argument("--size", type=int, default=3128, help="payload bytes (a single_passage ScoutScan: 3128)")
    ap.add_argument("--warm-up", type=int, default=0, help="ignored payloads published first")
    ap.add_argument("--period", type=float, default=0.03, help="seconds between messages")
    ap.add_argument("--repeat", type=int, default=3, help="sessions, each with fresh processes")
    ap.add_argument("--no-shm", dest="shm", action="store_false",
                    help="turn off zenoh's shared-memory transport in all three (zenoh's default is on, ours off)")
    args = ap.parse_args(argv)
    for i in range(args.repeat):
        puts, lat = run_once(args)
        print(f"session {i}: put [ms]     " + " ".join(f"{v:6.2f}" for v in puts))
        print(f"session {i}: latency [ms] " + " ".join(f"{v:6.2f}" for v in lat))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
