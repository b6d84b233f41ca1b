"""The transport interface the nodes use, and an in-memory implementation for tests.

A node only ever: declares publishers once and ``put``s bytes; subscribes to a key expression
and blocks on ``recv()`` of a bounded FIFO channel; answers one handshake queryable; queries
the others' handshakes; declares a liveliness token. ``protocol.zenoh_transport`` implements
the same interface over Zenoh; the step code cannot tell them apart.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol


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


class Publisher(Protocol):
    def put(self, payload: bytes) -> None: ...


class Channel(Protocol):
    def recv(self) -> Received: ...
    def try_recv(self) -> Received | None: ...
    def close(self) -> None: ...
    def wake(self) -> None: ...


class Transport(Protocol):
    def publisher(self, key: str, *, realtime: bool = True, block: bool = False) -> Publisher: ...
    def subscribe(self, key_expr: str, capacity: int = 1024) -> Channel: ...
    def serve(self, key: str, reply: Callable[[], bytes]) -> None: ...
    def query(self, selector: str, timeout_s: float,
              payload: bytes | None = None) -> list[tuple[str, bytes]]: ...
    def serve_request(self, key: str, reply: Callable[[bytes], bytes],
                      on_replied: Callable[[], None] | None = None) -> None: ...
    def liveliness(self, key: str) -> object | None: ...
    def watch_liveliness(self, key_expr: str,
                         on_change: Callable[[str, bool], None]) -> None: ...
    def close(self) -> None: ...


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


class _MemChannel:
    __slots__ = ("q", "closed")

    _CLOSED = object()

    def __init__(self, capacity: int) -> None:
        self.q: queue.Queue = queue.Queue(maxsize=capacity)
        self.closed = False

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
            try:
                self.q.put_nowait(self._CLOSED)
            except queue.Full:
                pass

    def wake(self) -> None:
        try:
            self.q.put_nowait(WAKE)
        except queue.Full:
            pass


class MemoryBus:
    """A process-local bus shared by several ``MemoryTransport``s (one per node)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subs: list[tuple[str, _MemChannel]] = []
        self.servers: dict[str, Callable[[], bytes]] = {}
        self.requests: set[str] = set()  # keys served by serve_request (payload in)
        self.tokens: set[str] = set()
        self.watchers: list[tuple[str, Callable[[str, bool], None]]] = []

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
            if block:
                ch.q.put(item)
            else:
                try:
                    ch.q.put_nowait(item)
                except queue.Full:
                    pass  # dropped, as Zenoh's CongestionControl.DROP would


class _MemPublisher:
    __slots__ = ("bus", "key", "block")

    def __init__(self, bus: MemoryBus, key: str, block: bool) -> None:
        self.bus, self.key, self.block = bus, key, block

    def put(self, payload: bytes) -> None:
        self.bus.deliver(self.key, payload, self.block)


class MemoryTransport:
    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus
        self._mine: list[_MemChannel] = []
        self._served: list[str] = []
        self._tokens: list[str] = []

    def publisher(self, key: str, *, realtime: bool = True, block: bool = False) -> _MemPublisher:
        return _MemPublisher(self.bus, key, block)

    def subscribe(self, key_expr: str, capacity: int = 1024) -> _MemChannel:
        ch = _MemChannel(capacity)
        with self.bus.lock:
            self.bus.subs.append((key_expr, ch))
        self._mine.append(ch)
        return ch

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
        return [(k, f(payload or b"") if req else f()) for k, f, req in servers]

    def liveliness(self, key: str) -> None:
        self._tokens.append(key)
        self.bus.token(key, True)

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], None]) -> None:
        with self.bus.lock:
            self.bus.watchers.append((key_expr, on_change))
            present = [k for k in self.bus.tokens if key_matches(key_expr, k)]
        for k in present:
            on_change(k, True)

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
