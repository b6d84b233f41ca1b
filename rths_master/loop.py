"""The master's step loop: pacing, target/feedback exchange, deadline-miss policy, states.

The step itself (predict, every site's targets, correct, the safety policy, the record) is
the step core's (``rths_master.core.StepCore``); this module only moves targets and feedback
over the transport and keeps time. Per step k -> k+1:
  1. ``core.predict()``; 2. publish every site's targets (seq = k+1, master send time; one
     ``Targets`` put for all sites by default);
  3. wait for every site's feedback until the deadline (afap: ``afap_timeout_s``; realtime:
     ``deadline_fraction * dt`` after the send); a missing one is a *miss* (held by the core);
  4. ``core.correct(...)``; 5. publish the recorder's bundle: the step's targets, feedbacks
     and state (``recording.mode = "all"``: the state on its own key instead);
  6. ``core.check()``; 7. realtime: sleep to the next tick t0 + (k+1) dt (sleep until
     ``spin_s`` before, then a short spin).

Feedback is received by one thread blocking on the feedback channel (``recv()`` releases the
GIL); it hands each sample to the loop through per-slave slots and a ``threading.Event``.
Everything the loop stores goes into arrays preallocated in ``__init__``, including the four
time stamps of every exchange (master send, slave receive / send, master receive):
``latency_section`` turns them into per-slave RTT, processing time, one-way estimates and the
NTP-style clock offset (``protocol.clock``) for the summary. ``timing.nice`` / ``timing.cpus``
(optional; or env ``RTHS_NICE`` / ``RTHS_CPUS``) are applied to every thread at run start and
reported in ``RunResult.os_scheduling``.
"""

from __future__ import annotations

import gc
import json
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import (
    FEEDBACK_I,
    DecodeError,
    RejectCounter,
    decode,
    encode_control,
    encode_fields,
    to_model,
)
from protocol.messages import Bundle, Feedback, Hello, State, Target, Targets
from protocol.pace import arm_reason
from protocol.transport import WAKE, Transport, TransportClosed
from rths_core.config import Config
from rths_core.process import apply_os_scheduling
from rths_master.core import StepCore
from rths_master.status_watch import StatusWatch, abort_until_acked

_FB = Feedback.TYPE_ID
_ST = State.TYPE_ID
_TG = Target.TYPE_ID
_BUNDLE = Bundle.TYPE_ID
_TARGETS = Targets.TYPE_ID
_SEQ = FEEDBACK_I["seq"]
_FB_BASE = FEEDBACK_I["disp_m"]
_TRX = FEEDBACK_I["t_rx_ns"]
_TTX = FEEDBACK_I["t_tx_ns"]


class HandshakeError(RuntimeError):
    pass


SEQ_WINDOW = 10_000  # steps: a feedback older than this (or for a step not sent) is rejected


class FeedbackCollector:
    """Decodes feedback and keeps, per site, the one that answers the expected seq. A feedback
    whose seq is for a step not sent yet, or more than ``SEQ_WINDOW`` steps old, is no slave's
    answer (forged or corrupt): rejected and counted, neither late nor recorded."""

    def __init__(self, channel, run: str, sites: list[str]) -> None:
        self.ch = channel
        n = len(sites)
        self.n = n
        self.index = {keys.feedback(run, s): i for i, s in enumerate(sites)}
        self.lock = threading.Lock()
        self.event = threading.Event()
        self.expected = -1
        self.sent = 0  # the seq of the latest target (the window's upper end)
        self.got = [False] * n
        self.n_got = 0
        self.slot: list[list | None] = [None] * n
        self.raw: list[bytes] = [b""] * n
        self.t_rx = [0] * n
        self.late = [0] * n
        self.streams = tuple(f"{s}/feedback" for s in sites)
        # feedback that came too late (or twice): still forwarded to the recorder
        self.late_items: list[list] = []
        self.rejects = RejectCounter()
        self.stopping = False  # set (with a wake) when the run must stop: collect returns
        self.thread = threading.Thread(target=self._run, name="feedback-rx", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def arm(self, seq: int) -> None:
        with self.lock:
            self.expected = seq
            self.sent = seq
            got = self.got
            for i in range(self.n):
                got[i] = False
            self.n_got = 0
            self.event.clear()

    def _take(self, rx, t: int) -> None:
        """Decode one sample and keep it if it answers the expected seq (caller holds the lock
        where another thread reads the slots)."""
        i = self.index.get(rx.key)
        if i is None:
            return
        try:
            m = decode(rx.payload, expect=_FB)
        except DecodeError as exc:
            self.rejects.add(f"{rx.key}: {exc}")
            return
        seq = m[_SEQ]
        if seq != self.expected or self.got[i]:
            if type(seq) is not int or not self.sent - SEQ_WINDOW <= seq <= self.sent:
                self.rejects.add(f"{rx.key}: seq {seq} outside the window "
                                 f"[{self.sent - SEQ_WINDOW}, {self.sent}]")
                return
            self.late[i] += 1
            self.late_items.append([self.streams[i], t, rx.payload])
            return
        self.slot[i] = m
        self.raw[i] = rx.payload
        self.t_rx[i] = t
        self.got[i] = True
        self.n_got += 1
        if self.n_got == self.n:
            self.event.set()

    def _run(self) -> None:
        """Receiver thread (realtime pacing): hands the feedback to the loop via the slots."""
        now = time.time_ns
        lock = self.lock
        while True:
            try:
                rx = self.ch.recv()
            except TransportClosed:
                return
            t = now()
            with lock:
                self._take(rx, t)

    def collect(self, timeout_s: float) -> bool:
        """afap pacing: receive on the calling thread (no hand-off between threads) until every
        site's feedback of the expected seq is in; False after ``timeout_s`` without them (a
        watchdog ``wake()``s the channel so a silent slave cannot block this forever)."""
        now = time.time_ns
        mono = time.monotonic
        t_end = mono() + timeout_s
        recv = self.ch.recv
        n = self.n
        while self.n_got < n:
            try:
                rx = recv()
            except TransportClosed:
                return False
            if rx is WAKE:
                if self.stopping or mono() >= t_end:
                    return False
                continue
            self._take(rx, now())
        return True


@dataclass
class RunResult:
    status: str = "completed"
    abort_reason: str | None = None
    steps: int = 0
    misses: list[int] = field(default_factory=list)  # per site, config order
    late: list[int] = field(default_factory=list)
    rejected: int = 0
    overruns: int = 0  # realtime: times the loop fell more than a period behind its clock
    wall_s: float = 0.0
    hellos: dict = field(default_factory=dict)
    amd_limit_tripped_step: int | None = None  # first step the AMD limit sensor cut the motor
    os_scheduling: dict = field(default_factory=dict)  # what apply_os_scheduling set
    # what the recorder should have logged, per topic under rths/<run>/ (through the end/abort)
    sent: dict = field(default_factory=dict)


class MasterLoop:
    def __init__(self, cfg: Config, core: StepCore, transport: Transport, run: str,
                 config_hash: str, *, pace: str | None = None,
                 progress: Callable[[dict], None] | None = None,
                 progress_every_s: float = 0.25) -> None:
        self.cfg = cfg
        self.core = core
        self.t = transport
        self.run_id = run
        self.config_hash = config_hash
        self.pace = pace or cfg.run.pace
        self.progress = progress
        self.progress_every_s = progress_every_s
        self.sites = list(core.names)
        ns = len(self.sites)
        n = core.n_steps
        self.n = n
        self.rec = core.rec
        self.rtt = np.full((ns, n + 1), -1, dtype=np.int64)
        self.period_ns = np.zeros(n + 1, dtype=np.int64)
        # the four time stamps of every exchange (protocol.clock): t1 master send, t2/t3 slave
        # receive/send (slave clock), t4 = t1 + rtt
        self.t_send = np.zeros(n + 1, dtype=np.int64)
        self.t_slave_rx = np.zeros((ns, n + 1), dtype=np.int64)
        self.t_slave_tx = np.zeros((ns, n + 1), dtype=np.int64)
        # declared once
        self.pub_t = [transport.publisher(keys.target(run, s), block=True) for s in self.sites]
        self.combined = cfg.timing.combined_targets
        self.pub_all = (transport.publisher(keys.targets(run), block=True) if self.combined
                        else None)
        self.pub_state = transport.publisher(keys.state(run), block=True)
        # recording.mode = "bundle": the exchange's wire bytes go to the recorder in one message
        self.bundle = cfg.recording.mode == "bundle"
        self.pub_log = (transport.publisher(keys.key(run, "master", "log"), block=True)
                        if self.bundle else None)
        self.fb_chan = transport.subscribe(f"rths/{run}/*/feedback", capacity=4096)
        self.collector = FeedbackCollector(self.fb_chan, run, self.sites)
        transport.serve(keys.hello(run, "master"), self._hello)
        transport.liveliness(keys.alive(run, "master"))
        self._state = [0] * len(State.model_fields)
        self.stop_reason: str | None = None  # set from another thread to stop the run
        # --wait-for-operator: called after the arm, returns once the operator's Start (or a
        # STOP: stop_reason set) came (rths.nodes with rths.operator.OperatorWatch)
        self.before_start: Callable[[], None] | None = None
        # the slaves' supervisors: a slave that goes safe on its own stops the run at once;
        # the abort's acknowledgements
        self._running = False
        self.status = StatusWatch(transport, run, on_status=self._on_status)
        self.abort_acks: dict[str, str] = {}
        self.dead: dict[str, int] = {}  # node -> time.time_ns() its liveliness token went
        self._alive: set[str] = set()
        self._ending = False  # end/abort sent: slaves leaving now are not dead nodes
        self._watched = (*self.sites, "recorder")
        if hasattr(transport, "watch_liveliness"):
            transport.watch_liveliness(f"{keys.ROOT}/{run}/*/alive", self._liveliness)
        self._progress_ns = 0  # afap: monotonic time of the last completed step (watchdog)
        # this test's nonce, sent in the arm and carried by every target (random, never 0):
        # a slave executes only targets of the arm it is armed for
        self.nonce = secrets.randbelow((1 << 63) - 1) + 1
        # hello answers refused because their node is not the one of their key (forged)
        self.hello_rejects = RejectCounter()
        self.insecure_nodes: list[str] = []  # nodes whose hello says they run without TLS

    def _on_status(self, st) -> None:
        """A site's supervisor reports safing/safe for a reason of its own (watchdog, lost
        master, a jump after late targets, plant fault, ...): the test cannot go on; stop with
        that reason."""
        if (self._running and st.node in self.sites and st.state in ("safing", "safe")
                and not st.reason.startswith(("abort", "end")) and self.stop_reason is None):
            # an operator's STOP reached the slave first: the operator's reason, as is
            self.stop_reason = (st.reason if st.reason.startswith("operator stop") else
                                f"{st.node} went safe: {st.reason} (at step {self.core.k})")
            self.collector.stopping = True
            self.fb_chan.wake()

    def _liveliness(self, key: str, alive: bool) -> None:
        """A node's liveliness token came or went (Zenoh notices a dead process within ms): a
        node of the test that is gone once seen stops the run with a true reason."""
        try:
            node = keys.split(key)[1]
        except ValueError:
            return
        if node not in self._watched:
            return
        if alive:
            self._alive.add(node)
        elif node in self._alive and node not in self.dead and not self._ending:
            self.dead[node] = time.time_ns()
            if node == "recorder" and not self.cfg.recording.required:
                return
            what = "the recording stopped" if node == "recorder" else "its session is gone"
            self.stop_reason = (f"{node} died (liveliness lost: {what}) at step "
                                f"{self.core.k}")
            self.collector.stopping = True
            self.fb_chan.wake()  # afap: do not wait for the silent node's answer

    def _hello(self) -> bytes:
        import os
        import socket

        from protocol.codec import encode_model
        return encode_model(Hello(node="master", config_hash=self.config_hash, pid=os.getpid(),
                                  host=socket.gethostname(), info="{}",
                                  insecure=not getattr(self.t, "secure", False)))

    # -- handshake ---------------------------------------------------------------------------
    def handshake(self, need: tuple[str, ...] | None = None,
                  timeout_s: float | None = None,
                  on_event: Callable[[str, str, dict], None] | None = None) -> dict[str, dict]:
        """Wait until every node in ``need`` answers its hello with our version and hash.

        ``on_event(event, node, hello)``: ``"answered"`` once per node when it first answers,
        ``"busy"`` when a daemon is in another run's test (it is waited for)."""
        timeout_s = timeout_s or self.cfg.timing.handshake_timeout_s
        need = tuple(need) if need is not None else (*self.sites, "recorder")
        t_end = time.monotonic() + timeout_s
        seen: dict[str, dict] = {}
        busy: dict[str, str] = {}
        while True:
            for key, payload in self.t.query(keys.hello_all(self.run_id), timeout_s=1.0):
                try:
                    h = to_model(decode(payload, expect=Hello.TYPE_ID))
                    key_node = keys.split(key)[1]
                except (DecodeError, ValueError):
                    continue
                if h.node != key_node:
                    # a node is the key its certificate may write, never a payload's claim
                    self.hello_rejects.add(f"{key}: hello names node {h.node!r}")
                    continue
                if h.node == "master":
                    continue
                if h.protocol_version != PROTOCOL_VERSION:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) speaks protocol "
                        f"v{h.protocol_version}, the master v{PROTOCOL_VERSION}: refusing to start")
                if h.config_hash != self.config_hash:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) runs config {h.config_hash}, the "
                        f"master {self.config_hash}: the nodes were given different configs; "
                        f"refusing to start")
                info = hello_info(h.info)
                if info.get("state") == "busy":  # a daemon in another run's test
                    if busy.get(h.node) != info.get("run") and on_event is not None:
                        on_event("busy", h.node, h.model_dump())
                    busy[h.node] = str(info.get("run"))
                    continue
                if h.node not in seen and on_event is not None:
                    on_event("answered", h.node, h.model_dump())
                seen[h.node] = h.model_dump()
                if h.insecure and h.node not in self.insecure_nodes:
                    self.insecure_nodes.append(h.node)
            missing = [n for n in need if n not in seen]
            if not missing:
                return seen
            if time.monotonic() > t_end:
                if busy and all(n in busy for n in missing):
                    raise HandshakeError(
                        f"{', '.join(f'{n} (in run {busy[n]!r})' for n in missing)} still busy "
                        f"with another test after {timeout_s:.0f} s")
                raise HandshakeError(
                    f"no answer from {', '.join(missing)} within {timeout_s:.0f} s "
                    f"(run {self.run_id!r}); check that they run with the same run id and that "
                    f"{_reach(self.cfg)} are reachable")
            time.sleep(0.05)

    # -- run ---------------------------------------------------------------------------------
    def run(self, hellos: dict | None = None) -> RunResult:
        cfg = self.cfg
        core = self.core
        names = self.sites
        ns = len(names)
        res = RunResult(hellos=hellos or {}, misses=core.misses)
        col = self.collector
        realtime = self.pace == "realtime"
        wd_stop = threading.Event()
        if realtime:
            col.start()
        else:
            self._progress_ns = time.monotonic_ns()
            threading.Thread(target=self._afap_watchdog, args=(wd_stop,), daemon=True,
                             name="afap-watchdog").start()
        for p in self.pub_t:  # the arm tells the slaves' supervisors the pace
            p.put(encode_control(0, time.time_ns(), "arm", arm_reason(self.pace), self.nonce))
        if self.before_start is not None:  # the operator's Start (or STOP)
            self._running = True  # a slave going safe meanwhile stops the test
            self.before_start()
        self.pub_state.put(encode_control(0, time.time_ns(), "start", "", self.nonce))
        # what the recorder should log (bundle mode: the bundles' items and master/state's
        # controls; "all": every put of the master); counted here, compared on the receipt
        n_steps_sent = 0
        fb_sent = [0] * ns
        late_sent: dict[str, int] = {}
        ctl_sends = [1]  # the arm on each site's target key
        rtt = [self.rtt[i] for i in range(ns)]
        srx = [self.t_slave_rx[i] for i in range(ns)]
        stx = [self.t_slave_tx[i] for i in range(ns)]
        t_sends = self.t_send
        periods = self.period_ns
        targets, flat = core.targets, core.flat
        puts = [p.put for p in self.pub_t]
        put_s = self.pub_state.put
        bundle = self.bundle
        combined = self.combined
        put_all = self.pub_all.put if self.pub_all is not None else None
        put_log = self.pub_log.put if self.pub_log is not None else None
        k_target = [f"{s}/target" for s in names]
        k_feedback = [f"{s}/feedback" for s in names]
        state = self._state
        now = time.time_ns
        mono = time.monotonic_ns
        dt_ns = int(round(cfg.run.dt_s * 1e9))
        deadline_ns = int(cfg.timing.deadline_fraction * dt_ns)
        spin_ns = int(cfg.timing.spin_s * 1e9)
        afap_timeout = cfg.timing.afap_timeout_s
        got = [False] * ns
        fbs: list[list] = [[] for _ in range(ns)]
        rtt_step = [-1] * ns
        wait = col.event.wait
        sleep = time.sleep
        progress = self.progress
        prog_every_ns = int(self.progress_every_s * 1e9)
        next_prog = mono() + prog_every_ns
        n = self.n
        nonce = self.nonce
        abort = self.stop_reason  # a STOP before the start: no step at all
        res.os_scheduling = apply_os_scheduling(cfg.timing.nice, cfg.timing.cpus)
        self._running = True
        gc.collect()
        gc.freeze()
        gc.disable()
        t_start = mono()
        t_tick = t_start
        t_prev = t_start
        try:
            for _ in range(n if abort is None else 0):
                seq = core.predict()
                col.arm(seq)
                t_send = now()
                t_sent_mono = mono()
                if combined:
                    put_all(encode_fields(_TARGETS, (seq, t_send, flat, nonce)))
                else:
                    for i in range(ns):
                        t = targets[i]
                        puts[i](encode_fields(_TG, (seq, t_send, t[0], t[1], t[2], t[3],
                                                    nonce)))
                if realtime:
                    # the feedback window is measured from the send, so a step that starts
                    # late (the master was descheduled) still gives the slaves their window
                    rem = (t_sent_mono + deadline_ns - mono()) * 1e-9
                    ok = wait(rem) if rem > 0 else col.event.is_set()
                else:
                    ok = col.collect(afap_timeout)
                    self._progress_ns = mono()
                with col.lock:
                    col.expected = -1  # anything arriving from now on is late
                    got[:] = col.got
                    slots = col.slot
                    t_rx = col.t_rx
                    raws = col.raw
                    for i in range(ns):
                        if got[i]:
                            m = slots[i]
                            fbs[i] = m[_FB_BASE:]
                            r = t_rx[i] - t_send
                            rtt[i][seq] = r
                            rtt_step[i] = r
                            srx[i][seq] = m[_TRX]
                            stx[i][seq] = m[_TTX]
                        else:
                            rtt_step[i] = -1
                    if bundle:
                        items = [[k_target[i], t_send,
                                  encode_fields(_TG, (seq, t_send, *targets[i], nonce))]
                                 for i in range(ns)]
                        for i in range(ns):
                            if got[i]:
                                items.append([k_feedback[i], t_rx[i], raws[i]])
                                fb_sent[i] += 1
                        if col.late_items:
                            for it in col.late_items:
                                late_sent[it[0]] = late_sent.get(it[0], 0) + 1
                            items.extend(col.late_items)
                            col.late_items = []
                t_sends[seq] = t_send
                core.correct(fbs, got)
                # published here, after the exchange: a put while the slaves answer competes
                # with them for the two cores (measured: deferring it into the next step's
                # wait made afap 0-25 % slower). Bundle mode: the state travels in the bundle,
                # so the master makes two puts per step (targets, bundle)
                t_st = now()
                b_state = encode_fields(_ST, core.state_fields(t_st, rtt_step, state))
                if bundle:
                    items.append(["master/state", t_st, b_state])
                    put_log(encode_fields(_BUNDLE, (seq, now(), items)))
                else:
                    put_s(b_state)
                n_steps_sent += 1
                res.steps = seq
                if self.stop_reason is not None:  # a dead node: the truest reason first
                    abort = self.stop_reason
                    break
                abort = core.check()
                if abort is not None:
                    if not ok and not realtime and not all(got):
                        silent = [names[i] for i in range(ns) if not got[i]]
                        abort = (f"{' and '.join(silent)} silent for {afap_timeout:.1f} s "
                                 f"at step {seq} (node died or hung?)")
                    break
                if not ok and not realtime:
                    silent = [names[i] for i in range(ns) if not got[i]]
                    abort = (f"{' and '.join(silent)} silent for {afap_timeout:.1f} s at step "
                             f"{seq} (node died or hung?)")
                    break
                if self.stop_reason is not None:
                    abort = self.stop_reason
                    break
                t_m = mono()
                periods[seq] = t_m - t_prev
                t_prev = t_m
                if progress is not None and t_m >= next_prog:
                    next_prog = t_m + prog_every_ns
                    progress(self._progress_dict(seq))
                if realtime:
                    t_tick += dt_ns
                    if t_m - t_tick > dt_ns:
                        # more than a period behind: re-anchor the clock instead of running
                        # catch-up steps back to back (each step keeps its full window)
                        res.overruns += 1
                        t_tick = t_m
                    rem = t_tick - mono()
                    if rem > spin_ns:
                        sleep((rem - spin_ns) * 1e-9)
                    while mono() < t_tick:
                        pass
        except KeyboardInterrupt:
            abort = "interrupted by the user (Ctrl-C)"
        finally:
            wd_stop.set()
            self._running = False
            self._ending = True
            gc.enable()
            gc.unfreeze()
            res.wall_s = (mono() - t_start) * 1e-9
            cmd, reason = ("abort", abort) if abort else ("end", "")

            def send() -> None:
                t = now()
                ctl_sends[0] += 1
                for p in self.pub_t:
                    p.put(encode_control(res.steps, t, cmd, reason or "", nonce))

            if abort:  # repeated until every live slave's supervisor acknowledges it
                live = [s for s in names if s not in self.dead]
                self.abort_acks = abort_until_acked(self.status, live, send, timeout_s=1.0)
            else:
                send()
                # each slave's Status after the end carries its final counts (late_targets)
                live = [s for s in names if s not in self.dead]
                self.status.wait_for(lambda st: all(
                    n in st and st[n].state in ("safing", "safe")
                    and st[n].reason.startswith("end") for n in live), 1.0)
            self.pub_state.put(encode_control(res.steps, now(), cmd, reason or "", nonce))
            res.sent = self._sent_counts(n_steps_sent, fb_sent, late_sent, ctl_sends[0])
        if abort:
            res.status = "aborted"
            res.abort_reason = abort
        res.amd_limit_tripped_step = core.amd_limit_tripped_step
        res.late = list(col.late)
        res.rejected = col.rejects.count
        if progress is not None:
            progress(self._progress_dict(res.steps) | {"done": True})
        return res

    def _sent_counts(self, steps: int, fb_sent: list[int], late_sent: dict[str, int],
                     ctl_sends: int) -> dict[str, int]:
        """Messages the recorder should have logged per topic (under ``rths/<run>/``): in
        bundle mode each step's targets, feedbacks (late ones included) and state, plus the
        start and the end/abort on ``master/state``; with ``recording.mode = "all"`` what the
        master put (targets, controls, states; the slaves' own messages are theirs)."""
        sent: dict[str, int] = {"master/state": steps + 2}
        if self.bundle:
            for i, s in enumerate(self.sites):
                sent[f"{s}/target"] = steps
                n_fb = fb_sent[i] + late_sent.get(f"{s}/feedback", 0)
                if n_fb:
                    sent[f"{s}/feedback"] = n_fb
            return sent
        for s in self.sites:
            sent[f"{s}/target"] = ctl_sends + (0 if self.combined else steps)
        if self.combined:
            sent["slaves/target"] = steps
        return sent

    def confirm_recording(self, sent: dict[str, int], summary: dict, timeout_s: float) -> dict:
        """Ask the recorder (``keys.receipt``) to drain, close and fsync its file and say what
        it wrote; returns the ``summary["recording"]`` section: sent, written, missing per
        topic, lost, error. No answer within ``timeout_s``: ``error`` says so."""
        from rths_master.summary import recording_receipt
        req = json.dumps({"sent": sent, "pace": self.pace, "summary": summary},
                         default=str).encode()
        t0 = time.monotonic()
        replies = self.t.query(keys.receipt(self.run_id), timeout_s=timeout_s, payload=req)
        reply = None
        for _key, payload in replies:
            try:
                reply = json.loads(payload)
            except (ValueError, TypeError):
                continue
            if isinstance(reply, dict):
                break
            reply = None
        return recording_receipt(sent, reply, time.monotonic() - t0, timeout_s)

    def latency_section(self, steps: int) -> dict:
        """Per-slave RTT, processing time, one-way estimates and clock offset (protocol.clock)
        over steps 1..``steps``; the summary's ``latency.per_slave``."""
        from protocol.clock import exchange_stats
        per = {}
        for i, name in enumerate(self.sites):
            r = self.rtt[i, 1:steps + 1]
            ok = r >= 0
            t1 = self.t_send[1:steps + 1][ok]
            per[name] = exchange_stats(t1, self.t_slave_rx[i, 1:steps + 1][ok],
                                       self.t_slave_tx[i, 1:steps + 1][ok], t1 + r[ok])
        p = self.period_ns[1:steps + 1]
        p = p[p > 0] * 1e-6
        jitter = {"period_jitter_ms": float(np.std(p)) if p.size else 0.0,
                  "period_max_dev_ms": (float(np.abs(p - self.cfg.run.dt_s * 1e3).max())
                                        if p.size else 0.0)}
        return {"per_slave": per, **jitter}

    def _afap_watchdog(self, stop: threading.Event) -> None:
        """afap: wake the blocked feedback receive once no step has completed for
        ``afap_timeout_s``, so a dead or hung slave is noticed (``collect`` then times out)."""
        timeout_ns = int(self.cfg.timing.afap_timeout_s * 1e9)
        period = min(0.05, self.cfg.timing.afap_timeout_s / 5)
        while not stop.wait(period):
            if time.monotonic_ns() - self._progress_ns > timeout_ns:
                self.fb_chan.wake()
                self._progress_ns = time.monotonic_ns()

    def _progress_dict(self, seq: int) -> dict:
        dt = self.cfg.run.dt_s
        r = self.rtt[:, seq]
        return {
            "step": int(seq), "steps": int(self.n), "t_s": seq * dt,
            "drift_mm": float(self.rec.x[seq, 0] * 1e3),
            "rtt_ms": float(r.max() * 1e-6),
            "misses": int(sum(self.core.misses)),
        }

    def late_targets(self) -> dict[str, int]:
        """Per site: late targets its supervisor dropped and held (Status ``late``, the latest
        seen; the run goes on, the master counts each as a miss)."""
        return {n: int(self.status.latest[n].late) for n in self.sites
                if n in self.status.latest}

    def close(self) -> None:
        self.fb_chan.close()
        self.status.close()


def _reach(cfg: Config) -> str:
    net = cfg.network
    if net.mode == "client":
        return f"the routers {net.connect}"
    return f"the endpoints {net.endpoints}"


def hello_info(text: str) -> dict:
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, TypeError):
        return {}
    return d if isinstance(d, dict) else {}


def dump_progress_jsonl(d: dict) -> None:
    print(json.dumps(d), flush=True)
