"""Labs behind a router, securely: `rths router --tls-dir` takes mutual TLS from every client
and holds the access control (the one peer that sees every client's certificate). A client
with the master's certificate moves the actuator's target stream; a CA-signed certificate of
another name connects and changes nothing; no certificate, no connection."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.access_control import SecurityError
from protocol.zenoh_transport import RouterUnreachable, ZenohTransport, open_network
from rths.certs import init_lab, make_node_cert
from rths.orchestrate import free_ports
from rths_core.config.network import NetworkConfig, SecurityConfig

ROOT = Path(__file__).resolve().parent.parent
# client mode listens on nothing: the endpoints only name the nodes
NODES = {n: "tcp/127.0.0.1:1" for n in ("master", "actuator", "table", "recorder")}


def _net(ep: str, tls_dir: str) -> NetworkConfig:
    return NetworkConfig(mode="client", connect=[ep], endpoints=NODES,
                         security=SecurityConfig(tls_dir=tls_dir))


@pytest.fixture
def router(tmp_path):
    certs = tmp_path / "certs"
    init_lab(certs)
    make_node_cert(certs, "router")
    make_node_cert(certs, "rogue")
    ep = f"tls/127.0.0.1:{free_ports(1)[0]}"
    p = subprocess.Popen([sys.executable, "-m", "rths.cli", "router", "--listen", ep,
                          "--tls-dir", str(certs)], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stderr is not None
        line = p.stderr.readline()  # the router is up (and handles signals) once it says so
        assert "listening on " + ep in line, line
        yield ep, str(certs)
    finally:
        p.terminate()
        assert p.wait(20) == 0  # SIGTERM: a clean exit


def test_only_the_master_moves_a_slave_through_a_secure_router(router):
    ep, certs = router
    act = open_network("actuator", _net(ep, certs), wait_s=20)
    master = open_network("master", _net(ep, certs), wait_s=20)
    rogue = open_network("rogue", _net(ep, certs), wait_s=20)
    try:
        ch = act.subscribe("rths/x/actuator/target", capacity=100)
        pm = master.publisher("rths/x/actuator/target")
        pr = rogue.publisher("rths/x/actuator/target")
        t_end = time.monotonic() + 10
        got: list[bytes] = []
        while time.monotonic() < t_end and not any(g.startswith(b"m") for g in got):
            pm.put(b"m")
            pr.put(b"r")
            time.sleep(0.05)
            while (rx := ch.try_recv()) is not None:
                got.append(rx.payload)
        # the canary of the rogue's own link: its session is up to the router, so the puts
        # below go out over it (the router's access control is what drops them)
        assert list(rogue.session.info.routers_zid()), "the rogue never reached the router"
        for _ in range(20):  # the rogue keeps trying after the master got through
            pr.put(b"r")
            time.sleep(0.01)
        time.sleep(0.5)
        while (rx := ch.try_recv()) is not None:
            got.append(rx.payload)
        assert b"m" in got  # the master's targets arrive
        assert b"r" not in got  # another name's certificate changes nothing
    finally:
        for t in (act, master, rogue):
            t.close()


def test_no_certificate_no_connection(router):
    ep, _ = router
    with pytest.raises((SecurityError, RouterUnreachable)):
        ZenohTransport([], [ep.replace("tls/", "tcp/")], mode="client").close()
