"""A userspace TCP proxy that delays every byte by a one-way delay with jitter (this kernel
has no netem): a lab's link to the router in the multi-host test.

Each direction of each connection is a reader thread that stamps every chunk it receives
with a due time ``t_rx + delay + U(-jitter, +jitter)`` (never earlier than the chunk before:
a TCP stream is not reordered) and a writer thread that sends it when due (a sleep; no spin,
two shared cores). TCP_NODELAY on both sides, so Zenoh's small frames are not coalesced.

    python tests/tools/delay_proxy.py --listen 127.0.0.1:7447 --to 10.0.0.1:7447 \
        --delay-ms 0.5 --jitter-ms 0.1

Runs until SIGINT/SIGTERM; prints the delays it applied (chunks, mean, min, max) on exit.
"""

from __future__ import annotations

import argparse
import collections
import random
import signal
import socket
import sys
import threading
import time


class _Pipe:
    """One direction: src -> dst, each chunk delayed."""

    def __init__(self, src: socket.socket, dst: socket.socket, delay_s: float, jitter_s: float,
                 rng: random.Random, stats: list) -> None:
        self.src, self.dst = src, dst
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.rng = rng
        self.stats = stats  # applied delays [s]
        self.q: collections.deque = collections.deque()
        self.cond = threading.Condition()
        self.eof = False

    def start(self) -> None:
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._write, daemon=True).start()

    def _read(self) -> None:
        last_due = 0.0
        while True:
            try:
                data = self.src.recv(65536)
            except OSError:
                data = b""
            t = time.monotonic()
            with self.cond:
                if not data:
                    self.eof = True
                    self.cond.notify()
                    return
                due = max(t + self.delay_s + self.rng.uniform(-self.jitter_s, self.jitter_s),
                          last_due)
                last_due = due
                self.q.append((due, t, data))
                self.cond.notify()

    def _write(self) -> None:
        while True:
            with self.cond:
                while not self.q and not self.eof:
                    self.cond.wait()
                if not self.q:
                    break
                due, t_rx, data = self.q.popleft()
            rem = due - time.monotonic()
            if rem > 0:
                time.sleep(rem)
            try:
                self.dst.sendall(data)
            except OSError:
                break
            self.stats.append(time.monotonic() - t_rx)
        for s in (self.dst, self.src):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class DelayProxy:
    """Accepts on ``listen`` and forwards each connection to ``target``, both ways delayed."""

    def __init__(self, listen: tuple[str, int], target: tuple[str, int], delay_s: float,
                 jitter_s: float, seed: int = 0) -> None:
        if not 0 <= jitter_s <= delay_s:
            raise ValueError("need 0 <= jitter <= delay")
        self.target = target
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.rng = random.Random(seed)
        self.delays: list[float] = []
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
            for a, b in ((client, upstream), (upstream, client)):
                _Pipe(a, b, self.delay_s, self.jitter_s, self.rng, self.delays).start()

    def close(self) -> None:
        self.srv.close()

    def report(self) -> str:
        d = self.delays
        if not d:
            return "delay proxy: no data"
        return (f"delay proxy: {len(d)} chunks, applied delay mean {sum(d) / len(d) * 1e3:.3f} "
                f"ms, min {min(d) * 1e3:.3f} ms, max {max(d) * 1e3:.3f} ms")


def _addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--listen", required=True, type=_addr, metavar="HOST:PORT")
    ap.add_argument("--to", required=True, type=_addr, metavar="HOST:PORT")
    ap.add_argument("--delay-ms", type=float, default=0.5, help="one-way delay [ms]")
    ap.add_argument("--jitter-ms", type=float, default=0.1, help="uniform +- jitter [ms]")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    proxy = DelayProxy(a.listen, a.to, a.delay_ms * 1e-3, a.jitter_ms * 1e-3, a.seed)
    done = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: done.set())
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    print(f"delay proxy {a.listen} -> {a.to}: {a.delay_ms} +- {a.jitter_ms} ms", flush=True)
    done.wait()
    proxy.close()
    print(proxy.report(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
