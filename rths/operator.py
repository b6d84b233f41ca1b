"""The nodes' side of the operator's actions (``rths console``): Arm and Start for a master
started with ``--wait-for-operator``, STOP for the master and every slave's supervisor.

An action is an ``Operator`` message on ``rths/<run>/console/<action>`` (``protocol.keys.
operator``), put by the console's own session, which is connected to every node: a slave
receives STOP directly, whatever the master does (hung, killed). With ``[network.security]``
only the ``console`` certificate may put those keys (``protocol.access_control``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from protocol import keys
from protocol.codec import DecodeError, decode, to_dict
from protocol.messages import Operator
from protocol.transport import WAKE, Channel, Transport, TransportClosed

OPERATOR_STOP = "operator stop"


def stop_reason(d: dict[str, Any]) -> str:
    """The run's end reason for an operator's STOP: ``operator stop by <who> at <where>[: why]``."""
    why = d.get("reason", "")
    return (f"{OPERATOR_STOP} by {d.get('who') or '?'} at {d.get('where') or '?'}"
            + (f": {why}" if why and why != OPERATOR_STOP else ""))


class OperatorWatch:
    """Receives the operator's actions of run ``run_id`` on ``transport``.

    ``on_stop(reason)`` is called (from the watch's thread) at the first STOP; ``wait_for``
    blocks until an arm or start arrives. ``log`` lists every decoded action (dicts).
    """

    def __init__(self, transport: Transport, run_id: str, actions: tuple[str, ...] = ("stop",),
                 on_stop: Callable[[str], None] | None = None) -> None:
        self.run_id = run_id
        self.on_stop = on_stop
        self.log: list[dict[str, Any]] = []
        self._pending: list[dict[str, Any]] = []  # arms and starts not yet taken
        self.rejected = 0
        self.stopped: str | None = None  # the reason of the first STOP
        self._cond = threading.Condition()
        self._chans = [transport.subscribe_latest(keys.operator(run_id, a), 64)
                       for a in actions]
        self._threads = [threading.Thread(target=self._rx, args=(c,), daemon=True,
                                          name=f"operator-{a}")
                         for c, a in zip(self._chans, actions, strict=True)]
        for th in self._threads:
            th.start()

    def _rx(self, chan: Channel) -> None:
        while True:
            try:
                rx = chan.recv()
            except TransportClosed:
                return
            if rx is WAKE:
                continue
            try:
                d = to_dict(decode(rx.payload, expect=Operator.TYPE_ID))
            except DecodeError:
                self.rejected += 1
                continue
            if keys.split(rx.key)[2] != d["command"]:  # the key says what it is
                self.rejected += 1
                continue
            first_stop = False
            with self._cond:
                self.log.append(d)
                self._pending.append(d)
                if d["command"] == "stop" and self.stopped is None:
                    self.stopped = stop_reason(d)
                    first_stop = True
                self._cond.notify_all()
            if first_stop and self.on_stop is not None:
                self.on_stop(self.stopped)

    def wait_for(self, action: str, timeout_s: float | None = None,
                 cancelled: Callable[[], bool] = lambda: False) -> dict[str, Any] | None:
        """The first ``action`` (arm | start) not yet taken; None on timeout, on a STOP, or
        once ``cancelled()`` is true (checked every 0.1 s)."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while True:
                for i, d in enumerate(self._pending):
                    if d["command"] == action:
                        return self._pending.pop(i)
                if self.stopped is not None or cancelled():
                    return None
                rem = 0.1 if end is None else min(0.1, end - time.monotonic())
                if rem <= 0:
                    return None
                self._cond.wait(rem)

    def close(self) -> None:
        for c in self._chans:
            c.close()
        for th in self._threads:
            th.join(timeout=2.0)
