"""``insecure_nodes`` by what the master's transport knows of each node's link (real Zenoh on
loopback): a node that says it is secure over a plain TCP link is insecure; over mutual TLS
it is secure, and the link names its certificate; the in-process bus takes the node's word
and says so."""

from __future__ import annotations

import time

from protocol.codec import encode_model
from protocol.messages import Hello
from protocol.transport import MemoryBus, MemoryTransport
from protocol.zenoh_transport import ZenohTransport, secure_config
from rths.orchestrate import free_ports
from rths_master.link_security import hello_replies, link_security


def _hello(insecure: bool) -> bytes:
    return encode_model(Hello(node="actuator", config_hash="h", pid=1, host="h", info="{}",
                              insecure=insecure))


def _answers(master, timeout_s: float = 20.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        got = hello_replies(master, "rths/r1/*/hello", 1.0)
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError("no hello answer")


def test_a_node_saying_secure_over_plain_tcp_is_insecure():
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    with ZenohTransport([ep], []) as master, ZenohTransport([], [ep]) as node:
        node.serve("rths/r1/actuator/hello", lambda: _hello(insecure=False))  # a lie
        [(key, _, zid)] = _answers(master)
        assert key == "rths/r1/actuator/hello" and zid == str(node.session.info.zid())
        sec = link_security(master, zid, claimed_insecure=False)
        assert sec["verified"] and sec["insecure"], sec
        assert sec["how"].startswith("tcp link tcp/127.0.0.1:") and "not so" in sec["how"]


def test_a_node_over_mutual_tls_is_secure_and_named_by_its_certificate(tmp_path):
    from rths.certs import init_lab
    lab = tmp_path / "certs"
    init_lab(lab)
    nodes = ["master", "actuator", "table", "recorder"]
    (port,) = free_ports(1)
    ep = f"tls/127.0.0.1:{port}"

    def session(cn, listen, connect):
        return ZenohTransport(listen, connect, secure_config(cn, nodes, listen, connect,
                                                             str(lab), acl=False), secure=True)

    with session("master", [ep], []) as master, session("actuator", [], [ep]) as node:
        node.serve("rths/r1/actuator/hello", lambda: _hello(insecure=False))
        [(_, _, zid)] = _answers(master)
        sec = link_security(master, zid, claimed_insecure=False)
        assert sec == {"insecure": False, "verified": True, "how": sec["how"]}, sec
        assert sec["how"].startswith("tls link tls/127.0.0.1:"), sec
        # the node's word "insecure" still counts (it may run a plain listener too)
        assert link_security(master, zid, claimed_insecure=True)["insecure"]


def test_without_a_transport_check_the_word_is_taken_and_said():
    bus = MemoryBus()  # the in-process bus: no links, its answers not identified
    node, master = MemoryTransport(bus), MemoryTransport(bus)
    node.serve("rths/r1/actuator/hello", lambda: _hello(True))
    [(key, _, zid)] = hello_replies(master, "rths/r1/*/hello", 0.1)
    assert key == "rths/r1/actuator/hello" and zid == ""
    sec = link_security(master, zid, claimed_insecure=True)
    assert sec["insecure"] and not sec["verified"] and "own word" in sec["how"]
    assert not link_security(master, zid, claimed_insecure=False)["insecure"]
