"""The userspace delay proxy of the multi-host tests (tests/tools/delay_proxy.py) on loopback:
its delay, +-20 % jitter and loss (a retransmission: the chunk and the stream behind it later),
seeded."""

import random
import socket
import struct
import threading
import time

import pytest
from tools.delay_proxy import DelayProxy

DELAY_S, FRAC, LOSS = 0.020, 0.2, 0.05
N = 300


def _sink(srv: socket.socket, n: int, got: dict, done: threading.Event) -> None:
    conn, _ = srv.accept()
    buf = b""
    while len(got) < n:
        data = conn.recv(65536)
        if not data:
            break
        t = time.monotonic()
        buf += data
        while len(buf) >= 12:
            seq, _t = struct.unpack("<Id", buf[:12])
            buf = buf[12:]
            got[seq] = t
    conn.close()
    done.set()


def test_proxy_delays_jitters_and_loses_by_retransmission():
    srv = socket.create_server(("127.0.0.1", 0))
    got: dict[int, float] = {}
    done = threading.Event()
    threading.Thread(target=_sink, args=(srv, N, got, done), daemon=True).start()
    proxy = DelayProxy(("127.0.0.1", 0), srv.getsockname()[:2], DELAY_S, FRAC * DELAY_S,
                       seed=7, loss=LOSS)
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    sent = {}
    try:
        c = socket.create_connection(proxy.address, timeout=5)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for seq in range(N):
            sent[seq] = time.monotonic()
            c.sendall(struct.pack("<Id", seq, sent[seq]))
            time.sleep(0.002)
        assert done.wait(30), f"{len(got)} of {N} arrived"
        c.close()
    finally:
        proxy.close()
        srv.close()
    one_way = [got[s] - sent[s] for s in range(N)]
    pipe = proxy.pipes[0]  # client -> upstream
    assert proxy.penalty_s == pytest.approx(2 * DELAY_S)  # default: one round trip
    # every chunk at least the fastest delay; the jitter's span is used
    assert min(one_way) >= DELAY_S * (1 - FRAC) - 1e-4
    jit = [d for d in pipe.planned if d < DELAY_S * 2]
    assert min(jit) < DELAY_S * (1 - 0.8 * FRAC) and max(jit) > DELAY_S * (1 + 0.8 * FRAC)
    assert all(DELAY_S * (1 - FRAC) <= d <= DELAY_S * (1 + FRAC) for d in jit)
    # losses: retransmitted one round trip later, so some messages take > delay + penalty/2
    lost = len(proxy.losses)
    assert 2 <= lost <= 40, lost  # binomial(~300, 0.05)
    assert max(one_way) > DELAY_S * (1 - FRAC) + proxy.penalty_s
    assert sum(d > DELAY_S * 2 for d in pipe.planned) == lost
    # seeded: the draws are the generator's of (seed, connection 0, direction 0)
    rng = random.Random("7:0:0")
    for d in pipe.planned:
        want = DELAY_S + rng.uniform(-FRAC * DELAY_S, FRAC * DELAY_S)
        if rng.random() < LOSS:
            want += proxy.penalty_s
        assert d == pytest.approx(want, abs=1e-12)
    assert "lost (retransmitted 40.000 ms later)" in proxy.report()


def test_proxy_rejects_bad_options():
    with pytest.raises(ValueError, match="loss"):
        DelayProxy(("127.0.0.1", 0), ("127.0.0.1", 9), 0.01, 0.0, loss=1.5)
    with pytest.raises(ValueError, match="jitter"):
        DelayProxy(("127.0.0.1", 0), ("127.0.0.1", 9), 0.01, 0.02)


def test_proxy_cut_holds_everything_then_delivers_it():
    srv = socket.create_server(("127.0.0.1", 0))
    got: dict[int, float] = {}
    done = threading.Event()
    threading.Thread(target=_sink, args=(srv, 40, got, done), daemon=True).start()
    proxy = DelayProxy(("127.0.0.1", 0), srv.getsockname()[:2], 0.005, 0.0)
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    try:
        c = socket.create_connection(proxy.address, timeout=5)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sent = {}
        for seq in range(40):
            if seq == 10:
                proxy.cut(0.3)
            sent[seq] = time.monotonic()
            c.sendall(struct.pack("<Id", seq, sent[seq]))
            time.sleep(0.002)
        assert done.wait(10), len(got)
        c.close()
    finally:
        proxy.close()
        srv.close()
    assert all(got[s] - sent[s] < 0.1 for s in range(8))  # before the cut
    t_back = sent[10] + 0.3
    assert all(got[s] >= t_back - 1e-3 for s in range(10, 40))  # held until it was back
    assert sorted(got, key=got.get) == list(range(40))  # in order
