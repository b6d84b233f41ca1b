"""Zenoh implementation of ``protocol.transport.Transport``: peer mode, explicit endpoints,
multicast scouting off. Hot-path rules: publishers declared once with
``express=True`` and ``Priority.REAL_TIME``; receiving through a FIFO handler channel with a
blocking ``recv()`` (releases the GIL; never spin).

Security (``open_node(..., security=...)`` with a ``tls_dir``): every endpoint becomes
``tls/host:port``, mutual TLS with the node's certificate from ``rths certs``, only TLS links
accepted, and the access control of ``protocol.access_control`` (by certificate common name).
Every session refuses messages above ``MAX_MESSAGE_BYTES``. A user's Zenoh file named by
``$ZENOH_CONFIG`` is read first and ours is inserted over it (mode, endpoints, scouting, TLS and
access control always come from the rths config).
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from typing import Protocol

import zenoh

from protocol.access_control import (
    MAX_MESSAGE_BYTES,
    SecurityError,
    acl_config,
    tls_endpoint,
    tls_files,
    usrpwd,
)
from protocol.transport import WAKE, Received, TransportClosed


class SecuritySettings(Protocol):
    """What ``open_node`` reads of ``rths_core.config.SecurityConfig`` ("" = off)."""

    tls_dir: str
    auth_file: str


def zenoh_version() -> str:
    try:
        return version("eclipse-zenoh")
    except PackageNotFoundError:
        return "?"


def _base_config() -> zenoh.Config:
    """An empty config, or the user's ``$ZENOH_CONFIG`` file (ours is inserted over it)."""
    path = os.environ.get("ZENOH_CONFIG")
    if not path:
        return zenoh.Config()
    try:
        return zenoh.Config.from_file(path)
    except Exception as exc:
        raise SecurityError(f"ZENOH_CONFIG={path}: not a usable Zenoh config: {exc}") from None


def zenoh_config(listen: list[str], connect: list[str], mode: str = "peer",
                 lowlatency: bool = False) -> zenoh.Config:
    """``mode``: "peer" (every node listens and connects to the others), "client" (connects to
    a router only) or "router" (``Router``). ``lowlatency``: Zenoh's low-latency unicast
    transport, QoS off (``NetworkConfig.lowlatency``: a put goes to the link from the calling
    thread; no priority lanes; ``session.info.links()`` unavailable)."""
    conf = _base_config()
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
    # Bounded input: a larger message is dropped by Zenoh's defragmentation, never delivered.
    # Shared memory off: a same-host peer's large payload would come through SHM, past that
    # limit (measured: a 10 MB put was delivered with SHM on); ours are far below SHM's
    # 3 KiB threshold, so it never carried our traffic anyway.
    conf.insert_json5("transport/link/rx/max_message_size", str(MAX_MESSAGE_BYTES))
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if lowlatency:
        set_lowlatency(conf)
    return conf


def set_lowlatency(conf: zenoh.Config) -> zenoh.Config:
    """``conf`` with Zenoh's low-latency unicast transport, and QoS off (Zenoh requires it)."""
    conf.insert_json5("transport/unicast/lowlatency", "true")
    conf.insert_json5("transport/unicast/qos/enabled", "false")
    return conf


def is_lowlatency(conf: zenoh.Config) -> bool:
    """Whether ``conf`` asks for the low-latency transport (ours, or a ``$ZENOH_CONFIG``'s)."""
    return json.loads(conf.get_json("transport/unicast/lowlatency")) is True


def secure_config(node: str, nodes: list[str], listen: list[str], connect: list[str],
                  tls_dir: str, auth_file: str = "", mode: str = "peer",
                  acl: bool = True, lowlatency: bool = False) -> zenoh.Config:
    """``zenoh_config`` with mutual TLS (``node``'s certificate in ``tls_dir``), TLS links
    only, access control by certificate common name for ``nodes``, optional user/password."""
    conf = zenoh_config([tls_endpoint(e) for e in listen], [tls_endpoint(e) for e in connect],
                        mode, lowlatency)
    for k, v in tls_files(tls_dir, node).items():
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    conf.insert_json5("transport/link/tls/enable_mtls", "true")
    conf.insert_json5("transport/link/protocols", '["tls"]')
    if acl:
        conf.insert_json5("access_control", json.dumps(acl_config(nodes)))
    if auth_file:
        for k, v in usrpwd(auth_file, node).items():
            conf.insert_json5(f"transport/auth/usrpwd/{k}", json.dumps(v))
    return conf


TX_QUEUE_BATCHES = 16

_log = logging.getLogger(__name__)


def _undo(what: str, fn: Callable[..., object], *args: object, **kw: object) -> None:
    """``fn(*args, **kw)`` for a step of a close (an undeclare, a session close, a local
    wake): Zenoh's error (the session already closing) and zenoh-python's "Already borrowed"
    (another thread holds the entity) are expected and logged at debug level;
    anything else is logged as a warning with its traceback, never raised (a close goes on)."""
    try:
        fn(*args, **kw)
    except (zenoh.ZError, RuntimeError) as exc:  # RuntimeError: "Already borrowed", the
        _log.debug("%s: %s", what, exc)  # entity in use by another thread (blocked in recv)
    except Exception:
        _log.warning("%s failed", what, exc_info=True)


def _answer(what: str, reply: Callable[[], None]) -> None:
    """Run a queryable's or a watcher's callback on Zenoh's thread: the querier gone or the
    session closing (Zenoh's error) logged at debug level; an error of the callback itself (a
    bug) logged with its traceback. Never raised into Zenoh."""
    try:
        reply()
    except zenoh.ZError as exc:
        _log.debug("%s: %s", what, exc)
    except Exception:
        _log.exception("%s failed", what)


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
        _undo(f"closing the channel of {self.key_expr}", self.session.put,
              _concrete(self.key_expr), _CLOSE_PAYLOAD,
              allowed_destination=zenoh.Locality.SESSION_LOCAL)

    def wake(self) -> None:
        """Make a blocked ``recv()`` return ``WAKE`` (a session-local put, nothing on the wire)."""
        _undo(f"waking the channel of {self.key_expr}", self.session.put,
              _concrete(self.key_expr), _WAKE_PAYLOAD,
              allowed_destination=zenoh.Locality.SESSION_LOCAL)


class _ZPublisher:
    __slots__ = ("pub", "put")

    def __init__(self, pub: zenoh.Publisher) -> None:
        self.pub = pub
        self.put = pub.put

    def matching(self) -> bool:
        """True when at least one subscriber matches this publisher's key (``rths play``)."""
        return bool(self.pub.matching_status.matching)


class ZenohTransport:
    """One Zenoh session per node. Use as a context manager so the session is always closed."""

    def __init__(self, listen: list[str], connect: list[str],
                 conf: zenoh.Config | None = None, mode: str = "peer",
                 secure: bool = False, lowlatency: bool = False) -> None:
        """``secure``: ``conf`` is a ``secure_config`` (mutual TLS); nodes report it in their
        Hello and Status (``insecure``). ``lowlatency``: without ``conf``, Zenoh's low-latency
        transport (``zenoh_config``). ``self.lowlatency`` is read from the config opened (a
        ``$ZENOH_CONFIG`` may set it too): its links cannot be listed (``link_to``)."""
        conf = conf if conf is not None else zenoh_config(listen, connect, mode, lowlatency)
        self.secure = secure
        self.lowlatency = is_lowlatency(conf)
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise SecurityError(f"cannot open a Zenoh session (listen {listen}): {exc}") from None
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

    def subscribe_latest(self, key_expr: str, capacity: int = 4096) -> _ZChannel:
        """A subscriber whose queue drops its oldest sample when full (Zenoh ring channel)
        instead of blocking the session's receive path: an observer (``rths console``, the
        Foxglove bridge) that falls behind loses samples; it never slows a BLOCK publisher
        (the master's) by back-pressure."""
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(capacity))
        self._entities.append(sub)
        ch = _ZChannel(self.session, sub, key_expr)
        self._channels.append(ch)
        return ch

    def subscribe_callback(self, key_expr: str, on_sample: Callable[[Received], None]) -> None:
        """``on_sample(Received)`` on Zenoh's receive thread (a Zenoh callback subscriber: no
        FIFO, no thread of ours between the socket and the handler); an error of the handler
        is logged, never raised into Zenoh."""
        now = time.time_ns

        def cb(s: zenoh.Sample) -> None:
            t = now()
            try:
                on_sample(Received(str(s.key_expr), s.payload.to_bytes(), t))
            except Exception:  # a bug of the handler: logged, never raised into Zenoh
                _log.exception("subscriber %s: callback failed", key_expr)

        self._entities.append(self.session.declare_subscriber(key_expr, cb))

    def scope(self) -> ZenohTransport:
        """A transport on the same session whose ``close()`` undeclares only what was declared
        through it (a daemon's per-run entities); the session stays open."""
        sc = object.__new__(ZenohTransport)
        sc.session = self.session
        sc.secure = self.secure
        sc.lowlatency = self.lowlatency
        sc._owns_session = False
        sc._entities = []
        sc._channels = []
        return sc

    def serve_pattern(self, key_expr: str,
                      reply: Callable[[str], tuple[str, bytes] | None]) -> None:
        """A queryable on a key expression with wildcards: ``reply(query_key_expr)`` returns
        the (concrete key, payload) to answer with, or None to stay silent."""
        def answer(query: zenoh.Query) -> None:
            r = reply(str(query.key_expr))
            if r is not None:
                query.reply(r[0], r[1])

        def on_query(query: zenoh.Query) -> None:
            _answer(f"queryable {key_expr}", lambda: answer(query))

        self._entities.append(self.session.declare_queryable(key_expr, on_query))

    def serve(self, key: str, reply: Callable[[], bytes]) -> None:
        def on_query(query: zenoh.Query) -> None:
            _answer(f"queryable {key}", lambda: query.reply(key, reply()))

        self._entities.append(self.session.declare_queryable(key, on_query))

    def serve_request(self, key: str, reply: Callable[[bytes], bytes],
                      on_replied: Callable[[], None] | None = None) -> None:
        """A queryable answering ``reply(query payload)``; it runs in a thread of its own, so
        it may block (e.g. until a file is closed) without stalling the session's callbacks
        (the samples it waits for arrive through them). ``on_replied()`` after the answer
        went out."""
        def respond(query: zenoh.Query) -> None:
            p = query.payload
            query.reply(key, reply(p.to_bytes() if p is not None else b""))

        def answer(query: zenoh.Query) -> None:
            try:
                _answer(f"request queryable {key}", lambda: respond(query))
            finally:
                _undo(f"finishing a query of {key}", query.drop)
                if on_replied is not None:
                    on_replied()

        def on_query(query: zenoh.Query) -> None:
            threading.Thread(target=answer, args=(query,), daemon=True,
                             name="rths-request").start()

        self._entities.append(self.session.declare_queryable(key, on_query))

    def query(self, selector: str, timeout_s: float,
              payload: bytes | None = None) -> list[tuple[str, bytes]]:
        out = []
        kw = {} if payload is None else {"payload": payload}
        for r in self.session.get(selector, timeout=timeout_s, **kw):
            if r.ok is not None:
                out.append((str(r.ok.key_expr), r.ok.payload.to_bytes()))
        return out

    def query_from(self, selector: str, timeout_s: float
                   ) -> list[tuple[str, bytes, str, int]]:
        """As ``query``, each answer with the Zenoh id of the session that gave it (hex; ""
        if Zenoh did not say; ``link_to`` then tells how it reached this session) and the
        time it took to come [ns] (the query's round trip to that node, its handling
        included)."""
        out = []
        t0 = time.monotonic_ns()
        # no consolidation: each answer as it comes (timed), not all at the end
        for r in self.session.get(selector, timeout=timeout_s,
                                  consolidation=zenoh.ConsolidationMode.NONE):
            if r.ok is not None:
                rid = getattr(r, "replier_id", None)
                out.append((str(r.ok.key_expr), r.ok.payload.to_bytes(),
                            str(rid.zid) if rid is not None else "", time.monotonic_ns() - t0))
        return out

    def link_to(self, zid: str) -> dict | None:
        """What this session's transport knows of its direct link to the session ``zid``:
        ``{"locator": "tls/127.0.0.1:7447", "protocol": "tls", "auth": <the certificate's
        identity, or "">}``; None when there is no direct link (through a router, or gone)
        or the session cannot tell (``lowlatency``: Zenoh 1.10's low-latency transport panics
        when its links are listed)."""
        if self.lowlatency:
            return None
        for link in self.session.info.links():
            if str(link.zid) == zid:
                loc = str(link.dst)
                return {"locator": loc, "protocol": loc.partition("/")[0],
                        "auth": str(link.auth_identifier or "")}
        return None

    def liveliness(self, key: str):
        """Declare a liveliness token; returns it (``undeclare()`` withdraws it early)."""
        tok = self.session.liveliness().declare_token(key)
        self._entities.append(tok)
        return tok

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], None]) -> None:
        """Call ``on_change(key, alive)`` when a liveliness token matching ``key_expr`` appears
        (True; tokens already there included) or disappears (False: its session closed or its
        process died, noticed by Zenoh within milliseconds on a healthy link)."""
        def cb(s: zenoh.Sample) -> None:
            _answer(f"liveliness watch {key_expr}",
                    lambda: on_change(str(s.key_expr), s.kind == zenoh.SampleKind.PUT))

        self._entities.append(
            self.session.liveliness().declare_subscriber(key_expr, cb, history=True))

    def close(self) -> None:
        for ch in self._channels:
            ch.close()
        for e in reversed(self._entities):
            _undo("undeclaring an entity", e.undeclare)
        self._entities.clear()
        if not self._owns_session:
            return
        _undo("closing the session", self.session.close)


def open_node(node: str, endpoints: dict[str, str],
              security: SecuritySettings | None = None,
              lowlatency: bool = False) -> ZenohTransport:
    """Open ``node``'s session: listen on its own endpoint, connect to all the others; with
    ``security.tls_dir`` over mutual TLS with access control for the nodes of ``endpoints``;
    ``lowlatency``: Zenoh's low-latency transport (``zenoh_config``)."""
    if node not in endpoints:
        raise ValueError(f"no endpoint configured for node {node!r}")
    listen = [endpoints[node]]
    others = [ep for n, ep in endpoints.items() if n != node]
    if security is None or not security.tls_dir:
        return ZenohTransport(listen, others, lowlatency=lowlatency)
    conf = secure_config(node, list(endpoints), listen, others, security.tls_dir,
                         security.auth_file, lowlatency=lowlatency)
    return ZenohTransport(listen, others, conf, secure=True)


class RouterUnreachable(ConnectionError):
    """No router of ``network.connect`` answered in time."""


def open_network(node: str, network, wait_s: float = 30.0) -> ZenohTransport:
    """Open ``node``'s session as ``rths_core.config.NetworkConfig`` says: peer mode over the
    endpoints (``open_node``), or client mode connected to the routers in ``network.connect``
    (the node listens on nothing), retried every 0.5 s for ``wait_s`` while no router answers
    (nodes and router may start in any order). With ``network.security.tls_dir`` a client
    connects by mutual TLS; the router then holds the access control (it is the one peer that
    sees every client's certificate)."""
    sec = network.security
    low = network.lowlatency
    if network.mode != "client":
        return open_node(node, network.endpoints, sec, low)
    t_end = time.monotonic() + wait_s
    while True:
        conf = None
        if sec is not None and sec.tls_dir:
            conf = secure_config(node, list(network.endpoints), [], list(network.connect),
                                 sec.tls_dir, sec.auth_file, mode="client", acl=False,
                                 lowlatency=low)
        try:
            return ZenohTransport([], list(network.connect), conf, mode="client",
                                  secure=conf is not None, lowlatency=low)
        except (zenoh.ZError, SecurityError) as exc:
            if time.monotonic() > t_end:
                raise RouterUnreachable(
                    f"{node}: no router answers at {', '.join(network.connect)} after "
                    f"{wait_s:.0f} s ({exc})") from None
            time.sleep(0.5)


class Router:
    """A Zenoh router (``rths router``): forwards between client-mode nodes; holds no state of
    a test. Multicast scouting off, gossip of its own links only."""

    def __init__(self, listen: list[str], connect: list[str] | None = None,
                 tls_dir: str = "", nodes: list[str] | None = None,
                 lowlatency: bool = False) -> None:
        """``tls_dir``: mutual TLS with the ``router`` certificate of that folder (``rths certs
        add DIR router``) and the access control of ``nodes`` (master, sites, recorder);
        ``lowlatency``: Zenoh's low-latency unicast transport, QoS off (as the nodes'
        ``network.lowlatency``: a link to a client without it falls back to the default)."""
        if tls_dir:
            conf = secure_config("router", list(nodes or []), listen, list(connect or []),
                                 tls_dir, mode="router", lowlatency=lowlatency)
        else:
            conf = zenoh_config(listen, list(connect or []), mode="router",
                                lowlatency=lowlatency)
        self.conf = conf
        self.session = zenoh.open(conf)

    def zid(self) -> str:
        return str(self.session.info.zid())

    def close(self) -> None:
        _undo("closing the router's session", self.session.close)
