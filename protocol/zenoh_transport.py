"""Zenoh implementation of ``protocol.transport.Transport``: peer mode, explicit endpoints,
multicast scouting off. Hot-path rules (DESIGN.md section 4): publishers declared once with
``express=True`` and ``Priority.REAL_TIME``; receiving through a FIFO handler channel with a
blocking ``recv()`` (releases the GIL; never spin).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import zenoh

from protocol.transport import WAKE, Received, TransportClosed


def zenoh_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("eclipse-zenoh")
    except PackageNotFoundError:
        return "?"


def zenoh_config(listen: list[str], connect: list[str], mode: str = "peer") -> zenoh.Config:
    """``mode``: "peer" (every node listens and connects to the others), "client" (connects to
    a router only) or "router" (``open_router``)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Per-link tx queue (in batches) of the priorities we publish on. With express every message
    # is its own batch, so Zenoh's default of 2 lets one briefly descheduled receiver (the
    # recorder, at nice 10) make a BLOCK publisher wait once its socket buffer is full; 16
    # absorbs such hiccups. Batches are allocated lazily.
    for prio in ("control", "real_time", "data"):
        conf.insert_json5(f"transport/link/tx/queue/size/{prio}", str(TX_QUEUE_BATCHES))
    return conf


TX_QUEUE_BATCHES = 16


_CLOSE_CHUNK = "_close_"
_CLOSE_PAYLOAD = b"\xc1close"  # 0xc1 is never used by msgpack: cannot be a real message
_WAKE_PAYLOAD = b"\xc1wake"


def _concrete(key_expr: str) -> str:
    """A concrete key matched by ``key_expr`` (wildcards replaced by a reserved chunk)."""
    return "/".join(_CLOSE_CHUNK if c in ("*", "**") else c for c in key_expr.split("/"))


class _ZChannel:
    """FIFO subscriber channel. An undeclared subscriber does not wake a blocked ``recv()``,
    so ``close()`` first puts a session-local sentinel that ``recv()`` turns into
    ``TransportClosed``."""

    __slots__ = ("sub", "session", "key_expr", "_time", "closed")

    def __init__(self, session: zenoh.Session, sub: zenoh.Subscriber, key_expr: str) -> None:
        self.session = session
        self.sub = sub
        self.key_expr = key_expr
        self._time = time.time_ns
        self.closed = False

    def _wrap(self, s: zenoh.Sample) -> Received:
        payload = s.payload.to_bytes()
        key = str(s.key_expr)
        if _CLOSE_CHUNK in key:
            if payload == _CLOSE_PAYLOAD:
                raise TransportClosed("channel closed")
            if payload == _WAKE_PAYLOAD:
                return WAKE
        return Received(key, payload, self._time())

    def recv(self) -> Received:
        if self.closed:
            raise TransportClosed("channel closed")
        try:
            s = self.sub.recv()
        except Exception as exc:
            raise TransportClosed(str(exc)) from None
        return self._wrap(s)

    def try_recv(self) -> Received | None:
        try:
            s = self.sub.try_recv()
        except Exception as exc:
            raise TransportClosed(str(exc)) from None
        return None if s is None else self._wrap(s)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.session.put(_concrete(self.key_expr), _CLOSE_PAYLOAD,
                             allowed_destination=zenoh.Locality.SESSION_LOCAL)
        except Exception:
            pass

    def wake(self) -> None:
        """Make a blocked ``recv()`` return ``WAKE`` (a session-local put, nothing on the wire)."""
        try:
            self.session.put(_concrete(self.key_expr), _WAKE_PAYLOAD,
                             allowed_destination=zenoh.Locality.SESSION_LOCAL)
        except Exception:
            pass


class _ZPublisher:
    __slots__ = ("pub", "put")

    def __init__(self, pub: zenoh.Publisher) -> None:
        self.pub = pub
        self.put = pub.put


class ZenohTransport:
    """One Zenoh session per node. Use as a context manager so the session is always closed."""

    def __init__(self, listen: list[str], connect: list[str], mode: str = "peer") -> None:
        self.session = zenoh.open(zenoh_config(listen, connect, mode))
        self._owns_session = True
        self._entities: list = []
        self._channels: list[_ZChannel] = []

    def __enter__(self) -> ZenohTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def publisher(self, key: str, *, realtime: bool = True, block: bool = False) -> _ZPublisher:
        pub = self.session.declare_publisher(
            key,
            express=realtime,
            priority=zenoh.Priority.REAL_TIME if realtime else zenoh.Priority.DATA,
            congestion_control=(
                zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
            ),
        )
        self._entities.append(pub)
        return _ZPublisher(pub)

    def subscribe(self, key_expr: str, capacity: int = 1024) -> _ZChannel:
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._entities.append(sub)
        ch = _ZChannel(self.session, sub, key_expr)
        self._channels.append(ch)
        return ch

    def scope(self) -> ZenohTransport:
        """A transport on the same session whose ``close()`` undeclares only what was declared
        through it (a daemon's per-run entities); the session stays open."""
        sc = object.__new__(ZenohTransport)
        sc.session = self.session
        sc._owns_session = False
        sc._entities = []
        sc._channels = []
        return sc

    def serve_pattern(self, key_expr: str,
                      reply: Callable[[str], tuple[str, bytes] | None]) -> None:
        """A queryable on a key expression with wildcards: ``reply(query_key_expr)`` returns
        the (concrete key, payload) to answer with, or None to stay silent."""
        def on_query(query: zenoh.Query) -> None:
            try:
                r = reply(str(query.key_expr))
                if r is not None:
                    query.reply(r[0], r[1])
            except Exception:
                pass

        self._entities.append(self.session.declare_queryable(key_expr, on_query))

    def serve(self, key: str, reply: Callable[[], bytes]) -> None:
        def on_query(query: zenoh.Query) -> None:
            try:
                query.reply(key, reply())
            except Exception:
                pass

        self._entities.append(self.session.declare_queryable(key, on_query))

    def query(self, selector: str, timeout_s: float) -> list[tuple[str, bytes]]:
        out = []
        for r in self.session.get(selector, timeout=timeout_s):
            if r.ok is not None:
                out.append((str(r.ok.key_expr), r.ok.payload.to_bytes()))
        return out

    def liveliness(self, key: str) -> None:
        self._entities.append(self.session.liveliness().declare_token(key))

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], None]) -> None:
        """Call ``on_change(key, alive)`` when a liveliness token matching ``key_expr`` appears
        (True; tokens already there included) or disappears (False: its session closed or its
        process died, noticed by Zenoh within milliseconds on a healthy link)."""
        def cb(s: zenoh.Sample) -> None:
            try:
                on_change(str(s.key_expr), s.kind == zenoh.SampleKind.PUT)
            except Exception:
                pass

        self._entities.append(
            self.session.liveliness().declare_subscriber(key_expr, cb, history=True))

    def close(self) -> None:
        for ch in self._channels:
            ch.close()
        for e in reversed(self._entities):
            try:
                e.undeclare()
            except Exception:
                pass
        self._entities.clear()
        if not self._owns_session:
            return
        try:
            self.session.close()
        except Exception:
            pass


def open_node(node: str, endpoints: dict[str, str]) -> ZenohTransport:
    """Open ``node``'s session: listen on its own endpoint, connect to all the others."""
    if node not in endpoints:
        raise ValueError(f"no endpoint configured for node {node!r}")
    others = [ep for n, ep in endpoints.items() if n != node]
    return ZenohTransport([endpoints[node]], others)


class RouterUnreachable(ConnectionError):
    """No router of ``network.connect`` answered in time."""


def open_network(node: str, network, wait_s: float = 30.0) -> ZenohTransport:
    """Open ``node``'s session as ``rths.config.NetworkConfig`` says: peer mode over the
    endpoints (``open_node``), or client mode connected to the routers in ``network.connect``
    (the node listens on nothing), retried every 0.5 s for ``wait_s`` while no router answers
    (nodes and router may start in any order)."""
    if network.mode != "client":
        return open_node(node, network.endpoints)
    t_end = time.monotonic() + wait_s
    while True:
        try:
            return ZenohTransport([], list(network.connect), mode="client")
        except zenoh.ZError as exc:
            if time.monotonic() > t_end:
                raise RouterUnreachable(
                    f"{node}: no router answers at {', '.join(network.connect)} after "
                    f"{wait_s:.0f} s ({exc})") from None
            time.sleep(0.5)


class Router:
    """A Zenoh router (``rths router``): forwards between client-mode nodes; holds no state of
    a test. Multicast scouting off, gossip of its own links only."""

    def __init__(self, listen: list[str], connect: list[str] | None = None) -> None:
        conf = zenoh_config(listen, list(connect or []), mode="router")
        self.session = zenoh.open(conf)

    def zid(self) -> str:
        return str(self.session.info.zid())

    def close(self) -> None:
        try:
            self.session.close()
        except Exception:
            pass
