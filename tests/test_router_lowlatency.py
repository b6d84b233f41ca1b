"""``rths router`` runs Zenoh's low-latency transport by default, as the nodes do
(``[network] lowlatency``); ``--no-lowlatency`` keeps Zenoh's default one. Through a real
router process on loopback, two client sessions exchange every message both ways whatever
the mix of transports (a link to a client of the other kind falls back to the default)."""

from __future__ import annotations

import time

import pytest
import zenoh
from harness import RTHS, NodeProcs

from protocol.zenoh_transport import Router, is_lowlatency, zenoh_config
from rths.orchestrate import free_ports

N = 500  # round trips per case


def test_the_router_config_follows_its_lowlatency_flag():
    port, = free_ports(1)
    for low in (True, False):
        r = Router([f"tcp/127.0.0.1:{port}"], lowlatency=low)
        try:
            assert is_lowlatency(r.conf) is low
        finally:
            r.session.close()


def _client(ep: str, low: bool) -> zenoh.Session:
    return zenoh.open(zenoh_config([], [ep], mode="client", lowlatency=low))


def _round_trips(ep: str, a_low: bool, b_low: bool) -> tuple[int, float]:
    """``N`` request/answer round trips between two clients of the router at ``ep``: how
    many came back, and the mean time of one [us]."""
    t_end = time.monotonic() + 30
    while True:  # the router process may still be starting
        try:
            a, b = _client(ep, a_low), _client(ep, b_low)
            break
        except zenoh.ZError:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.2)
    try:
        sa = a.declare_subscriber("rl/a", zenoh.handlers.FifoChannel(64))
        sb = b.declare_subscriber("rl/b", zenoh.handlers.FifoChannel(64))
        pa, pb = a.declare_publisher("rl/b"), b.declare_publisher("rl/a")
        # the canary: the first request gets through once both subscriptions are routed
        t_end = time.monotonic() + 20
        while sb.try_recv() is None:
            assert time.monotonic() < t_end, "no message through the router"
            pa.put(b"warm")
            time.sleep(0.05)
        time.sleep(0.2)
        while sb.try_recv() is not None or sa.try_recv() is not None:
            pass
        back = 0
        t0 = time.perf_counter()
        for i in range(N):
            pa.put(i.to_bytes(4, "little") + bytes(60))
            q = sb.recv().payload.to_bytes()
            pb.put(q[:4] + bytes(120))
            if int.from_bytes(sa.recv().payload.to_bytes()[:4], "little") == i:
                back += 1
        return back, (time.perf_counter() - t0) / N * 1e6
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("router_low", [True, False], ids=["router default", "--no-lowlatency"])
def test_clients_of_either_transport_exchange_everything_through_the_router(tmp_path,
                                                                            router_low):
    port, = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    p = NodeProcs(tmp_path)
    try:
        p.start("router", [*RTHS, "router", "--listen", ep, "--insecure",
                           *([] if router_low else ["--no-lowlatency"])])
        for a_low, b_low in ((True, True), (False, True), (False, False)):
            back, us = _round_trips(ep, a_low, b_low)
            print(f"router lowlatency={router_low}, clients {a_low}/{b_low}: "
                  f"{back} of {N} round trips, {us:.0f} us each")
            assert back == N
        assert p.terminate("router", 15) == 0, p.log("router")
        log = p.log("router")
        assert ("low-latency transport" in log) is router_low, log
    finally:
        p.close()
