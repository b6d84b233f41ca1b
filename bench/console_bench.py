"""Does a connected console (and Foxglove bridge) add work to the loop? ``python -m
bench.console_bench`` (also a section of ``make bench``).

1. **The run**: realtime El Centro at 500 Hz, four processes on loopback (``--insecure``),
   alternately without and with ``rths console`` + ``rths foxglove-bridge`` attached (in this
   process, each its own Zenoh session connected to every node, as a lab's would be): round
   trip p50 / p99 and deadline misses from the master's summary, pooled per setting.
2. **The put**: the master's one extra cost is that its per-step Bundle put goes to one more
   subscriber. Timed directly: a 500 Hz loop putting a 1.2 kB Bundle-sized payload (BLOCK,
   express, real-time priority, as ``rths_master.loop``) to one subscriber (the recorder's
   role), then to it and a console, alternating; p50 / p99 of the put call.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np


def _run(rate: float, duration_s: float, out_dir: Path, attach: bool, tag: str) -> dict:
    from rths.orchestrate import run_distributed, with_loopback_ports
    from rths_core.config import load_config
    from rths_master.ground import prepare_ground

    cfg = with_loopback_ports(load_config(None, [
        f"run.dt_s={1.0 / rate}", f"run.duration_s={duration_s}", "run.tail_s=0",
        "ground_motion.scale=0.2", f"run.out_dir={json.dumps(str(out_dir))}",
        f"run.name=cbench{tag}"]))
    run_id = f"cbench{tag}-{os.getpid()}"
    stop = threading.Event()
    attached: dict = {}

    def observers() -> None:
        from protocol.zenoh_transport import ZenohTransport
        from rths.console.app import Console, Source
        from rths.console.foxglove_bridge import FoxgloveBridge

        eps = list(cfg.network.endpoints.values())
        ag, _ = prepare_ground(cfg)
        src = Source(cfg, run_id, None, [k * cfg.run.dt_s for k in range(len(ag))],
                     list(map(float, ag)))
        with ZenohTransport([], eps) as tc, ZenohTransport([], eps) as tb:
            c = Console(src, tc, run_id, figures=False).start()
            b = FoxgloveBridge(tb, run_id, cfg.run.dt_s, port=0,
                               sites=tuple(cfg.site_names())).start()
            stop.wait()
            attached["rows"] = len(c.model.rows)
            attached["steps_seen"] = c.model.steps_seen
            attached["forwarded"] = b.forwarded
            b.close()
            c.close()

    th = None
    if attach:
        th = threading.Thread(target=observers, daemon=True)
        th.start()
    code, s = run_distributed(cfg, pace="realtime", quiet=True, ports="given", run_id=run_id,
                              insecure=True)
    stop.set()
    if th is not None:
        th.join(30)
    lat = s.get("latency", {})
    steps = int(s.get("steps", 0))
    return {"attached": attach, "status": s.get("status"), "steps": steps,
            "rtt_p50_ms": lat.get("rtt_p50_ms"), "rtt_p99_ms": lat.get("rtt_p99_ms"),
            "deadline_misses": lat.get("deadline_misses"),
            "miss_rate": (lat.get("deadline_misses", 0) / (2 * steps)) if steps else None,
            **({"console": attached} if attach else {})}


def _put_cost(n: int, rate: float, subscribers: int) -> dict:
    """p50/p99 of a BLOCK express put to ``subscribers`` remote subscribers at ``rate``."""
    from protocol.zenoh_transport import ZenohTransport
    from rths.orchestrate import free_ports

    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    payload = bytes(1200)
    with ZenohTransport([ep], []) as pub_t:
        subs = [ZenohTransport([], [ep]) for _ in range(subscribers)]
        try:
            chans = [s.subscribe_latest("rths/b/master/**", 8192) for s in subs]
            pub = pub_t.publisher("rths/b/master/log", block=True)
            end = time.monotonic() + 10
            while not pub.matching() and time.monotonic() < end:
                time.sleep(0.01)
            got = [0] * subscribers

            def drain(i: int) -> None:
                while True:
                    try:
                        chans[i].recv()
                        got[i] += 1
                    except Exception:
                        return

            ths = [threading.Thread(target=drain, args=(i,), daemon=True)
                   for i in range(subscribers)]
            for th in ths:
                th.start()
            time.sleep(0.3)  # every subscriber declared on the publisher's side
            dt = 1.0 / rate
            cost = np.empty(n)
            t_next = time.perf_counter()
            for k in range(n):
                t0 = time.perf_counter_ns()
                pub.put(payload)
                cost[k] = time.perf_counter_ns() - t0
                t_next += dt
                rem = t_next - time.perf_counter()
                if rem > 0:
                    time.sleep(rem)
            time.sleep(0.3)
        finally:
            for s in subs:
                s.close()
    return {"subscribers": subscribers, "puts": n, "received": got,
            "put_p50_us": float(np.percentile(cost, 50) / 1e3),
            "put_p99_us": float(np.percentile(cost, 99) / 1e3)}


def _pool(runs: list[dict]) -> dict:
    ok = [r for r in runs if r.get("rtt_p99_ms") is not None]
    return {"runs": len(runs), "status": [r["status"] for r in runs],
            "rtt_p50_ms": float(np.median([r["rtt_p50_ms"] for r in ok])) if ok else None,
            "rtt_p99_ms": float(np.median([r["rtt_p99_ms"] for r in ok])) if ok else None,
            "miss_rate": float(np.median([r["miss_rate"] for r in ok])) if ok else None}


def console_cost(duration_s: float = 10.0, reps: int = 2, rate: float = 500.0,
                 puts: int = 5000) -> dict:
    out_dir = Path("/tmp") / f"rths-console-bench-{os.getpid()}"
    runs: dict[str, list[dict]] = {"without": [], "with": []}
    for i in range(reps):  # alternate, so that the machine's load drifts on both alike
        for attach in (False, True):
            key = "with" if attach else "without"
            print(f"[console bench] run {i + 1}/{reps} {key} console + bridge "
                  f"({duration_s:g} s at {rate:g} Hz)", file=sys.stderr, flush=True)
            tag = f"{'c' if attach else 'n'}{i}"
            runs[key].append(_run(rate, duration_s, out_dir, attach, tag))
    put = {"one": [], "two": []}
    for _ in range(reps):
        put["one"].append(_put_cost(puts, rate, 1))
        put["two"].append(_put_cost(puts, rate, 2))
    w, wo = _pool(runs["with"]), _pool(runs["without"])
    ratio = (w["rtt_p99_ms"] / wo["rtt_p99_ms"]) if w["rtt_p99_ms"] and wo["rtt_p99_ms"] \
        else None
    return {"rate_hz": rate, "duration_s": duration_s, "runs": runs, "without": wo, "with": w,
            "p99_ratio": ratio, "p99_within_10pct": ratio is not None and ratio <= 1.10,
            "put": {k: {"put_p50_us": float(np.median([p["put_p50_us"] for p in v])),
                        "put_p99_us": float(np.median([p["put_p99_us"] for p in v])),
                        "received": [p["received"] for p in v]} for k, v in put.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench.console_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per run")
    ap.add_argument("--reps", type=int, default=2, help="alternations")
    ap.add_argument("--puts", type=int, default=5000)
    args = ap.parse_args(argv)
    r = console_cost(args.duration, args.reps, puts=args.puts)
    print(json.dumps(r, indent=2))
    wo, w = r["without"], r["with"]
    print(f"without console: RTT p50 {wo['rtt_p50_ms']:.3f} ms p99 {wo['rtt_p99_ms']:.3f} ms "
          f"miss rate {wo['miss_rate']:.4f}\nwith console + bridge: RTT p50 "
          f"{w['rtt_p50_ms']:.3f} ms p99 {w['rtt_p99_ms']:.3f} ms miss rate "
          f"{w['miss_rate']:.4f}\np99 ratio {r['p99_ratio']:.3f}; bundle put p50/p99 "
          f"{r['put']['one']['put_p50_us']:.1f}/{r['put']['one']['put_p99_us']:.1f} us to one "
          f"subscriber, {r['put']['two']['put_p50_us']:.1f}/{r['put']['two']['put_p99_us']:.1f}"
          f" us to two", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
