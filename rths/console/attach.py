"""The console's Zenoh side: what it subscribes to, its hello polls, the operator's actions.

What it subscribes to, and why it adds no work to the loop:

* ``rths/<run>/master/**``: the master's ``log`` Bundle (one per step, the step's targets,
  feedbacks and state, which the master sends to the recorder anyway: the console is a
  second subscriber of the same put) and ``state`` (the controls; the states with
  ``recording.mode = "all"``).
* ``rths/<run>/*/status`` (each supervisor's Status, a few per second), the liveliness tokens
  ``rths/<run>/*/alive`` and the operator keys ``rths/<run>/console/*``.
* Never a slave's hot streams (``<site>/feedback``, ``<site>/target``, ``slaves/target``) of
  a live run: a subscriber there would make every slave's feedback put go to one more peer.
  Watching a *played-back* recording (``rths play``; ``hot_streams=True``) it subscribes to
  ``rths/<run>/**`` in one channel (a recording stores the bundle's items on their own keys,
  and one channel keeps a step's target, feedback and state in order); there is no loop.

Every subscription is a ring channel (``ZenohTransport.subscribe_latest``): a console that
falls behind drops its oldest samples; it never back-pressures the master's BLOCK publisher.
Hellos are polled only while no test is running (a queryable runs Python in the answering
node): the health-probe form ``rths/*/*/hello``, which binds no daemon to a run, and the run's
own ``rths/<run>/*/hello`` once its master is alive.

STOP is put on ``rths/<run>/console/stop`` with the console's own session, which is connected
to every node (peer to peer): it reaches the master and each slave's supervisor directly, and
is repeated until every slave reports ``safing``/``safe`` (or the timeout).
"""

from __future__ import annotations

import itertools
import socket
import threading
import time
from typing import Any

from protocol import keys
from protocol.codec import encode_model
from protocol.messages import Operator
from protocol.transport import WAKE, TransportClosed
from rths.console.model import ConsoleModel

IDLE_RUNS = ("_idle_", "-", "*")


def drain(ch: Any, prefix: int, take: Any, stop: threading.Event) -> None:
    """Receive from ``ch`` until it closes: ``take(key[prefix:], payload, t_rx_ns)``."""
    while not stop.is_set():
        try:
            rx = ch.recv()
        except TransportClosed:
            return
        if rx is not WAKE:
            take(rx.key[prefix:], rx.payload, rx.t_rx_ns)


class Attachment:
    """Attaches a ``ConsoleModel`` to run ``run_id`` on ``transport`` (``ZenohTransport``)."""

    def __init__(self, transport: Any, model: ConsoleModel, run_id: str, *,
                 hot_streams: bool = False, hello_every_s: float = 1.0,
                 ring_capacity: int = 8192) -> None:
        self.t = transport
        self.model = model
        self.run_id = run_id
        self.hello_every_s = hello_every_s
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._seq = itertools.count(1)
        self._pubs: dict[str, Any] = {}
        self._pub_lock = threading.Lock()
        exprs = [f"rths/{run_id}/master/**", keys.status_all(run_id),
                 f"rths/{run_id}/{keys.CONSOLE}/*"]
        if hot_streams:  # one channel: a step's target, feedback and state stay in order
            exprs = [keys.all_of_run(run_id)]
        self.key_exprs = tuple(exprs)
        self._channels = [transport.subscribe_latest(e, ring_capacity) for e in exprs]
        transport.watch_liveliness(f"rths/{run_id}/*/alive", self._liveliness)
        self.host = socket.gethostname()

    def start(self) -> Attachment:
        for ch in self._channels:
            th = threading.Thread(target=self._rx, args=(ch,), daemon=True,
                                  name=f"console-rx {ch.key_expr}")
            th.start()
            self._threads.append(th)
        th = threading.Thread(target=self._poll_hellos, daemon=True, name="console-hello")
        th.start()
        self._threads.append(th)
        return self

    def _rx(self, ch: Any) -> None:
        drain(ch, len(f"rths/{self.run_id}/"), self.model.ingest, self._stop)

    def _liveliness(self, key: str, alive: bool) -> None:
        try:
            run, node, _ = keys.split(key)
        except ValueError:
            return
        if run == self.run_id:
            self.model.liveliness(node, alive)

    def poll_hellos_once(self, timeout_s: float = 1.0) -> int:
        """Ask every node for its hello; returns the answers taken. While the run's master is
        alive (the daemons are bound to its run) the run's own hellos (the recorder's names
        its file), else the health-probe form, which binds no daemon to a run."""
        n = 0
        master = self.model.nodes.get("master")
        run = self.run_id if master is not None and master.alive else "*"
        for key, payload in self.t.query(f"{keys.ROOT}/{run}/*/hello", timeout_s=timeout_s):
            try:
                run, node, _ = keys.split(key)
            except ValueError:
                continue
            if run == self.run_id or run in IDLE_RUNS:
                self.model.hello(node, payload)
                n += 1
        return n

    def _poll_hellos(self) -> None:
        while not self._stop.is_set():
            if self.model.phase != "running":
                try:
                    self.poll_hellos_once()
                except Exception:  # a closing session
                    if self._stop.is_set():
                        return
            self._stop.wait(self.hello_every_s)

    # -- operator actions ----------------------------------------------------------------------
    def _pub(self, action: str) -> Any:
        with self._pub_lock:
            if action not in self._pubs:
                self._pubs[action] = self.t.publisher(keys.operator(self.run_id, action),
                                                      block=True)
            return self._pubs[action]

    def operator(self, action: str, who: str, where: str, reason: str = "",
                 seq: int | None = None) -> dict[str, Any]:
        """Put one operator action (``arm``, ``start`` or ``stop``); returns its message."""
        msg = Operator(seq=next(self._seq) if seq is None else seq, t_ns=time.time_ns(),
                       command=action, who=who or "operator",
                       where=where or self.host, reason=reason)
        self._pub(action).put(encode_model(msg))
        return msg.model_dump()

    def stop(self, who: str, where: str, reason: str = "", *, repeat_s: float = 0.05,
             timeout_s: float = 5.0) -> dict[str, Any]:
        """The guarded STOP: put, then repeat every ``repeat_s`` until every slave reports
        ``safing``/``safe`` (or ``timeout_s``). Returns the message and the slaves' states."""
        seq = next(self._seq)
        sites = [s.name for s in self.model.layout.sites]
        t_end = time.monotonic() + timeout_s
        while True:
            msg = self.operator("stop", who, where, reason, seq=seq)
            states = {s: self.model.nodes[s].state for s in sites}
            if all(v in ("safing", "safe") for v in states.values()):
                return {"message": msg, "slaves": states, "acked": True}
            if time.monotonic() > t_end:
                return {"message": msg, "slaves": states, "acked": False}
            self._stop.wait(repeat_s)

    def close(self) -> None:
        self._stop.set()
        for ch in self._channels:
            ch.close()
        for th in self._threads:
            th.join(timeout=2.0)
