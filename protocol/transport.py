"""The transport interface the nodes use, and an in-memory implementation for tests.

A node only ever: declares publishers once and ``put``s bytes; subscribes to a key expression
and blocks on ``recv()`` of a bounded FIFO channel (or, an observer, a ring channel that drops
its oldest sample: ``subscribe_latest``; or, the realtime master's feedback, a callback on the
transport's receive thread: ``subscribe_callback``); answers queryables (one key, ``serve`` /
``serve_request``, or a key expression, ``serve_pattern``) and queries the others'; declares
and watches liveliness tokens; opens a ``scope`` for one test's entities. ``Transport`` is the
whole contract (``typing.runtime_checkable``; ``tests/test_transport_contract.py`` checks that
``MemoryTransport`` and ``protocol.zenoh_transport.ZenohTransport`` implement every member
with the same signature): callers never probe a transport with ``hasattr``. The step code
cannot tell the two apart.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable


class TransportClosed(Exception):
    """The channel or the session was closed while waiting."""


@dataclass(frozen=True, slots=True)
class Received:
    key: str
    payload: bytes
    t_rx_ns: int  # local receive time (time.time_ns) when known, else when dequeued


# what ``recv()`` returns after ``wake()``: lets another thread interrupt a blocking receive
# (e.g. a watchdog) without closing the channel
WAKE = Received("", b"", 0)


@runtime_checkable
class Publisher(Protocol):
    def put(self, payload: bytes) -> None:
        """Send ``payload`` on the publisher's key (dropped or blocking as declared)."""

    def matching(self) -> bool:
        """True when at least one subscriber matches this publisher's key."""


@runtime_checkable
class Token(Protocol):
    def undeclare(self) -> None:
        """Withdraw the liveliness token now (its watchers see it go)."""


@runtime_checkable
class Channel(Protocol):
    def recv(self) -> Received:
        """The next sample, blocking; ``WAKE`` after ``wake()``; ``TransportClosed`` once
        closed."""

    def try_recv(self) -> Received | None:
        """The next sample if one is queued, else None."""

    def close(self) -> None:
        """Undeclare; a blocked ``recv()`` raises ``TransportClosed``."""

    def wake(self) -> None:
        """Make a blocked ``recv()`` return ``WAKE`` (from another thread)."""


@runtime_checkable
class Transport(Protocol):
    """One node's session. ``secure``: it runs over mutual TLS (nodes report the opposite as
    ``insecure`` in their Hello and Status). ``lowlatency``: it runs Zenoh's low-latency
    transport, whose links cannot be listed (``link_to`` is then None)."""

    secure: bool
    lowlatency: bool

    def publisher(self, key: str, *, realtime: bool = True, block: bool = False) -> Publisher:
        """Declared once per key. ``realtime``: the express, real-time priority lane (else the
        data lane); ``block``: congestion control BLOCK (else DROP)."""

    def subscribe(self, key_expr: str, capacity: int = 1024) -> Channel:
        """A bounded FIFO channel of the samples matching ``key_expr``."""

    def subscribe_latest(self, key_expr: str, capacity: int = 4096) -> Channel:
        """A ring channel: when full it drops its oldest sample instead of pushing back on
        the publishers (an observer that falls behind loses samples, never slows a test)."""

    def subscribe_callback(self, key_expr: str, on_sample: Callable[[Received], None]) -> None:
        """``on_sample(received)`` called on the transport's own receive thread for every
        sample matching ``key_expr``, with its receive time: no queue and no thread of ours
        in between (the realtime master's feedback). ``on_sample`` must be short and must not
        raise (an error is logged, the sample lost); undeclared at ``close()``."""

    def serve(self, key: str, reply: Callable[[], bytes]) -> None:
        """A queryable on ``key`` answering ``reply()``."""

    def serve_request(self, key: str, reply: Callable[[bytes], bytes],
                      on_replied: Callable[[], None] | None = None) -> None:
        """A queryable answering ``reply(query payload)`` (may block); ``on_replied()`` after
        the answer went out."""

    def serve_pattern(self, key_expr: str,
                      reply: Callable[[str], tuple[str, bytes] | None]) -> None:
        """A queryable on a key expression with wildcards: ``reply(query key expression)``
        gives the (concrete key, payload) to answer with, or None to stay silent."""

    def query(self, selector: str, timeout_s: float,
              payload: bytes | None = None) -> list[tuple[str, bytes]]:
        """Every (key, payload) answered for ``selector`` within ``timeout_s``."""

    def query_from(self, selector: str, timeout_s: float
                   ) -> list[tuple[str, bytes, str, int]]:
        """As ``query``, each answer as (key, payload, the id of the session that gave it,
        the time it took to come [ns]): the id is "" and the time -1 where the transport
        cannot tell (the in-process bus)."""

    def link_to(self, zid: str) -> dict | None:
        """This session's direct link to the session ``zid``: ``{"locator", "protocol",
        "auth"}``; None when none is known (through a router, in process, ``lowlatency``)."""

    def liveliness(self, key: str) -> Token:
        """Declare a liveliness token on ``key`` (withdrawn at ``close()``, or earlier by its
        ``undeclare()``)."""

    def watch_liveliness(self, key_expr: str,
                         on_change: Callable[[str, bool], None]) -> None:
        """``on_change(key, alive)`` for every token matching ``key_expr`` that appears
        (those already there included) or goes."""

    def scope(self) -> Transport:
        """A transport on the same session whose ``close()`` undeclares only what was
        declared through it (one test of a daemon); the session stays open."""

    def close(self) -> None:
        """Undeclare everything declared through this transport (and end its session if it
        owns one)."""


def key_matches(expr: str, key: str) -> bool:
    """Zenoh key-expression match for the forms we use: literal chunks, ``*`` and ``**``."""
    e = expr.split("/")
    k = key.split("/")

    def m(i: int, j: int) -> bool:
        if i == len(e):
            return j == len(k)
        if e[i] == "**":
            return any(m(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k):
            return False
        return (e[i] == "*" or e[i] == k[j]) and m(i + 1, j + 1)

    return m(0, 0)


def key_intersects(a: str, b: str) -> bool:
    """True when some concrete key matches both key expressions ``a`` and ``b`` (literal
    chunks, ``*`` and ``**``): a query reaches a queryable declared on a pattern."""
    x, y = a.split("/"), b.split("/")

    def m(i: int, j: int) -> bool:
        if i == len(x) and j == len(y):
            return True
        if i < len(x) and x[i] == "**":
            return m(i + 1, j) or (j < len(y) and m(i, j + 1))
        if j < len(y) and y[j] == "**":
            return m(i, j + 1) or (i < len(x) and m(i + 1, j))
        if i == len(x) or j == len(y):
            return False
        return (x[i] == y[j] or x[i] == "*" or y[j] == "*") and m(i + 1, j + 1)

    return m(0, 0)


class _MemChannel:
    """``latest``: a ring channel (a full one drops its oldest sample)."""

    __slots__ = ("q", "closed", "latest")

    _CLOSED = object()

    def __init__(self, capacity: int, latest: bool = False) -> None:
        self.q: queue.Queue = queue.Queue(maxsize=capacity)
        self.closed = False
        self.latest = latest

    def offer(self, item: Received, block: bool) -> None:
        """Deliver ``item``: a ring channel drops its oldest when full; a FIFO one blocks the
        publisher (``block``) or drops ``item``, as Zenoh's congestion control would."""
        if self.latest:
            self._push_over_oldest(item)
        elif block:
            self.q.put(item)
        else:
            try:
                self.q.put_nowait(item)
            except queue.Full:
                return  # dropped, as Zenoh's CongestionControl.DROP would

    def _push_over_oldest(self, item: object) -> None:
        """Queue ``item``, dropping the oldest queued one while the queue is full."""
        while True:
            try:
                self.q.put_nowait(item)
                return
            except queue.Full:
                try:
                    self.q.get_nowait()
                except queue.Empty:
                    continue

    def recv(self) -> Received:
        item = self.q.get()
        if item is self._CLOSED:
            self.q.put(item)
            raise TransportClosed
        return item

    def try_recv(self) -> Received | None:
        try:
            item = self.q.get_nowait()
        except queue.Empty:
            return None
        if item is self._CLOSED:
            self.q.put(item)
            raise TransportClosed
        return item

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._push_over_oldest(self._CLOSED)  # a full channel loses its oldest to it

    def wake(self) -> None:
        try:
            self.q.put_nowait(WAKE)
        except queue.Full:
            return  # a full channel wakes its receiver anyway


class _MemCallback:
    """A callback subscriber on the bus: ``offer`` calls it on the publisher's thread (the
    bus's receive thread)."""

    __slots__ = ("fn", "closed")

    def __init__(self, fn: Callable[[Received], None]) -> None:
        self.fn = fn
        self.closed = False

    def offer(self, item: Received, block: bool) -> None:
        try:
            self.fn(item)
        except Exception:  # as Zenoh's: the error logged, the sample lost, the bus goes on
            logging.getLogger(__name__).exception("subscriber callback failed")

    def close(self) -> None:
        self.closed = True


class MemoryBus:
    """A process-local bus shared by several ``MemoryTransport``s (one per node)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subs: list[tuple[str, _MemChannel]] = []
        self.servers: dict[str, Callable[[], bytes]] = {}
        self.requests: set[str] = set()  # keys served by serve_request (payload in)
        self.tokens: set[str] = set()
        self.watchers: list[tuple[str, Callable[[str, bool], None]]] = []
        # queryables on key expressions (serve_pattern): (owner id, expr, reply)
        self.patterns: list[tuple[int, str, Callable[[str], tuple[str, bytes] | None]]] = []

    def token(self, key: str, alive: bool) -> None:
        with self.lock:
            (self.tokens.add if alive else self.tokens.discard)(key)
            watchers = [f for e, f in self.watchers if key_matches(e, key)]
        for f in watchers:
            f(key, alive)

    def deliver(self, key: str, payload: bytes, block: bool) -> None:
        t = time.time_ns()
        with self.lock:
            targets = [ch for expr, ch in self.subs if not ch.closed and key_matches(expr, key)]
        item = Received(key, payload, t)
        for ch in targets:
            ch.offer(item, block)

    def matched(self, key: str) -> bool:
        with self.lock:
            return any(not ch.closed and key_matches(e, key) for e, ch in self.subs)


class _MemPublisher:
    __slots__ = ("bus", "key", "block")

    def __init__(self, bus: MemoryBus, key: str, block: bool) -> None:
        self.bus, self.key, self.block = bus, key, block

    def put(self, payload: bytes) -> None:
        self.bus.deliver(self.key, payload, self.block)

    def matching(self) -> bool:
        return self.bus.matched(self.key)


class _MemToken:
    __slots__ = ("t", "key")

    def __init__(self, t: MemoryTransport, key: str) -> None:
        self.t, self.key = t, key

    def undeclare(self) -> None:
        self.t.withdraw(self.key)


class MemoryTransport:
    """One node on a ``MemoryBus``; never ``secure``, no links (``link_to``: None), answers
    neither identified nor timed (``query_from``)."""

    secure = False
    lowlatency = False

    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus
        self._mine: list[_MemChannel] = []
        self._served: list[str] = []
        self._tokens: list[str] = []

    def publisher(self, key: str, *, realtime: bool = True, block: bool = False) -> _MemPublisher:
        return _MemPublisher(self.bus, key, block)

    def subscribe(self, key_expr: str, capacity: int = 1024) -> _MemChannel:
        return self._channel(key_expr, _MemChannel(capacity))

    def subscribe_latest(self, key_expr: str, capacity: int = 4096) -> _MemChannel:
        return self._channel(key_expr, _MemChannel(capacity, latest=True))

    def subscribe_callback(self, key_expr: str, on_sample: Callable[[Received], None]) -> None:
        self._channel(key_expr, _MemCallback(on_sample))

    def _channel(self, key_expr: str, ch):
        with self.bus.lock:
            self.bus.subs.append((key_expr, ch))
        self._mine.append(ch)
        return ch

    def scope(self) -> MemoryTransport:
        return MemoryTransport(self.bus)

    def serve_pattern(self, key_expr: str,
                      reply: Callable[[str], tuple[str, bytes] | None]) -> None:
        with self.bus.lock:
            self.bus.patterns.append((id(self), key_expr, reply))

    def serve(self, key: str, reply: Callable[[], bytes]) -> None:
        with self.bus.lock:
            self.bus.servers[key] = reply
        self._served.append(key)

    def serve_request(self, key: str, reply: Callable[[bytes], bytes],
                      on_replied: Callable[[], None] | None = None) -> None:
        """A queryable whose answer depends on the query's payload (may block)."""
        def answer(payload: bytes) -> bytes:
            try:
                return reply(payload)
            finally:
                if on_replied is not None:
                    on_replied()

        with self.bus.lock:
            self.bus.servers[key] = answer
            self.bus.requests.add(key)
        self._served.append(key)

    def query(self, selector: str, timeout_s: float,
              payload: bytes | None = None) -> list[tuple[str, bytes]]:
        with self.bus.lock:
            servers = [(k, f, k in self.bus.requests) for k, f in self.bus.servers.items()
                       if key_matches(selector, k)]
            patterns = [f for _, e, f in self.bus.patterns if key_intersects(e, selector)]
        out = [(k, f(payload or b"") if req else f()) for k, f, req in servers]
        return out + [r for r in (f(selector) for f in patterns) if r is not None]

    def query_from(self, selector: str, timeout_s: float
                   ) -> list[tuple[str, bytes, str, int]]:
        return [(k, p, "", -1) for k, p in self.query(selector, timeout_s)]

    def link_to(self, zid: str) -> dict | None:
        return None

    def liveliness(self, key: str) -> _MemToken:
        self._tokens.append(key)
        self.bus.token(key, True)
        return _MemToken(self, key)

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], None]) -> None:
        with self.bus.lock:
            self.bus.watchers.append((key_expr, on_change))
            present = [k for k in self.bus.tokens if key_matches(key_expr, k)]
        for k in present:
            on_change(k, True)

    def withdraw(self, key: str) -> None:
        """Withdraw this transport's token ``key`` (``_MemToken.undeclare``); idempotent."""
        if key in self._tokens:
            self._tokens.remove(key)
            self.bus.token(key, False)

    def close(self) -> None:
        for k in self._tokens:
            self.bus.token(k, False)
        self._tokens.clear()
        for ch in self._mine:
            ch.close()
        with self.bus.lock:
            self.bus.subs = [(e, c) for e, c in self.bus.subs if c not in self._mine]
            for k in self._served:
                self.bus.servers.pop(k, None)
            self.bus.patterns = [p for p in self.bus.patterns if p[0] != id(self)]
