"""Bare zenoh-python ping-pong between two processes: the floor the step loop is measured against.

Run as ``python -m bench.pingpong --role pong|ping ...`` (``bench.run_bench`` starts both).
The pinger sends a Target-sized payload (53 B) on ``rths/<id>/slaves/target``, each ponger
answers with a Feedback-sized payload (128 B) on ``rths/<id>/<name>/feedback`` (name actuator,
table, ...); with ``--responders N`` the pinger waits for all N answers of each ping (the
*fan-out* floor of the step loop's topology: one master, N slaves, no model, no codec); both
publishers are declared once with ``express=True``, ``Priority.REAL_TIME`` and
``CongestionControl.BLOCK`` (as the project's logged streams) and both sides receive from a
``FifoChannel`` with a blocking ``recv()``.

Pacing (``--rate`` > 0): absolute ticks t0 + k / rate, sleep until ``--spin-us`` before the tick,
then a short spin; after an overrun of more than a period the clock is re-anchored (as the
master does). ``--rate 0``: back to back (round trips per second, the afap floor).

``--tls-dir DIR`` (a folder made by ``rths certs init``) runs the same exchange over mutual
TLS with the project's access control, as a secure run does: the pinger holds the ``master``
certificate and pings on ``rths/<id>/slaves/target``, the ponger the ``actuator`` certificate
and answers on its feedback key. ``--lowlatency``: over Zenoh's low-latency transport, QoS off,
as the nodes by default (``network.lowlatency``).

The pinger prints one JSON line: RTT percentiles [ms], late fractions (RTT > period and
RTT > ``--deadline-fraction`` * period), send-period jitter, round trips per second.
"""

from __future__ import annotations

import argparse
import gc
import json
import struct
import sys
import time

import numpy as np
import zenoh

from protocol.access_control import acl_config, tls_endpoint, tls_files
from protocol.zenoh_transport import set_lowlatency
from rths_core.process import apply_os_scheduling

PING_SIZE = 53  # len(encode_target(...)) for a typical step
PONG_SIZE = 128  # len(encode_fields(Feedback...))


def _conf(listen: list[str], connect: list[str], tls_dir: str = "",
          node: str = "", lowlatency: bool = False) -> zenoh.Config:
    conf = zenoh.Config()
    if lowlatency:  # as the nodes' network.lowlatency
        set_lowlatency(conf)
    conf.insert_json5("mode", '"peer"')
    if tls_dir:
        listen = [tls_endpoint(e) for e in listen]
        connect = [tls_endpoint(e) for e in connect]
        for k, v in tls_files(tls_dir, node).items():
            conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
        conf.insert_json5("transport/link/tls/enable_mtls", "true")
        conf.insert_json5("access_control", json.dumps(acl_config(["master", "actuator", "table"])))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _ping_key(run: str) -> str:
    return f"rths/{run}/slaves/target"


def _pong_key(run: str, name: str = "actuator") -> str:
    return f"rths/{run}/{name}/feedback"


def _pub(session: zenoh.Session, key: str) -> zenoh.Publisher:
    return session.declare_publisher(key, express=True, priority=zenoh.Priority.REAL_TIME,
                                     congestion_control=zenoh.CongestionControl.BLOCK)


def pong(args: argparse.Namespace) -> None:
    """Echo every ping (its 8-byte seq first) in a PONG_SIZE payload until the ``-1`` seq."""
    with zenoh.open(_conf([args.listen], [], args.tls_dir, args.name, args.lowlatency)) as s:
        sub = s.declare_subscriber(_ping_key(args.id), zenoh.handlers.FifoChannel(1024))
        pub = _pub(s, _pong_key(args.id, args.name))
        out = bytearray(PONG_SIZE)
        apply_os_scheduling()  # RTHS_NICE / RTHS_CPUS, as the nodes do
        print("ready", flush=True)
        gc.disable()
        while True:
            p = sub.recv().payload.to_bytes()
            out[:8] = p[:8]
            pub.put(bytes(out))
            if p[:8] == b"\xff" * 8:
                break
        gc.enable()


def ping(args: argparse.Namespace) -> dict:
    rate = args.rate
    n = int(args.duration * rate) if rate > 0 else int(args.duration * 20_000)
    period_ns = int(1e9 / rate) if rate > 0 else 0
    spin_ns = int(args.spin_us * 1e3)
    rtt = np.zeros(n, dtype=np.int64)
    periods = np.zeros(n, dtype=np.int64)
    pack = struct.Struct("<q").pack
    pad = bytes(PING_SIZE - 8)
    n_resp = args.responders
    with zenoh.open(_conf([], list(args.connect), args.tls_dir, "master", args.lowlatency)) as s:
        sub = s.declare_subscriber(_pong_key(args.id, "*"), zenoh.handlers.FifoChannel(1024))
        pub = _pub(s, _ping_key(args.id))
        # warm up: ping every 10 ms until every ponger answers, then let the link settle
        t_end = time.monotonic() + 20
        seen: set[str] = set()
        while len(seen) < n_resp:
            if time.monotonic() > t_end:
                raise SystemExit(f"{n_resp - len(seen)} ponger(s) did not answer within 20 s")
            pub.put(pack(-2) + pad)
            time.sleep(0.01)
            while (smp := sub.try_recv()) is not None:
                seen.add(str(smp.key_expr))
        for _ in range(200):
            pub.put(pack(-2) + pad)
            time.sleep(0.002)
        time.sleep(0.05)
        while sub.try_recv() is not None:
            pass
        sched = apply_os_scheduling()
        recv = sub.recv
        put = pub.put
        mono = time.monotonic_ns
        sleep = time.sleep
        gc.collect()
        gc.freeze()
        gc.disable()
        t_tick = mono()
        t_prev = t_tick
        t_start = t_tick
        overruns = 0
        count = n
        for k in range(n):
            t0 = mono()
            key = pack(k)
            put(key + pad)
            got = 0
            while got < n_resp:
                if recv().payload.to_bytes()[:8] == key:
                    got += 1
            t1 = mono()
            rtt[k] = t1 - t0
            periods[k] = t0 - t_prev
            t_prev = t0
            if rate > 0:
                t_tick += period_ns
                if t1 - t_tick > period_ns:
                    overruns += 1
                    t_tick = t1
                rem = t_tick - mono()
                if rem > spin_ns:
                    sleep((rem - spin_ns) * 1e-9)
                while mono() < t_tick:
                    pass
            elif t1 - t_start > args.duration * 1e9:
                count = k + 1
                break
        wall = (mono() - t_start) * 1e-9
        gc.enable()
        gc.unfreeze()
        put(b"\xff" * 8 + pad)
    r = rtt[:count] * 1e-6
    out = {"rate_hz": rate, "responders": n_resp, "rounds": int(count), "os_scheduling": sched,
           "wall_s": wall,
           "round_trips_per_s": count / wall if wall > 0 else 0.0, **rtt_stats(r)}
    if rate > 0:
        per = periods[1:count] * 1e-6
        out |= {"late_frac": float((r > 1e3 / rate).mean()),
                "deadline_frac": float((r > args.deadline_fraction * 1e3 / rate).mean()),
                "deadline_ms": args.deadline_fraction * 1e3 / rate, "overruns": overruns,
                "period_jitter_ms": float(np.std(per)),
                "period_max_dev_ms": float(np.abs(per - 1e3 / rate).max())}
    return out


def rtt_stats(r_ms: np.ndarray) -> dict:
    """p50 / p99 / p99.9 / max of round-trip times given in ms."""
    if r_ms.size == 0:
        return {"rtt_p50_ms": 0.0, "rtt_p99_ms": 0.0, "rtt_p999_ms": 0.0, "rtt_max_ms": 0.0}
    p50, p99, p999 = np.percentile(r_ms, [50, 99, 99.9])
    return {"rtt_p50_ms": float(p50), "rtt_p99_ms": float(p99), "rtt_p999_ms": float(p999),
            "rtt_max_ms": float(r_ms.max())}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="bench.pingpong")
    ap.add_argument("--role", choices=("ping", "pong"), required=True)
    ap.add_argument("--id", default="pp")
    ap.add_argument("--listen", default="tcp/127.0.0.1:7460")
    ap.add_argument("--connect", action="append", default=None,
                    help="ponger endpoint(s); repeat for a fan-out (default tcp/127.0.0.1:7460)")
    ap.add_argument("--name", default="actuator",
                    help="pong: this responder's node name (its feedback key, its certificate)")
    ap.add_argument("--responders", type=int, default=1, help="ping: answers to wait for")
    ap.add_argument("--rate", type=float, default=500.0, help="Hz; 0 = back to back")
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    ap.add_argument("--spin-us", type=float, default=200.0)
    ap.add_argument("--deadline-fraction", type=float, default=0.85)
    ap.add_argument("--tls-dir", default="", help="mutual TLS + access control with the "
                    "certificates of `rths certs init DIR` (endpoints tcp/ become tls/)")
    ap.add_argument("--lowlatency", action="store_true", help="Zenoh's low-latency unicast "
                    "transport, QoS off (as the nodes' network.lowlatency)")
    args = ap.parse_args(argv)
    args.connect = args.connect or ["tcp/127.0.0.1:7460"]
    if args.role == "pong":
        pong(args)
    else:
        print(json.dumps(ping(args)), flush=True)


if __name__ == "__main__":
    sys.exit(main())
