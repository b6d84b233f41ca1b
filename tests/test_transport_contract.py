"""``protocol.transport.Transport`` is the whole contract: the in-memory bus and Zenoh implement
every member with the protocol's signature, and what callers once probed with ``hasattr``
(ring channels, pattern queryables, scopes, ``secure``, a publisher's ``matching``) behaves
alike on both (Zenoh on loopback: explicit endpoints, multicast scouting off)."""

from __future__ import annotations

import inspect
import time
import types
from collections.abc import Iterator

import pytest

from protocol.transport import (
    Channel,
    MemoryBus,
    MemoryTransport,
    Publisher,
    Token,
    Transport,
    key_intersects,
)
from protocol.zenoh_transport import ZenohTransport, _ZChannel, _ZPublisher
from rths.orchestrate import free_ports


def _members(proto: type) -> list[str]:
    return sorted(n for n, v in vars(proto).items() if callable(v) and not n.startswith("_"))


def _params(f) -> list[tuple[str, object, object]]:
    sig = inspect.signature(f)
    return [(p.name, p.kind, p.default) for p in sig.parameters.values()]


@pytest.mark.parametrize("proto, impls", [
    (Transport, (MemoryTransport, ZenohTransport)),
    (Channel, (MemoryTransport(MemoryBus()).subscribe("a").__class__, _ZChannel)),
    (Publisher, (MemoryTransport(MemoryBus()).publisher("a").__class__, _ZPublisher)),
])
def test_implementations_have_every_member_with_its_signature(proto, impls) -> None:
    members = _members(proto)
    assert len(members) >= 2  # the protocol's members were found at all
    for impl in impls:
        for name in members:
            f = getattr(impl, name, None)
            assert f is not None, f"{impl.__name__} lacks {name}"
            if isinstance(f, types.MemberDescriptorType):
                continue  # a slot bound at declaration (_ZPublisher.put is zenoh's own put)
            assert _params(f) == _params(getattr(proto, name)), (impl.__name__, name)


def test_a_transport_missing_a_member_is_not_one() -> None:
    """The canary: runtime_checkable refuses an object without, say, ``scope``."""

    class Partial(MemoryTransport):
        scope = None  # type: ignore[assignment]

    assert isinstance(MemoryTransport(MemoryBus()), Transport)
    assert not isinstance(Partial(MemoryBus()), Transport)


def test_a_withdrawn_token_is_seen_to_go(pair) -> None:
    a, b = pair
    seen: list[tuple[str, bool]] = []
    b.watch_liveliness("t/*/alive", lambda k, alive: seen.append((k, alive)))
    tok = a.liveliness("t/n1/alive")
    assert isinstance(tok, Token)
    assert _until(lambda: ("t/n1/alive", True) in seen)
    tok.undeclare()
    assert _until(lambda: ("t/n1/alive", False) in seen)


@pytest.fixture(params=["memory", "zenoh"])
def pair(request) -> Iterator[tuple[Transport, Transport]]:
    """Two nodes connected to each other."""
    if request.param == "memory":
        bus = MemoryBus()
        a, b = MemoryTransport(bus), MemoryTransport(bus)
    else:
        pa, pb = free_ports(2)
        ea, eb = f"tcp/127.0.0.1:{pa}", f"tcp/127.0.0.1:{pb}"
        a, b = ZenohTransport([ea], [eb]), ZenohTransport([eb], [ea])
    try:
        assert isinstance(a, Transport) and isinstance(b, Transport)
        assert a.secure is False
        yield a, b
    finally:
        a.close()
        b.close()


def _until(cond, timeout_s: float = 10.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_ring_channel_keeps_the_newest(pair) -> None:
    a, b = pair
    ring = b.subscribe_latest("t/ring/*", capacity=4)
    fifo = b.subscribe("t/ring/*", capacity=64)  # the canary: every sample arrived
    mark = b.subscribe("t/mark", capacity=4)
    pub, pub_mark = a.publisher("t/ring/x", block=True), a.publisher("t/mark", block=True)
    assert _until(lambda: pub.matching() and pub_mark.matching())
    for i in range(20):
        pub.put(bytes([i]))
    pub_mark.put(b"m")  # after the 20 on the same link: each was handed to both channels
    assert mark.recv().payload == b"m"
    assert [fifo.recv().payload[0] for _ in range(20)] == list(range(20))
    got = [r.payload[0] for r in iter(ring.try_recv, None)]
    assert got == [16, 17, 18, 19]  # the oldest were dropped, the newest kept


def test_pattern_queryable_and_scope(pair) -> None:
    a, b = pair
    sc = b.scope()
    asked: list[str] = []

    def reply(expr: str) -> tuple[str, bytes] | None:
        asked.append(expr)
        return ("t/run1/node/hello", b"hi") if "run1" in expr or "*" in expr else None

    sc.serve_pattern("t/*/node/hello", reply)
    b.serve("t/keep", lambda: b"kept")
    assert _until(lambda: a.query("t/run1/node/hello", 1.0) == [("t/run1/node/hello", b"hi")])
    assert a.query("t/run2/node/hello", 1.0) == []  # asked, stayed silent
    assert "t/run2/node/hello" in asked
    assert a.query("t/other/x", 0.5) == []  # does not intersect: never asked
    assert "t/other/x" not in asked
    sc.close()  # the scope's queryable goes; the session and its other entities stay
    assert _until(lambda: a.query("t/run1/node/hello", 0.5) == [])
    assert a.query("t/keep", 1.0) == [("t/keep", b"kept")]


@pytest.mark.parametrize("x, y, meet", [
    ("a/b", "a/b", True), ("a/*", "a/b", True), ("a/*/c", "a/b/d", False),
    ("a/**", "a/b/c", True), ("**", "x", True), ("a/*/hello", "a/**", True),
    ("a/*", "b/*", False), ("a/*/c", "a/**/c", True), ("a", "a/b", False),
])
def test_key_intersects(x: str, y: str, meet: bool) -> None:
    assert key_intersects(x, y) is meet and key_intersects(y, x) is meet


def test_callback_subscriber_sees_every_sample_on_the_receive_thread(pair) -> None:
    """``subscribe_callback``: each matching sample reaches the handler with its key and a
    receive time, on a thread that is not the test's; a handler that raises loses that sample
    only (the next ones still come); closing undeclares it (a later put reaches the FIFO
    canary, not the handler)."""
    import threading

    a, b = pair
    got: list[tuple[str, bytes, int, str]] = []

    def on_sample(r) -> None:
        if r.payload == b"boom":
            raise RuntimeError("a handler's bug")
        got.append((r.key, r.payload, r.t_rx_ns, threading.current_thread().name))

    sc = b.scope()
    sc.subscribe_callback("t/cb/*", on_sample)
    fifo = b.subscribe("t/cb/*", capacity=64)  # the canary: every sample was sent
    pub = a.publisher("t/cb/x", block=True)
    assert _until(lambda: pub.matching())
    t0 = time.time_ns()
    for p in (b"1", b"boom", b"2"):
        pub.put(p)
    assert [fifo.recv().payload for _ in range(3)] == [b"1", b"boom", b"2"]
    assert _until(lambda: len(got) == 2)
    assert [(k, p) for k, p, _, _ in got] == [("t/cb/x", b"1"), ("t/cb/x", b"2")]
    assert all(t >= t0 for _, _, t, _ in got)
    if isinstance(a, ZenohTransport):  # Zenoh's own thread; the bus calls on the put's
        assert all(name != threading.current_thread().name for *_, name in got)
    sc.close()
    pub.put(b"3")
    assert fifo.recv().payload == b"3"
    time.sleep(0.2)
    assert len(got) == 2
