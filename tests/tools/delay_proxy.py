"""A userspace TCP proxy that delays every byte by a one-way delay with jitter (this kernel
has no netem): a lab's link to the router in the multi-host test.

Each connection is one thread: a ``select`` on both of its sockets, which stamps every chunk
received with a due time ``t_rx + delay + U(-jitter, +jitter)`` (never earlier than the chunk
before: a TCP stream is not reordered) and sends it when due, the next due time being the
select's timeout (no spin, two shared cores; the thread's timer slack at 1 ns). TCP_NODELAY
on both sides, so Zenoh's small frames are not coalesced. (A reader and a writer thread per
direction, woken by a condition and sleeping to the due time, overshot 0.25 ms by 0.3 ms on
average here: a thread hop and a sleep's slack per chunk.)

Jitter is ``--jitter-ms`` or ``--jitter-frac`` of the delay (0.2: +-20 %). ``--loss P`` loses
a chunk with probability P the way TCP sees it: the segment is retransmitted, so the chunk
arrives ``--loss-penalty-ms`` later (default: one round trip, 2 x delay, a fast retransmit)
and the stream behind it waits (head-of-line blocking); a dropped byte would break the
stream. Each direction draws from its own generator seeded by ``--seed``, the connection's
index and the direction, so a run's delays are reproducible.

    python tests/tools/delay_proxy.py --listen 127.0.0.1:7447 --to 10.0.0.1:7447 \
        --delay-ms 25 --jitter-frac 0.2 --loss 0.001 --seed 1

SIGUSR1 cuts the link for ``--cut-s`` (1 s): nothing goes through, what is sent meanwhile is
held and delivered when it is back (a TCP link through a dead router for a while). Runs until
SIGINT/SIGTERM; prints the delays it applied (chunks, mean, min, max, losses) on exit.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import random
import select
import signal
import socket
import sys
import threading
import time

_PR_SET_TIMERSLACK = 29  # linux/prctl.h


def _fine_timer_slack() -> None:
    """This thread's timer slack to 1 ns (Linux; 50 us by default), so its timed waits wake
    when due rather than up to 50 us later. Best effort: elsewhere a no-op."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class _Pipe:
    """One direction, src -> dst: each chunk received is queued with its due time and sent
    when due (by its connection's thread, ``_Connection``)."""

    def __init__(self, src: socket.socket, dst: socket.socket, delay_s: float, jitter_s: float,
                 rng: random.Random, stats: list, loss: float = 0.0, penalty_s: float = 0.0,
                 losses: list | None = None, cut: list | None = None) -> None:
        self.src, self.dst = src, dst
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.rng = rng
        self.stats = stats  # applied delays [s]
        self.loss, self.penalty_s = loss, penalty_s
        self.losses = losses if losses is not None else []  # t_rx of each lost chunk
        self.planned: list[float] = []  # per chunk, the delay drawn (jitter + any loss) [s]
        self.cut = cut if cut is not None else [0.0]  # [monotonic time the link is back]
        self.q: collections.deque = collections.deque()  # (due, t_rx, data)
        self.last_due = 0.0
        self.eof = False

    def take(self, data: bytes, t: float) -> None:
        """Queue ``data`` received at ``t`` (monotonic, s): due ``t + delay + U(-jitter,
        +jitter)`` (+ the penalty of a loss), never before the chunk ahead of it."""
        d = self.delay_s + self.rng.uniform(-self.jitter_s, self.jitter_s)
        if self.loss and self.rng.random() < self.loss:
            d += self.penalty_s  # retransmitted; the stream behind it waits
            self.losses.append(t)
        self.planned.append(d)
        self.last_due = due = max(t + d, self.last_due)
        self.q.append((due, t, data))

    def next_due(self) -> float | None:
        """When the head chunk may go (monotonic, s): its due time, or the cut's end."""
        return max(self.q[0][0], self.cut[0]) if self.q else None

    def send_due(self) -> None:
        """Send every chunk due by now (OSError when dst is gone)."""
        q, mono = self.q, time.monotonic
        while (due := self.next_due()) is not None and due <= mono():
            _, t_rx, data = q.popleft()
            self.dst.sendall(data)
            self.stats.append(mono() - t_rx)


class _Connection:
    """Both directions of one proxied connection in one thread: a ``select`` on both sockets
    with the next due chunk as its timeout (microseconds; no second thread to wake, no sleep
    granularity of its own). Ends when a side closes and what it sent has been delivered."""

    def __init__(self, up: _Pipe, down: _Pipe) -> None:
        self.pipes = (up, down)

    def start(self) -> None:
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        _fine_timer_slack()
        pipes, mono = self.pipes, time.monotonic
        by_src = {p.src: p for p in pipes}
        try:
            while True:
                open_src = [p.src for p in pipes if not p.eof]
                dues = [d for p in pipes if (d := p.next_due()) is not None]
                if not dues and len(open_src) < 2:
                    return  # a side closed and everything it sent is delivered
                timeout = max(0.0, min(dues) - mono()) if dues else None
                ready = select.select(open_src, [], [], timeout)[0] if open_src else (
                    time.sleep(timeout) or [])
                for src in ready:
                    pipe = by_src[src]
                    try:
                        data = src.recv(65536)
                    except OSError:
                        data = b""
                    if data:
                        pipe.take(data, mono())
                    else:
                        pipe.eof = True
                for p in pipes:
                    p.send_due()
        except OSError:
            pass
        finally:
            for s in by_src:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


class DelayProxy:
    """Accepts on ``listen`` and forwards each connection to ``target``, both ways delayed."""

    def __init__(self, listen: tuple[str, int], target: tuple[str, int], delay_s: float,
                 jitter_s: float, seed: int = 0, loss: float = 0.0,
                 loss_penalty_s: float | None = None) -> None:
        if not 0 <= jitter_s <= delay_s:
            raise ValueError("need 0 <= jitter <= delay")
        if not 0 <= loss < 1:
            raise ValueError("need 0 <= loss < 1")
        self.target = target
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.seed = seed
        self.loss = loss
        self.penalty_s = 2 * delay_s if loss_penalty_s is None else loss_penalty_s
        if self.penalty_s < 0:
            raise ValueError("need loss penalty >= 0")
        self.connections = 0
        self.cut_until = [0.0]  # monotonic time a cut ends (shared by every pipe)
        self.pipes: list[_Pipe] = []  # (client -> upstream, upstream -> client) per connection
        self.delays: list[float] = []
        self.losses: list[float] = []
        self.srv = socket.create_server(listen, reuse_port=False)
        self.address = self.srv.getsockname()[:2]

    def serve_forever(self) -> None:
        while True:
            try:
                client, _ = self.srv.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(self.target, timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            for s in (client, upstream):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            n = self.connections
            self.connections += 1
            pair = []
            for direction, (a, b) in enumerate(((client, upstream), (upstream, client))):
                rng = random.Random(f"{self.seed}:{n}:{direction}")
                pair.append(_Pipe(a, b, self.delay_s, self.jitter_s, rng, self.delays,
                                  self.loss, self.penalty_s, self.losses, self.cut_until))
            self.pipes.extend(pair)
            _Connection(*pair).start()

    def cut(self, duration_s: float) -> None:
        """Cut the link for ``duration_s``: nothing goes through (TCP keeps it, delivered when
        the link is back)."""
        self.cut_until[0] = time.monotonic() + duration_s

    def close(self) -> None:
        self.srv.close()

    def report(self) -> str:
        d = self.delays
        if not d:
            return "delay proxy: no data"
        return (f"delay proxy: {len(d)} chunks, applied delay mean {sum(d) / len(d) * 1e3:.3f} "
                f"ms, min {min(d) * 1e3:.3f} ms, max {max(d) * 1e3:.3f} ms, "
                f"{len(self.losses)} lost (retransmitted {self.penalty_s * 1e3:.3f} ms later)")


def _addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--listen", required=True, type=_addr, metavar="HOST:PORT")
    ap.add_argument("--to", required=True, type=_addr, metavar="HOST:PORT")
    ap.add_argument("--delay-ms", type=float, default=0.5, help="one-way delay [ms]")
    j = ap.add_mutually_exclusive_group()
    j.add_argument("--jitter-ms", type=float, default=0.1, help="uniform +- jitter [ms]")
    j.add_argument("--jitter-frac", type=float, help="uniform +- jitter, a fraction of the delay")
    ap.add_argument("--loss", type=float, default=0.0,
                    help="probability a chunk is lost (retransmitted, see --loss-penalty-ms)")
    ap.add_argument("--loss-penalty-ms", type=float,
                    help="extra delay of a lost chunk [ms] (default: 2 x --delay-ms)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cut-s", type=float, default=1.0,
                    help="SIGUSR1 cuts the link for this long [s] (held, then delivered)")
    a = ap.parse_args(argv)
    jitter_ms = a.jitter_ms if a.jitter_frac is None else a.jitter_frac * a.delay_ms
    try:
        proxy = DelayProxy(a.listen, a.to, a.delay_ms * 1e-3, jitter_ms * 1e-3, a.seed,
                           a.loss, None if a.loss_penalty_ms is None else a.loss_penalty_ms * 1e-3)
    except ValueError as exc:
        ap.error(str(exc))
    done = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: done.set())
    signal.signal(signal.SIGUSR1, lambda *_: proxy.cut(a.cut_s))
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    print(f"delay proxy {a.listen} -> {a.to}: {a.delay_ms} +- {jitter_ms:g} ms, loss {a.loss:g}",
          flush=True)
    done.wait()
    proxy.close()
    print(proxy.report(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
