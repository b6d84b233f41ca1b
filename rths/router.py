"""``rths router``: a Zenoh router between labs.

Nodes with ``[network] mode = "client"`` connect to it (``connect = ["tcp/router:7447"]``) and
listen on nothing, so a lab behind NAT needs only an outgoing TCP connection; the router
forwards every put, query and liveliness token and holds no state of a test. Peer mode (one
LAN, every node reachable by every other) needs no router and saves its hop. A router without
TLS is refused unless ``--insecure`` (on loopback too).

TLS through a router: ``--tls-dir DIR`` (the lab's ``rths certs`` folder, with a ``router``
certificate: ``rths certs add DIR router``) makes every link mutual TLS and puts the access
control on the router, the one peer that sees every client's certificate; ``--nodes`` names
the nodes it admits (master, the sites, recorder; default the paper's four). Clients with
``[network.security] tls_dir`` connect by mutual TLS (``protocol.zenoh_transport.
open_network``).

Like the nodes (``[network] lowlatency``, default true), the router runs Zenoh's low-latency
unicast transport; ``--no-lowlatency`` keeps Zenoh's default one (its priority lanes). A link
to a client of the other kind falls back to the default transport and still carries
everything (``tests/test_router_lowlatency.py``). Measured on loopback, 2,000 round trips of
60 / 120 bytes between two clients through the router, one run each on a busy machine: 356 us
each with the default transport everywhere, 204 us with the clients' low-latency transport
only, 188 us with the router's too.
"""

from __future__ import annotations

import ipaddress
import threading

from protocol.zenoh_transport import Router
from rths_core.config import ConfigError
from rths_core.events import EventLog
from rths_core.process import signals_noted


def is_loopback(endpoint: str) -> bool:
    """True for ``proto/127.x.y.z:port``, ``proto/localhost:port``, ``proto/[::1]:port``."""
    _, _, addr = endpoint.partition("/")
    host = addr.rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def run_router(listen: list[str], connect: list[str], *, insecure: bool = False,
               log_format: str = "text", tls_dir: str = "",
               nodes: list[str] | None = None, lowlatency: bool = True) -> int:
    """Run until SIGINT/SIGTERM (exit 0); 1 on a bad endpoint or a refused listen."""

    events = EventLog("router", log_format)  # type: ignore[arg-type]
    listen = listen or ["tcp/127.0.0.1:7447"]
    for ep in (*listen, *connect):
        if "/" not in ep or ":" not in ep.partition("/")[2]:
            raise ConfigError(f"router: endpoint {ep!r} is not of the form proto/host:port")
    if not tls_dir and not insecure:
        raise ConfigError(f"router: listening on {', '.join(listen)} without TLS would let "
                          f"anyone who reaches it (on loopback: any local user) into the test; "
                          f"use --tls-dir DIR (rths certs), or --insecure on a closed network")
    try:
        router = Router(listen, connect, tls_dir=tls_dir,
                        nodes=nodes or ["master", "actuator", "table", "recorder"],
                        lowlatency=lowlatency)
    except Exception as exc:
        raise ConfigError(f"router: cannot listen on {listen}: {exc}") from None
    done = threading.Event()

    def on_signal(name: str) -> None:
        events.event("signal", signal=name)
        done.set()

    with signals_noted(on_signal):
        try:
            events.event("router_up", f"Zenoh router {router.zid()} listening on "
                         f"{', '.join(listen)}"
                         + (" (low-latency transport)" if lowlatency else ""),
                         zid=router.zid(), listen=listen, connect=connect,
                         lowlatency=lowlatency)
            while not done.wait(0.5):
                pass
        finally:
            router.close()
    events.event("stopped")
    return 0
