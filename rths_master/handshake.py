"""The master's side of the handshake, before anything moves: its own ``Hello`` (served on
its hello key) and the wait until every node of the test answers with the master's
protocol version and config hash (``HandshakeError`` otherwise: the nodes were given
different configs, or speak another protocol); a daemon busy in another run's test is waited
for. Each node's link security is judged by the link the transport sees
(``rths_master.link_security``); a hello whose node is not the one of its key is refused and
counted.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Callable

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import DecodeError, RejectCounter, decode, encode_model, to_model
from protocol.messages import Hello
from protocol.transport import Transport
from rths_core.config import NetworkConfig
from rths_master.link_security import hello_replies, link_security

__all__ = ["Handshake", "HandshakeCancelled", "HandshakeError", "hello_info"]


class HandshakeError(RuntimeError):
    pass


class HandshakeCancelled(HandshakeError):
    """The handshake was given up on request (its message is the reason)."""


class Handshake:
    """The master's hello and its wait for the nodes' answers (``wait``) in run ``run``;
    keeps what it learnt of them: ``rejects`` (forged hellos), ``link_security`` (node ->
    ``rths_master.link_security``), ``insecure_nodes`` (without TLS: their link, or their
    word). ``network``: where the nodes should be reachable (named when none answers)."""

    def __init__(self, transport: Transport, run: str, config_hash: str,
                 network: NetworkConfig) -> None:
        self.t = transport
        self.run_id = run
        self.config_hash = config_hash
        self.network = network
        # hello answers refused because their node is not the one of their key (forged)
        self.rejects = RejectCounter()
        self.insecure_nodes: list[str] = []  # nodes without TLS (their link, or their word)
        self.link_security: dict[str, dict] = {}  # node -> rths_master.link_security

    def hello(self) -> bytes:
        """The master's own Hello (the answer on its hello key)."""
        return encode_model(Hello(node="master", config_hash=self.config_hash, pid=os.getpid(),
                                  host=socket.gethostname(), info="{}",
                                  insecure=not self.t.secure))

    def wait(self, need: tuple[str, ...], timeout_s: float,
             on_event: Callable[[str, str, dict], None] | None = None,
             cancelled: Callable[[], str | None] | None = None) -> dict[str, dict]:
        """Wait until every node in ``need`` answers its hello with our version and hash
        within ``timeout_s`` [s]; returns each node's Hello (as a dict).

        ``on_event(event, node, hello)``: ``"answered"`` once per node when it first answers,
        ``"busy"`` when a daemon is in another run's test (it is waited for). ``cancelled()``:
        a reason (e.g. the user's Ctrl-C) ends the wait with ``HandshakeCancelled``."""
        t_end = time.monotonic() + timeout_s
        seen: dict[str, dict] = {}
        busy: dict[str, str] = {}
        while True:
            if cancelled is not None and (why := cancelled()):
                raise HandshakeCancelled(why)
            for key, payload, zid in hello_replies(self.t, keys.hello_all(self.run_id), 1.0):
                try:
                    h = to_model(decode(payload, expect=Hello.TYPE_ID))
                    key_node = keys.split(key)[1]
                except (DecodeError, ValueError):
                    continue
                if h.node != key_node:
                    # a node is the key its certificate may write, never a payload's claim
                    self.rejects.add(f"{key}: hello names node {h.node!r}")
                    continue
                if h.node == "master":
                    continue
                if h.protocol_version != PROTOCOL_VERSION:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) speaks protocol "
                        f"v{h.protocol_version}, the master v{PROTOCOL_VERSION}: refusing to start")
                if h.config_hash != self.config_hash:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) runs config {h.config_hash}, the "
                        f"master {self.config_hash}: the nodes were given different configs; "
                        f"refusing to start")
                info = hello_info(h.info)
                if info.get("state") == "busy":  # a daemon in another run's test
                    if busy.get(h.node) != info.get("run") and on_event is not None:
                        on_event("busy", h.node, h.model_dump())
                    busy[h.node] = str(info.get("run"))
                    continue
                if h.node not in seen and on_event is not None:
                    on_event("answered", h.node, h.model_dump())
                seen[h.node] = h.model_dump()
                # insecure by the link the transport sees, never by the node's word alone
                sec = self.link_security[h.node] = link_security(self.t, zid, h.insecure)
                if sec["insecure"] and h.node not in self.insecure_nodes:
                    self.insecure_nodes.append(h.node)
            missing = [n for n in need if n not in seen]
            if not missing:
                return seen
            if time.monotonic() > t_end:
                if busy and all(n in busy for n in missing):
                    raise HandshakeError(
                        f"{', '.join(f'{n} (in run {busy[n]!r})' for n in missing)} still busy "
                        f"with another test after {timeout_s:.0f} s")
                raise HandshakeError(
                    f"no answer from {', '.join(missing)} within {timeout_s:.0f} s "
                    f"(run {self.run_id!r}); check that they run with the same run id and that "
                    f"{_reach(self.network)} are reachable")
            time.sleep(0.05)


def _reach(net: NetworkConfig) -> str:
    if net.mode == "client":
        return f"the routers {net.connect}"
    return f"the endpoints {net.endpoints}"


def hello_info(text: str) -> dict:
    """A Hello's ``info`` (JSON) as a dict; {} when it is not a JSON object."""
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, TypeError):
        return {}
    return d if isinstance(d, dict) else {}
