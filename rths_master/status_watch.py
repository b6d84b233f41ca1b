"""Watching the slaves' supervisors: their ``Status`` on ``rths/<run>/*/status``, and the
master's abort repeated until every slave acknowledges it.

The acknowledgement protocol: the master puts ``Control(abort, reason)`` on each slave's target
stream; a slave that receives it publishes a Status with state ``safing`` (ramping) or ``safe``
and ``reason = "abort: <reason>"`` at once, and again for every repeat. A slave that never
hears the abort goes safe by its own watchdog anyway (``safety.watchdog_steps``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from protocol import keys
from protocol.codec import DecodeError, RejectCounter, decode, to_model
from protocol.messages import Status
from protocol.transport import WAKE, Transport, TransportClosed
from rths_core.events import node_logger

SAFE_STATES = ("safing", "safe")


class StatusWatch:
    """The latest Status of every slave of a run, and each one's receive time [ns], from a
    background receiver thread; ``history`` keeps every (t_rx_ns, Status) in order.

    A Status belongs to the node of its key ``rths/<run>/<node>/status`` (the key its sender's
    certificate may write), never to the payload's ``node``: one whose ``node`` differs from
    its key is rejected, counted in ``rejects`` and logged once per key."""

    def __init__(self, transport: Transport, run: str,
                 on_status: Callable[[Status], None] | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.on_status = on_status  # called on the receiver thread with every Status
        self.rejects = RejectCounter()
        self._log = log or node_logger("master").info
        self._logged: set[str] = set()
        self.chan = transport.subscribe(keys.status_all(run), capacity=4096)
        self.latest: dict[str, Status] = {}
        self.history: list[tuple[int, Status]] = []
        self._cond = threading.Condition()
        self._th = threading.Thread(target=self._run, name="status-watch", daemon=True)
        self._th.start()

    def _run(self) -> None:
        while True:
            try:
                rx = self.chan.recv()
            except TransportClosed:
                return
            if rx is WAKE:
                continue
            try:
                key_node = keys.split(rx.key)[1]
                st = to_model(decode(rx.payload, expect=Status.TYPE_ID))
            except (DecodeError, ValueError) as exc:
                self.rejects.add(f"{rx.key}: {exc}")
                continue
            if st.node != key_node:
                self.rejects.add(f"{rx.key}: Status names node {st.node!r}")
                if rx.key not in self._logged:
                    self._logged.add(rx.key)
                    self._log(f"rejected a Status on {rx.key} naming node {st.node!r} "
                              "(a node is the key it may write)")
                continue
            with self._cond:
                self.latest[st.node] = st
                self.history.append((time.time_ns(), st))
                self._cond.notify_all()
            if self.on_status is not None:
                self.on_status(st)

    def wait_for(self, pred: Callable[[dict[str, Status]], bool], timeout_s: float) -> bool:
        """Block until ``pred(latest)`` holds (True) or ``timeout_s`` passes (False)."""
        with self._cond:
            return self._cond.wait_for(lambda: pred(self.latest), timeout_s)

    def first(self, node: str, state: str) -> tuple[int, Status] | None:
        """The first (t_rx_ns, Status) of ``node`` in ``state``."""
        with self._cond:
            return next(((t, s) for t, s in self.history if s.node == node and s.state == state),
                        None)

    def close(self) -> None:
        self.chan.close()


def abort_until_acked(watch: StatusWatch, nodes: list[str], send_abort: Callable[[], None],
                      timeout_s: float = 1.0, repeat_s: float = 0.05) -> dict[str, str]:
    """Call ``send_abort()`` every ``repeat_s`` until each slave in ``nodes`` reports a state in
    SAFE_STATES with an abort reason (its ack), or ``timeout_s`` passes. Returns node -> its
    last state (``"no ack"`` when none came: that slave relies on its own watchdog)."""
    def acked(latest: dict[str, Status]) -> bool:
        return all(n in latest and latest[n].state in SAFE_STATES
                   and latest[n].reason.startswith("abort") for n in nodes)

    t_end = time.monotonic() + timeout_s
    while True:
        send_abort()
        if watch.wait_for(acked, min(repeat_s, max(0.0, t_end - time.monotonic()))):
            break
        if time.monotonic() >= t_end:
            break
    return {n: (watch.latest[n].state if n in watch.latest else "no ack") for n in nodes}
