"""``rths latency``: a pre-flight check of the network between the master and its slaves.

On each slave machine, start a responder (it answers until stopped with Ctrl-C):

    rths latency --serve --listen tcp/0.0.0.0:7460 [--name actuator]

On the master machine, ping all of them at the test's rate for a while:

    rths latency --connect tcp/10.0.0.2:7460 --connect tcp/10.0.0.3:7460 --rate 500 \
        --duration 10 [--budget-ms 1.7] [--max-miss-rate 0.005]

Protocol (its own keys, nothing of a test's run is touched): the master publishes one ping per
tick on ``rths/latency/ping`` (a Target-sized payload: seq, master send time t1); every
responder answers on ``rths/latency/<name>/pong`` with a Feedback-sized payload carrying the
seq, t1, and its own receive and send times t2, t3 (its clock). The master stamps the arrival
t4, so per responder it reports the RTT (t4 - t1), the responder's processing time, one-way
estimates and the clock offset (``protocol.clock``), the RTT jitter and the misses: pings not
answered within the budget (default: the feedback window, ``deadline_fraction`` x dt).
Publishers are express / real-time priority; both sides receive from FIFO channels with a
blocking ``recv()``; the master's sends are paced on absolute ticks like the step loop.
Exit code 0 if every responder answered and its miss rate is within ``--max-miss-rate``, 3 if
the budget fails, 1 on errors (no responder answered). It also says the shortest step the
round trips measured would fit (``step_fit_ms``: the budget's fraction of that step covers all
but ``--max-miss-rate`` of them), so a failed check says what step the link needs.
"""

from __future__ import annotations

import argparse
import gc
import json
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

PING_KEY = "rths/latency/ping"
PONG_EXPR = "rths/latency/*/pong"
_PING = struct.Struct("<qq")  # seq, t1
_PONG = struct.Struct("<qqqq")  # seq, t1, t2, t3
PING_SIZE = 53  # bytes: as a Target on the wire
PONG_SIZE = 128  # as a Feedback
_WARMUP = -2
_STOP = -1


def pong_key(name: str) -> str:
    return f"rths/latency/{name}/pong"


def serve(listen: list[str], connect: list[str], name: str, *,
          stop: threading.Event | None = None) -> int:
    """Responder: answer every ping until ``stop`` is set (or the channel closes).

    Returns the number of pings answered. Runs in the calling thread; ``cmd_latency`` runs it
    off the main thread so Ctrl-C still works (a native ``recv()`` blocks signal handlers).
    """
    from protocol.transport import TransportClosed
    from protocol.zenoh_transport import ZenohTransport

    n = 0
    with ZenohTransport(listen, connect) as t:
        chan = t.subscribe(PING_KEY, capacity=1024)
        pub = t.publisher(pong_key(name), block=True)
        if stop is not None:
            threading.Thread(target=lambda: (stop.wait(), chan.close()), daemon=True).start()
        out = bytearray(PONG_SIZE)
        now = time.time_ns
        while True:
            try:
                rx = chan.recv()
            except TransportClosed:
                break
            t2 = now()
            if len(rx.payload) < _PING.size:
                continue
            seq, t1 = _PING.unpack_from(rx.payload)
            _PONG.pack_into(out, 0, seq, t1, t2, now())
            pub.put(bytes(out))
            n += 1
    return n


@dataclass
class PingResult:
    rate_hz: float
    sent: int
    budget_ms: float
    per_responder: dict[str, dict]
    send_jitter_ms: float
    ok: bool
    reason: str
    # the shortest step [ms] whose budget (the same fraction of it as this run's) the round
    # trips measured would have met within the miss rate allowed (``step_fit_ms``): worst
    # responder; inf when more pings went unanswered than that
    step_fit_ms: float = float("nan")


def step_fit_ms(rtt_ms: np.ndarray, n: int, budget_fraction: float,
                max_miss_rate: float) -> float:
    """The shortest step Δt [ms] whose budget ``budget_fraction`` Δt covers all but
    ``max_miss_rate`` of ``n`` pings, from the round trips of those answered (``rtt_ms``; the
    unanswered count as misses at any step): the ``1 - max_miss_rate`` quantile of the round
    trips over the fraction, rounded up to 0.1 ms; inf when the unanswered alone exceed it."""
    allowed = int(np.floor(max_miss_rate * n + 1e-9))
    lost = n - rtt_ms.size
    if n <= 0 or lost > allowed:
        return float("inf")
    r = np.sort(rtt_ms)
    # the largest round trip that must fit: the misses allowed beyond the lost ones are the
    # slowest answers
    q = float(r[r.size - 1 - (allowed - lost)]) if allowed - lost < r.size else 0.0
    return float(np.ceil(q / budget_fraction * 10 - 1e-9) / 10)


class _Pongs:
    """Arrival and slave times of every pong, per responder (index = seq), preallocated."""

    def __init__(self, expect: int, n: int) -> None:
        self.expect, self.n = expect, n
        self.names: dict[str, int] = {}
        self.extra: list[str] = []
        self.t_rx = np.full((expect, n), -1, dtype=np.int64)  # master receive time t4
        self.t_sl = np.zeros((2, expect, n), dtype=np.int64)  # responder's t2, t3

    def receive(self, chan) -> None:
        """Stamp pongs until the channel closes (runs in its own thread)."""
        from protocol.transport import TransportClosed

        now = time.time_ns
        while True:
            try:
                rx = chan.recv()
            except TransportClosed:
                return
            t4 = now()
            if len(rx.payload) >= _PONG.size:
                self._stamp(rx.key.split("/")[2], rx.payload, t4)

    def _stamp(self, name: str, payload: bytes, t4: int) -> None:
        i = self.names.get(name)
        if i is None:
            if len(self.names) >= self.expect:
                if name not in self.extra:
                    self.extra.append(name)
                return
            i = self.names[name] = len(self.names)
        seq, _t1, t2, t3 = _PONG.unpack_from(payload)
        if 0 <= seq < self.n:
            self.t_rx[i, seq] = t4
            self.t_sl[0, i, seq] = t2
            self.t_sl[1, i, seq] = t3


def _discover(pub, pongs: _Pongs, pad: bytes, wait_s: float) -> bool:
    """Warm-up pings until ``pongs.expect`` responders answered (False after ``wait_s``)."""
    t_end = time.monotonic() + wait_s
    while len(pongs.names) < pongs.expect:
        if time.monotonic() > t_end:
            return False
        pub.put(_PING.pack(_WARMUP, time.time_ns()) + pad)
        time.sleep(0.02)
    return True


def _paced_pings(put, t_tx: np.ndarray, dt_ns: int, pad: bytes, spin_s: float) -> None:
    """One ping per absolute tick (sleep, then spin the last ``spin_s``), GC off meanwhile."""
    now, mono, sleep = time.time_ns, time.monotonic_ns, time.sleep
    spin_ns = int(spin_s * 1e9)
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        t_tick = mono()
        for seq in range(t_tx.size):
            t1 = now()
            t_tx[seq] = t1
            put(_PING.pack(seq, t1) + pad)
            t_tick += dt_ns
            t_m = mono()
            if t_m - t_tick > dt_ns:
                t_tick = t_m  # re-anchor after an overrun, as the master does
            rem = t_tick - mono()
            if rem > spin_ns:
                sleep((rem - spin_ns) * 1e-9)
            while mono() < t_tick:
                pass
    finally:
        gc.enable()
        gc.unfreeze()


def _result(pongs: _Pongs, t_tx: np.ndarray, rate_hz: float, dt_ns: int, budget_ms: float,
            max_miss_rate: float) -> PingResult:
    """Per responder: RTT, one-way estimates, clock offset, losses and misses; the verdict."""
    from protocol.clock import exchange_stats

    n = t_tx.size
    fraction = budget_ms / (dt_ns * 1e-6)  # the budget as a fraction of the step
    per: dict[str, dict] = {}
    worst = 0.0
    for name, i in sorted(pongs.names.items(), key=lambda kv: kv[1]):
        t_rx = pongs.t_rx[i]
        got = t_rx >= 0
        rtt = (t_rx - t_tx) * 1e-6
        miss = int((~got).sum() + (rtt[got] > budget_ms).sum())
        s = exchange_stats(t_tx[got], pongs.t_sl[0, i][got], pongs.t_sl[1, i][got], t_rx[got])
        s |= {"lost": int((~got).sum()), "misses": miss, "miss_rate": miss / n,
              "rtt_jitter_ms": float(np.std(rtt[got])) if got.any() else 0.0}
        s["step_fit_ms"] = step_fit_ms(rtt[got], n, fraction, max_miss_rate)
        per[name] = s
        worst = max(worst, miss / n)
    send_jitter = float(np.std(np.diff(t_tx) * 1e-6 - dt_ns * 1e-6)) if n > 2 else 0.0
    ok = worst <= max_miss_rate
    fit = max((s["step_fit_ms"] for s in per.values()), default=float("nan"))
    reason = (f"worst miss rate {worst * 100:.3f} % {'<=' if ok else '>'} "
              f"{max_miss_rate * 100:.3f} % allowed (budget {budget_ms:.3f} ms)")
    if not ok and np.isfinite(fit):
        reason += (f"; these round trips fit a step of {fit:.1f} ms or longer (its budget "
                   f"{fraction:.2f} x dt; measure again at that rate, which "
                   "loads the link less), or a delay-tolerant coupling (docs/distributed.md)")
    elif not ok:
        reason += ("; more pings went unanswered than allowed: no step fits this link as it "
                   "was (a lossy or cut link: check it, or use a delay-tolerant coupling)")
    if pongs.extra:
        reason += f"; ignored unexpected responders {', '.join(pongs.extra)}"
    return PingResult(rate_hz, n, budget_ms, per, send_jitter, ok, reason, fit)


def ping(connect: list[str], listen: list[str], *, rate_hz: float = 500.0,
         duration_s: float = 10.0, budget_ms: float | None = None, expect: int = 1,
         max_miss_rate: float = 0.005, spin_s: float = 0.0002,
         wait_s: float = 10.0) -> PingResult:
    """Ping ``expect`` responders at ``rate_hz`` for ``duration_s``; statistics per responder.

    A receiver thread stamps every pong into arrays preallocated per responder (index = seq);
    the pacing thread only sends, so a lost or late pong never stalls the schedule. A ping
    counts as a miss for a responder when its pong is missing or its RTT exceeds the budget.
    """
    from protocol.zenoh_transport import ZenohTransport

    dt_ns = int(round(1e9 / rate_hz))
    budget_ms = budget_ms if budget_ms is not None else 0.85 * dt_ns * 1e-6
    pongs = _Pongs(expect, max(1, int(duration_s * rate_hz)))
    t_tx = np.zeros(pongs.n, dtype=np.int64)
    pad = bytes(PING_SIZE - _PING.size)
    with ZenohTransport(listen, connect) as t:
        chan = t.subscribe(PONG_EXPR, capacity=4096)
        pub = t.publisher(PING_KEY, block=True)
        rx_thread = threading.Thread(target=pongs.receive, args=(chan,), name="latency-rx",
                                     daemon=True)
        rx_thread.start()
        if not _discover(pub, pongs, pad, wait_s):
            chan.close()
            found = ", ".join(sorted(pongs.names)) or "none"
            return PingResult(rate_hz, 0, budget_ms, {}, 0.0, False,
                              f"{len(pongs.names)} of {expect} responders answered within "
                              f"{wait_s:.0f} s ({found}); is `rths latency --serve` running "
                              f"there and are the endpoints {connect} reachable?")
        time.sleep(0.2)
        _paced_pings(pub.put, t_tx, dt_ns, pad, spin_s)
        time.sleep(max(0.2, 3 * budget_ms * 1e-3))  # let the last pongs arrive
        chan.close()
        rx_thread.join(2)
    return _result(pongs, t_tx, rate_hz, dt_ns, budget_ms, max_miss_rate)


def format_result(r: PingResult) -> str:
    lines = [f"rths latency: {r.sent} pings at {r.rate_hz:g} Hz, budget {r.budget_ms:.3f} ms, "
             f"send-period jitter {r.send_jitter_ms:.3f} ms",
             f"{'responder':<14}{'p50':>8}{'p99':>8}{'p99.9':>8}{'max':>9}{'jitter':>8}"
             f"{'proc p50':>9}{'up p50':>8}{'down p50':>9}{'offset':>10}{'misses':>14}"]
    for name, s in r.per_responder.items():
        lines.append(
            f"{name:<14}{s['rtt_p50_ms']:8.3f}{s['rtt_p99_ms']:8.3f}{s['rtt_p999_ms']:8.3f}"
            f"{s['rtt_max_ms']:9.3f}{s['rtt_jitter_ms']:8.3f}{s['processing_p50_ms']:9.3f}"
            f"{s['one_way_up_p50_ms']:8.3f}{s['one_way_down_p50_ms']:9.3f}"
            f"{s['clock_offset_ms']:10.3f}{s['misses']:>7} {s['miss_rate'] * 100:5.2f}%")
    lines.append("(all times in ms; offset = responder clock minus master clock)")
    if r.per_responder:
        fit = r.step_fit_ms
        lines.append(f"shortest step these round trips fit: {fit:.1f} ms" if np.isfinite(fit)
                     else "shortest step these round trips fit: none (too many unanswered)")
    lines.append(("PASS: " if r.ok else "FAIL: ") + r.reason)
    return "\n".join(lines)


def cmd_latency(args: argparse.Namespace) -> int:
    if args.serve:
        from rths_core.process import run_with_signals
        stop = threading.Event()
        name = args.name or socket.gethostname().split(".")[0]
        listen = args.listen or ["tcp/0.0.0.0:7460"]
        print(f"rths latency: responder {name!r} listening on {', '.join(listen)}; Ctrl-C stops",
              file=sys.stderr, flush=True)
        n = run_with_signals(lambda: serve(listen, args.connect, name, stop=stop),
                             lambda sig: stop.set())
        print(f"rths latency: answered {n} pings", file=sys.stderr)
        return 0
    if not args.connect:
        print("rths latency: give --connect ENDPOINT (one per responder) or --serve",
              file=sys.stderr)
        return 1
    r = ping(args.connect, args.listen, rate_hz=args.rate, duration_s=args.duration,
             budget_ms=args.budget_ms, expect=args.expect or len(args.connect),
             max_miss_rate=args.max_miss_rate, wait_s=args.wait)
    if args.json:
        def fit(ms: float) -> float | None:
            return ms if np.isfinite(ms) else None  # JSON has no inf: no step fits

        print(json.dumps({"rate_hz": r.rate_hz, "sent": r.sent, "budget_ms": r.budget_ms,
                          "send_jitter_ms": r.send_jitter_ms, "ok": r.ok, "reason": r.reason,
                          "step_fit_ms": fit(r.step_fit_ms),
                          "per_responder": {k: v | {"step_fit_ms": fit(v["step_fit_ms"])}
                                            for k, v in r.per_responder.items()}}, indent=2))
    else:
        print(format_result(r))
    if not r.per_responder:
        return 1
    return 0 if r.ok else 3


def add_latency_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``rths latency`` to the ``rths`` command line (``build_parser`` calls this)."""
    p = subparsers.add_parser(
        "latency", help="pre-flight ping-pong between the master and the slave machines",
        description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--serve", action="store_true", help="run a responder (on a slave machine)")
    p.add_argument("--name", help="responder name (default: host name)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/10.0.0.2:7460 (repeat per responder)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (responder default tcp/0.0.0.0:7460)")
    p.add_argument("--rate", type=float, default=500.0, help="ping rate = step rate [Hz]")
    p.add_argument("--duration", type=float, default=10.0, help="[s]")
    p.add_argument("--budget-ms", type=float,
                   help="answer within this [ms] (default 0.85 / rate, the feedback window)")
    p.add_argument("--max-miss-rate", type=float, default=0.005,
                   help="largest acceptable fraction of pings missing their budget")
    p.add_argument("--expect", type=int, help="responders to wait for (default: --connect count)")
    p.add_argument("--wait", type=float, default=10.0, metavar="S",
                   help="give up if the responders have not all answered within S seconds "
                        "(default 10)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(fn=cmd_latency)
    return p
