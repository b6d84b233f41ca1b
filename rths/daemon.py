"""Daemon nodes that stay up between tests and serve one run after another.

A daemon (a slave site or the recorder) keeps one Zenoh session for its lifetime and is bound
to no run. Its ``RunLobby`` answers hello queries on ``rths/*/<node>/hello``:

* a master's handshake queries ``rths/<run>/*/hello``. An idle daemon notes the run asked
  for and stays silent; its main thread then declares that run's entities (target
  subscription, feedback / status publishers, liveliness: ``start_run(run)``) on a *scope* of
  the session and binds them to the lobby, which from then on answers with the run's hello.
  A hello answer therefore always means the run's subscribers are declared (the master arms
  only after every hello), exactly as for a one-shot node;
* while a test runs (armed, running, safing) a query for another run gets a ``busy`` hello
  (``info = {"state": "busy", "run": ...}``): that master keeps waiting and says why;
* a bound daemon still waiting for its arm gives way to a master of another run (the first
  master gone before arming must not block the next one);
* after the end or abort (and the safe ramp) the run's entities are undeclared, a new
  session object is built for the next run (a fresh emulator: runs stay bit-identical to a
  one-shot node's), and the daemon is idle again;
* ``rths/*/<node>/hello`` queried with a wildcard run (``rths status``) is a health probe:
  answered at once with the state and the bound run.

``fixed_run`` (``--run-id``) binds to that run only, at once and again after every test;
``once`` (``--once``) ends after one test (the one-shot node of before).
"""

from __future__ import annotations

import json
import os
import queue
import socket
import threading
from collections.abc import Callable
from typing import Protocol

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import encode_model
from protocol.messages import Hello

BUSY_STATES = ("armed", "running", "safing")
IDLE_RUN = "-"  # the run chunk of a health answer from an unbound daemon


class RunSession(Protocol):
    """One test of a daemon: its run's entities are declared when it is built."""

    def hello(self) -> bytes: ...
    def state(self) -> str: ...
    def run(self) -> str: ...  # blocks until the test ends; returns the end reason
    def stop(self, reason: str) -> None: ...  # from another thread
    def close(self) -> None: ...  # undeclare the run's entities


class RunLobby:
    """The hello queryable of a daemon node (see the module docstring)."""

    def __init__(self, transport, node: str, config_hash: str,
                 fixed_run: str | None = None) -> None:
        self.node = node
        self.config_hash = config_hash
        self.fixed_run = fixed_run
        self._lock = threading.Lock()
        self.bound: str | None = None
        self.session: RunSession | None = None
        self._asked: queue.Queue[str | None] = queue.Queue()
        self.insecure = not transport.secure  # in every Hello
        transport.serve_pattern(f"{keys.ROOT}/*/{node}/hello", self._on_query)

    def _hello(self, info: dict) -> bytes:
        return encode_model(Hello(node=self.node, protocol_version=PROTOCOL_VERSION,
                                  config_hash=self.config_hash, pid=os.getpid(),
                                  host=socket.gethostname(), info=json.dumps(info),
                                  insecure=self.insecure))

    def health(self) -> tuple[str, dict]:
        with self._lock:
            run, sess = self.bound, self.session
        return run or IDLE_RUN, {"state": sess.state() if sess else "waiting", "run": run,
                                 "daemon": True}

    def _on_query(self, key_expr: str) -> tuple[str, bytes] | None:
        parts = key_expr.split("/")
        run = parts[1] if len(parts) == 4 else "*"
        if "*" in run or "$" in run:  # a health probe
            bound, info = self.health()
            return keys.hello(bound, self.node), self._hello(info)
        if self.fixed_run is not None and run != self.fixed_run:
            return None
        with self._lock:
            bound, sess = self.bound, self.session
        if sess is not None and bound == run:
            return keys.hello(run, self.node), sess.hello()
        if sess is not None and sess.state() in BUSY_STATES:
            return keys.hello(run, self.node), self._hello({"state": "busy", "run": bound})
        self._asked.put(run)
        if sess is not None:  # bound to another run, still waiting for its arm: give way
            sess.stop(f"a master of run {run!r} asked before run {bound!r} armed")
        return None

    def next_run(self, timeout_s: float | None = None) -> str | None:
        """Block until a master asks for a run (or ``wake()``, or ``timeout_s``: None)."""
        if self.fixed_run is not None:
            return self.fixed_run
        try:
            return self._asked.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def wake(self) -> None:
        self._asked.put(None)

    def bind(self, run: str, session: RunSession) -> None:
        with self._lock:
            self.bound, self.session = run, session
        while True:  # the queries that led here (and repeats of them) are answered now
            try:
                self._asked.get_nowait()
            except queue.Empty:
                break

    def unbind(self) -> None:
        with self._lock:
            self.bound, self.session = None, None


class Daemon:
    """Serves runs one after another through a ``RunLobby`` until stopped (or one, ``once``)."""

    def __init__(self, lobby: RunLobby, start_run: Callable[[str], RunSession], *,
                 once: bool = False, log: Callable[..., None] | None = None) -> None:
        self.lobby = lobby
        self.start_run = start_run
        self.once = once
        self.log = log or (lambda event, msg="", **kw: None)
        self._stop = threading.Event()
        self._stop_reason = ""
        self._lock = threading.Lock()
        self._session: RunSession | None = None
        self.ends: list[tuple[str, str]] = []  # (run, end reason) of every test served

    def serve(self) -> str:
        """The daemon's main loop; returns the last end reason (``once``) or the stop reason."""
        self.log("daemon_ready", run=self.lobby.fixed_run or "any",
                 mode="once" if self.once else "daemon")
        while not self._stop.is_set():
            run = self.lobby.next_run()
            if run is None or self._stop.is_set():
                break
            session = self.start_run(run)
            with self._lock:
                self._session = session
            self.lobby.bind(run, session)
            self.log("bound", run=run)
            if self._stop.is_set():  # a signal between start_run and here
                session.stop(self._stop_reason)
            try:
                reason = session.run()
            finally:
                self.lobby.unbind()
                with self._lock:
                    self._session = None
                session.close()
            self.ends.append((run, reason))
            self.log("test_end", run=run, reason=reason)
            if self.once:
                return reason
            if not self._stop.is_set():
                self.log("waiting", msg="back to waiting for the next master")
        self.log("stopped", reason=self._stop_reason)
        return self._stop_reason

    def stop(self, reason: str) -> None:
        """From a signal handler's thread: ramp the running test (if any) to safe and end."""
        self._stop_reason = reason
        self._stop.set()
        with self._lock:
            session = self._session
        if session is not None:
            session.stop(reason)
        self.lobby.wake()
