"""The lifecycle every slave daemon shares: configure -> activate -> run -> deactivate.

A slave node owns a ``SlaveLoop`` (pure step code: PID + TSC against a ``Plant``) and this
runtime connects it to a transport:

* serves its handshake (``rths/<run>/<node>/hello``) and a liveliness token;
* blocks on ``recv()`` of its target channel (targets and control arrive in order on the one
  stream), runs exactly one step of its loop per target and answers with a feedback that echoes
  the seq and carries its receive and send times;
* optional OS scheduling (``nice``, ``cpus``; env ``RTHS_NICE`` / ``RTHS_CPUS``) is applied to
  every thread when the loop starts (``rths.process.apply_os_scheduling``);
* a watchdog thread notices a silent master (no target for ``watchdog_s`` once running) and
  wakes the loop with a local abort; on abort/end the loop ramps to its safe state.
"""

from __future__ import annotations

import gc
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from typing import Protocol

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import (
    CONTROL_I,
    TARGET_I,
    TARGETS_I,
    DecodeError,
    RejectCounter,
    decode,
    encode_control,
    encode_fields,
    encode_model,
)
from protocol.messages import Control, Feedback, Hello, Target, Targets
from protocol.transport import Transport, TransportClosed
from rths.process import apply_os_scheduling


class SlaveLoop(Protocol):
    """Pure step code of a slave: no network, no clock."""

    out: list  # Feedback fields from disp_m on (see protocol.messages.Feedback), preallocated

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        """Advance the plant exactly one dt towards the target; fill ``out``."""

    def safe_step(self) -> bool:
        """One step of the ramp to the safe state; True once safe."""

    def limits(self) -> dict: ...

    # optional: "" while the plant is fine, else why the slave must go safe (e.g. the lab
    # controller over UDP is lost); the runtime then stops answering and ramps to safe
    fault: str


_TID = Target.TYPE_ID
_TSID = Targets.TYPE_ID
_CID = Control.TYPE_ID
_FB = Feedback.TYPE_ID
_I_SEQ = TARGET_I["seq"]
_I_D = TARGET_I["disp_m"]  # then vel_mps, accel_mps2, force_n, in that order
_I_VALUES = TARGETS_I["values"]
_I_CMD = CONTROL_I["command"]
_I_REASON = CONTROL_I["reason"]


class SlaveRuntime:
    def __init__(self, node: str, run: str, loop: SlaveLoop, transport: Transport,
                 config_hash: str, *, watchdog_s: float = 5.0,
                 log: Callable[[str], None] | None = None, nice: int | None = None,
                 cpus: list[int] | None = None, site_index: int = 0) -> None:
        self.node = node
        self.run_id = run
        self.loop = loop
        self.t = transport
        self.config_hash = config_hash
        self.watchdog_s = watchdog_s
        self.log = log or (lambda m: print(f"[{node}] {m}", file=sys.stderr, flush=True))
        self.state = "configured"
        self.rejects = RejectCounter()
        self.steps = 0
        self.last_rx = 0.0
        self.end_reason = ""
        self._stop_watchdog = threading.Event()
        # declared once (configure)
        # its own target stream (targets, controls) and the combined targets of all slaves
        self.own_key = keys.target(run, node)
        self.shared_key = keys.targets(run)
        # this site's four values in a Targets message (the config's site order)
        self.slot = 4 * site_index
        self.chan = transport.subscribe(f"{keys.ROOT}/{run}/*/target", capacity=4096)
        self.pub = transport.publisher(keys.feedback(run, node), block=True)
        self._self_pub = transport.publisher(keys.target(run, node), realtime=False)
        transport.serve(keys.hello(run, node), self._hello)
        transport.liveliness(keys.alive(run, node))
        self._fb = [0] * (len(Feedback.model_fields))
        self._sched = (nice, cpus)
        self.os_scheduling: dict = {}

    def _hello(self) -> bytes:
        return encode_model(Hello(
            node=self.node, protocol_version=PROTOCOL_VERSION, config_hash=self.config_hash,
            pid=os.getpid(), host=socket.gethostname(),
            info=json.dumps({"state": self.state, "limits": self.loop.limits()}),
        ))

    def _watchdog(self) -> None:
        while not self._stop_watchdog.wait(0.1):
            if self.state == "running" and time.monotonic() - self.last_rx > self.watchdog_s:
                self.log(f"no target for {self.watchdog_s:.1f} s: master lost, going safe")
                self._self_pub.put(encode_control(-1, time.time_ns(), "abort", "master silent"))
                return

    def _go_safe(self) -> None:
        n = 0
        while not self.loop.safe_step() and n < 100_000:
            n += 1

    def serve_forever(self) -> str:
        """Run until end/abort; returns the reason. The hot loop allocates nothing it keeps."""
        wd = threading.Thread(target=self._watchdog, name=f"{self.node}-watchdog", daemon=True)
        wd.start()
        self.os_scheduling = apply_os_scheduling(*self._sched)
        if self.os_scheduling:
            self.log(f"OS scheduling: {self.os_scheduling}")
        self.log("configured; waiting for targets")
        loop = self.loop
        out = loop.out
        fb = self._fb
        put = self.pub.put
        now = time.time_ns
        mono = time.monotonic
        own_key, shared_key, slot = self.own_key, self.shared_key, self.slot
        has_fault = hasattr(loop, "fault")
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            while True:
                try:
                    rx = self.chan.recv()
                except TransportClosed:
                    self.end_reason = "transport closed"
                    break
                t_rx = now()
                k = rx.key
                if k != own_key and k != shared_key:
                    continue  # another slave's own stream
                try:
                    m = decode(rx.payload)
                except DecodeError as exc:
                    self.rejects.add(str(exc))
                    continue
                tid = m[0]
                if tid == _TID or tid == _TSID:
                    if self.state != "running":
                        self.state = "running"
                    self.last_rx = mono()
                    # a Target has its fields at _I_D..; Targets has this site's four at slot..
                    if tid == _TID:
                        loop.step(m[_I_D], m[_I_D + 1], m[_I_D + 2], m[_I_D + 3])
                    else:
                        v = m[_I_VALUES]
                        if len(v) < slot + 4:
                            self.rejects.add(f"Targets with {len(v)} values: no site {slot // 4}")
                            continue
                        loop.step(v[slot], v[slot + 1], v[slot + 2], v[slot + 3])
                    fb[0] = m[_I_SEQ]
                    fb[1] = t_rx
                    fb[3:] = out
                    fb[2] = now()
                    put(encode_fields(_FB, fb))
                    self.steps += 1
                    if has_fault and loop.fault:
                        self.end_reason = f"plant fault: {loop.fault}"
                        break
                elif tid == _CID:
                    cmd = m[_I_CMD]
                    if cmd in ("end", "abort"):
                        self.end_reason = cmd if not m[_I_REASON] else f"{cmd}: {m[_I_REASON]}"
                        break
                    if cmd == "arm":
                        self.state = "armed"
                else:
                    self.rejects.add(f"unexpected message type {tid} on the target stream")
        finally:
            gc.enable()
            gc.unfreeze()
            self._stop_watchdog.set()
            self.state = "safe"
            self._go_safe()
        self.log(f"{self.end_reason}; {self.steps} steps, {self.rejects.count} rejected messages"
                 + (f" (first: {self.rejects.first[0]})" if self.rejects.first else ""))
        return self.end_reason
