"""The Zenoh master: the sites over the network, pacing, the deadline-miss policy, states.

The step itself (predict, every site's targets, correct, the safety policy, the record) is
the step core's (``rths_master.core.StepCore``), stepped by the one driver
(``rths_master.driver.Driver``); this module gives it the sites over Zenoh and the pacers.
Per step k -> k+1 (lockstep, ``ZenohSites``):
  1. ``core.predict()``; 2. publish every site's targets (seq = k+1, master send time; one
     ``Targets`` put for all sites by default);
  3. wait for every site's feedback until the deadline (afap: ``afap_timeout_s``; realtime:
     ``deadline_fraction * dt`` after the send); a missing one is a *miss* (held by the core);
  4. ``core.correct(...)``; 5. publish the recorder's bundle: the step's targets, feedbacks
     and state (``recording.mode = "all"``: the state on its own key instead);
  6. ``core.check()``; 7. realtime: sleep to the next tick t0 + (k+1) dt (sleep until
     ``spin_s`` before, then a short spin).
The delay-tolerant coupling (``DistantSites``, paced by ``driver.Schedule``) never waits:
each site's newest feedback, its force compensated for its age (``rths_master.distant``).

``MasterLoop.run`` arms, runs the driver and ``_finish``es; the pace is a pacer (``PACERS``:
``_Afap``, ``_Realtime``: how to wait for the feedback, what a silent step means, the tick);
``_Exchange`` moves one step's targets, feedback and state; ``request_stop`` is the one way
to stop the run (the driver decides why it stops). realtime: feedback comes by the
transport's callback (``Transport.subscribe_callback``) on its receive thread, which puts each
sample in per-slave slots and sets a ``threading.Event`` the loop waits on (one thread
hand-off from the socket to the loop); afap receives from a FIFO on the loop's own thread.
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
from rths_master.driver import Driver, Schedule
from rths_master.link_security import hello_replies, link_security
from rths_master.status_watch import StatusWatch, abort_until_acked

_FB = Feedback.TYPE_ID
_ST = State.TYPE_ID
_TG = Target.TYPE_ID
_BUNDLE = Bundle.TYPE_ID
_TARGETS = Targets.TYPE_ID
_SEQ = FEEDBACK_I["seq"]
_FB_BASE = FEEDBACK_I["disp_m"]
_FB_END = FEEDBACK_I["flags"] + 1  # the values: disp_m .. flags (FEEDBACK_VALUES)
_TRX = FEEDBACK_I["t_rx_ns"]
_TTX = FEEDBACK_I["t_tx_ns"]


class HandshakeError(RuntimeError):
    pass


class HandshakeCancelled(HandshakeError):
    """The handshake was given up on request (its message is the reason)."""


DT_WARMUP_STEPS = 250  # the slaves' SlaveLink warm-up: no feedback is expected before
SEQ_WINDOW = 10_000  # steps: a feedback older than this (or for a step not sent) is rejected


class FeedbackCollector:
    """Decodes feedback and keeps, per site, the one that answers the expected seq. A feedback
    whose seq is for a step not sent yet, or more than ``SEQ_WINDOW`` steps old, is no slave's
    answer (forged or corrupt): rejected and counted, neither late nor recorded.

    afap: ``collect`` receives from ``channel`` on the loop's thread. realtime: ``on_sample``
    is the transport's callback (``Transport.subscribe_callback``), run on its receive thread,
    which sets ``event`` once every site answered: one thread hand-off from the socket to the
    loop. Late (or, delay-tolerant, every) feedback is kept in ``late_items`` (stream, t_rx,
    the wire bytes: the recorder's bundle) with its decoded message in ``late_msgs`` (the
    delay-tolerant intake: decoded once) when ``keep_late``; else counted only."""

    def __init__(self, channel, run: str, sites: list[str], keep_late: bool = True) -> None:
        self.ch = channel
        n = len(sites)
        self.n = n
        self.index = {keys.feedback(run, s): i for i, s in enumerate(sites)}
        self.lock = threading.Lock()
        self.event = threading.Event()
        self.expected = -1
        self.sent = 0  # the seq of the latest target (the window's upper end, with ahead)
        self.ahead = 0  # delay-tolerant: a slave runs up to this many steps ahead of its targets
        # delay-tolerant: and further behind a stall of the master's (the slave keeps its
        # schedule): answers up to this many steps beyond ``ahead`` are kept for later
        self.stall_slack = 0
        self.got = [False] * n
        self.n_got = 0
        self.slot: list[list | None] = [None] * n
        self.raw: list[bytes] = [b""] * n
        self.t_rx = [0] * n
        self.late = [0] * n
        self.streams = tuple(f"{s}/feedback" for s in sites)
        # feedback that came too late (or twice): still forwarded to the recorder
        self.late_items: list[list] = []
        self.late_msgs: list[list] = []
        self.keep_late = keep_late
        self.rejects = RejectCounter()
        self.stopping = False  # set (with a wake) when the run must stop: collect returns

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
            top = self.sent + self.ahead + self.stall_slack
            if type(seq) is not int or not self.sent - SEQ_WINDOW <= seq <= top:
                self.rejects.add(f"{rx.key}: seq {seq} outside the window "
                                 f"[{self.sent - SEQ_WINDOW}, {top}]")
                return
            self.late[i] += 1
            if self.keep_late:
                self.late_items.append([self.streams[i], t, rx.payload])
                self.late_msgs.append(m)
            return
        self.slot[i] = m
        self.raw[i] = rx.payload
        self.t_rx[i] = t
        self.got[i] = True
        self.n_got += 1
        if self.n_got == self.n:
            self.event.set()

    def on_sample(self, rx) -> None:
        """realtime: one feedback sample, on the transport's receive thread (its receive time
        stamped there)."""
        with self.lock:
            self._take(rx, rx.t_rx_ns)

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


class _Exchange:
    """One run's transport: every site's targets out, its feedback in (into the loop's
    arrays), the step's state or recorder bundle out; counts what the recorder should log.
    Lists are built once and reused every step; a target's bytes are encoded once."""

    def __init__(self, loop: MasterLoop) -> None:
        self.loop = loop
        self.core = loop.core
        self.col = loop.collector
        names = loop.sites
        ns = len(names)
        self.ns = ns
        self.nonce = loop.nonce
        self.rtt = [loop.rtt[i] for i in range(ns)]
        self.srx = [loop.t_slave_rx[i] for i in range(ns)]
        self.stx = [loop.t_slave_tx[i] for i in range(ns)]
        self.puts = [p.put for p in loop.pub_t]
        self.put_all = loop.pub_all.put if loop.pub_all is not None else None
        self.put_state = loop.pub_state.put
        self.put_log = loop.pub_log.put if loop.pub_log is not None else None
        self.k_target = [f"{s}/target" for s in names]
        self.k_feedback = [f"{s}/feedback" for s in names]
        self.got = [False] * ns
        self.fbs: list[list] = [[] for _ in range(ns)]
        self.rtt_step = [-1] * ns
        self.enc_t: list[bytes] = [b""] * ns  # the step's Target bytes per site (bundle)
        self.items: list[list] = []  # the step's bundle items
        self.t_send = 0
        # what the recorder should log (bundle mode: the bundles' items and master/state's
        # controls; "all": every put of the master); compared on the receipt
        self.n_steps = 0
        self.fb_sent = [0] * ns
        self.late_sent: dict[str, int] = {}
        self.ctl_sends = 0

    def send_control(self, seq: int, cmd: str, reason: str) -> None:
        """A control (arm, end, abort) on every site's target key."""
        self.ctl_sends += 1
        t = time.time_ns()
        for put in self.puts:
            put(encode_control(seq, t, cmd, reason, self.nonce))

    def arm(self, start: bool = True) -> None:
        """Arm every site (the arm's reason tells its supervisor the pace), start the state
        (``start=False``: later, ``start()``, on the operator's Start)."""
        self.send_control(0, "arm", arm_reason(self.loop.pace))
        if start:
            self.start()

    def start(self) -> None:
        """The start Control on the state stream (the recorder's and the console's)."""
        self.put_state(encode_control(0, time.time_ns(), "start", "", self.nonce))

    def send_targets(self, seq: int, t_stamp: int | None = None) -> tuple[int, int]:
        """Publish step ``seq``'s targets (one ``Targets`` put, or one ``Target`` per site)
        stamped with the send time, or ``t_stamp`` (the delay-tolerant coupling: the step's
        scheduled time); returns (that stamp [ns, wall clock], send time [ns, monotonic])."""
        t_send = time.time_ns() if t_stamp is None else t_stamp
        t_mono = time.monotonic_ns()
        self.t_send = t_send
        core = self.core
        nonce = self.nonce
        if self.put_all is not None:
            self.put_all(encode_fields(_TARGETS, (seq, t_send, core.flat, nonce)))
            if self.put_log is not None:
                for i, t in enumerate(core.targets):
                    self.enc_t[i] = encode_fields(_TG, (seq, t_send, t[0], t[1], t[2], t[3],
                                                        nonce))
            return t_send, t_mono
        enc = self.enc_t
        for i, t in enumerate(core.targets):
            b = encode_fields(_TG, (seq, t_send, t[0], t[1], t[2], t[3], nonce))
            enc[i] = b
            self.puts[i](b)
        return t_send, t_mono

    def take_feedback(self, seq: int, t_send: int) -> list[bool]:
        """Step ``seq``'s feedback from the collector into the loop's arrays (RTT, the slaves'
        time stamps; bundle mode: the items, late feedback included); returns got per site."""
        col = self.col
        got = self.got
        with col.lock:
            col.expected = -1  # anything arriving from now on is late
            got[:] = col.got
            slots, t_rx, fbs, rtt_step = col.slot, col.t_rx, self.fbs, self.rtt_step
            for i in range(self.ns):
                if got[i]:
                    m = slots[i]
                    fbs[i] = m[_FB_BASE:_FB_END]
                    r = t_rx[i] - t_send
                    self.rtt[i][seq] = r
                    rtt_step[i] = r
                    self.srx[i][seq] = m[_TRX]
                    self.stx[i][seq] = m[_TTX]
                else:
                    rtt_step[i] = -1
            if self.put_log is not None:
                self._bundle_items(got, t_send, t_rx, col.raw)
        self.loop.t_send[seq] = t_send
        return got

    def _bundle_items(self, got: list[bool], t_send: int, t_rx: list[int],
                      raws: list[bytes]) -> None:
        k_t = self.k_target
        items = [[k_t[i], t_send, self.enc_t[i]] for i in range(self.ns)]
        for i in range(self.ns):
            if got[i]:
                items.append([self.k_feedback[i], t_rx[i], raws[i]])
                self.fb_sent[i] += 1
        col = self.col
        if col.late_items:
            for it in col.late_items:
                self.late_sent[it[0]] = self.late_sent.get(it[0], 0) + 1
            items.extend(col.late_items)
            col.late_items = []
            col.late_msgs = []
        self.items = items

    def bundle_arrived(self, t_send: int, arrived: list) -> None:
        """Bundle mode, delay-tolerant: this step's targets and the feedbacks ``arrived``
        since the last (counted per stream for the recorder's receipt)."""
        items = [[self.k_target[i], t_send, self.enc_t[i]] for i in range(self.ns)]
        for it in arrived:
            self.late_sent[it[0]] = self.late_sent.get(it[0], 0) + 1
        items.extend(arrived)
        self.items = items

    def publish_state(self, seq: int) -> None:
        """The corrected step's State (bundle mode: in the bundle with the exchange). Put after
        the exchange: a put while the slaves answer competes with them for the cores
        (measured: deferring it into the next step's wait made afap 0-25 % slower)."""
        t_st = time.time_ns()
        b_state = encode_fields(_ST, self.core.state_fields(t_st, self.rtt_step,
                                                            self.loop._state))
        if self.put_log is not None:
            self.items.append(["master/state", t_st, b_state])
            self.put_log(encode_fields(_BUNDLE, (seq, time.time_ns(), self.items)))
        else:
            self.put_state(b_state)
        self.n_steps += 1


class _Afap:
    """afap pacing: the next step as soon as every feedback is in, received on the loop's
    thread; a watchdog wakes the receive when no step completed for ``afap_timeout_s``."""

    def __init__(self, loop: MasterLoop) -> None:
        self.loop = loop
        self.timeout_s = loop.cfg.timing.afap_timeout_s
        self.stopped = threading.Event()

    def start(self) -> None:
        self.loop._progress_ns = time.monotonic_ns()
        threading.Thread(target=self.loop._afap_watchdog, args=(self.stopped,), daemon=True,
                         name="afap-watchdog").start()

    def begin(self, t_start_ns: int) -> None:
        pass

    def wait(self, t_sent_mono_ns: int) -> bool:
        ok = self.loop.collector.collect(self.timeout_s)
        self.loop._progress_ns = time.monotonic_ns()
        return ok

    def silent(self, got: list[bool], seq: int) -> str | None:
        """Why a step without every feedback stops the run (afap: a silent node)."""
        names = self.loop.sites
        silent = [names[i] for i in range(len(names)) if not got[i]]
        return (f"{' and '.join(silent)} silent for {self.timeout_s:.1f} s at step {seq} "
                f"(node died or hung?)") if silent else None

    def tick(self, seq: int, t_m_ns: int) -> bool:
        return False

    def stop(self) -> None:
        self.stopped.set()


class _Realtime:
    """realtime pacing: each feedback window is ``deadline_fraction * dt`` after the send (a
    receiver thread hands the feedback over); the next step at t0 + (k+1) dt (sleep until
    ``spin_s`` before, then spin); more than a period behind re-anchors the clock."""

    def __init__(self, loop: MasterLoop) -> None:
        self.col = loop.collector
        t = loop.cfg.timing
        self.dt_ns = int(round(loop.cfg.run.dt_s * 1e9))
        self.deadline_ns = int(t.deadline_fraction * self.dt_ns)
        self.spin_ns = int(t.spin_s * 1e9)
        self.t_tick = 0

    def start(self) -> None:
        pass  # the feedback comes by the transport's callback (FeedbackCollector.on_sample)

    def begin(self, t_start_ns: int) -> None:
        self.t_tick = t_start_ns

    def wait(self, t_sent_mono_ns: int) -> bool:
        # the window is measured from the send, so a step that starts late (the master was
        # descheduled) still gives the slaves their window
        rem = (t_sent_mono_ns + self.deadline_ns - time.monotonic_ns()) * 1e-9
        return self.col.event.wait(rem) if rem > 0 else self.col.event.is_set()

    def silent(self, got: list[bool], seq: int) -> str | None:
        return None  # a miss is held by the step core (timing.max_consecutive_misses)

    def tick(self, seq: int, t_m_ns: int) -> bool:
        dt_ns = self.dt_ns
        self.t_tick += dt_ns
        overran = t_m_ns - self.t_tick > dt_ns
        if overran:
            # more than a period behind: re-anchor the clock instead of running catch-up
            # steps back to back (each step keeps its full window)
            self.t_tick = t_m_ns
        mono = time.monotonic_ns
        rem = self.t_tick - mono()
        if rem > self.spin_ns:
            time.sleep((rem - self.spin_ns) * 1e-9)
        while mono() < self.t_tick:
            pass
        return overran

    def stop(self) -> None:
        pass


PACERS = {"afap": _Afap, "realtime": _Realtime}  # one pacer per pace (config run.pace)


class ZenohSites:
    """The sites over Zenoh in lockstep (``rths_master.site.Sites``): step ``seq``'s targets
    out (the collector armed for its answers), the feedback the pacer waited for in, the
    step's state or recorder bundle out (``_Exchange``)."""

    __slots__ = ("ex", "col", "t_send")

    def __init__(self, ex: _Exchange) -> None:
        self.ex = ex
        self.col = ex.col
        self.t_send = 0

    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        self.col.arm(seq)
        self.t_send, t_mono = self.ex.send_targets(seq)
        return t_mono

    def get_daq_response(self, seq: int) -> tuple[list, list[bool]]:
        got = self.ex.take_feedback(seq, self.t_send)
        return self.ex.fbs, got

    def after_step(self, seq: int) -> None:
        self.ex.publish_state(seq)

    def check(self) -> str | None:
        return None


class DistantSites:
    """The sites over the delay-tolerant link (``rths_master.site.Sites``): targets stamped
    with their step's scheduled time (``driver.Schedule``), never waiting; every feedback
    arrived since the last step to ``DistantCoupling`` (``_DistantIntake``: the newest per
    site is used, its force predicted over its age) and to the recorder's bundle; the
    coupling's abort beyond its sizing; the link's figures over time (``master/link``)."""

    __slots__ = ("loop", "ex", "col", "cpl", "intake", "schedule", "t_send")

    def __init__(self, loop: MasterLoop, ex: _Exchange, schedule: Schedule) -> None:
        self.loop = loop
        self.ex = ex
        self.col = loop.collector
        self.cpl = loop.distant
        self.intake = _DistantIntake(loop, loop.distant)
        self.schedule = schedule
        self.t_send = 0
        self.col.expected = -1  # every feedback is kept as it comes (col.late_items)

    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        self.t_send, t_mono = self.ex.send_targets(seq, self.schedule.stamp_ns(seq))
        self.col.sent = seq
        return t_mono

    def get_daq_response(self, seq: int) -> tuple[list, None]:
        col = self.col
        with col.lock:
            arrived, msgs = col.late_items, col.late_msgs
            col.late_items, col.late_msgs = [], []
        self.intake.take(arrived, msgs, seq)
        if self.ex.put_log is not None:
            self.ex.bundle_arrived(self.t_send, arrived)
        self.loop.t_send[seq] = self.t_send
        return self.cpl.rows(), None

    def after_step(self, seq: int) -> None:
        self.ex.publish_state(seq)

    def check(self) -> str | None:
        why = self.cpl.check()
        loop = self.loop
        loop.link_stats.step(loop.core.k, time.time_ns(), loop.status.latest)
        return why


class _DistantIntake:
    """The delay-tolerant master's feedback intake: each arrived feedback (a collector late
    item: stream, t_rx_ns, payload) to ``DistantCoupling`` with what its slave executed for
    its seq (``exec_disp_m`` / ``exec_force_n``), and its measured deformation into the
    record by seq (the tracking); undecodable ones and seqs out of the window are skipped (the
    collector counted them)."""

    __slots__ = ("cpl", "idx", "u_at", "meas", "got", "ahead", "n", "early", "pending")

    def __init__(self, loop: MasterLoop, cpl) -> None:
        from rths_master.distant import executed_input_index

        self.cpl = cpl
        self.idx = {st: i for i, st in enumerate(loop.collector.streams)}
        self.u_at = [executed_input_index(kind) for kind in loop.core.kinds]  # in a Feedback
        self.meas, self.got = loop.dt_meas, loop.dt_got
        self.ahead = loop.collector.ahead
        self.n = loop.n
        self.early = loop.dt_ahead
        # answers beyond ``ahead`` (the master stalled, its slaves kept their schedule): taken
        # when the master reaches them
        self.pending: list[tuple[list, list]] = []

    def take(self, arrived: list, msgs: list, seq: int) -> None:
        """The feedbacks ``arrived`` while step ``seq`` is being integrated, ``msgs`` their
        messages as the collector decoded them; one beyond ``seq + ahead`` (the master fell
        behind its schedule, its slave kept it) waits in ``pending`` until the master gets
        there, then counts as any other (before, a stall's answers were dropped: the master
        saw them as unanswered seqs the slave had run)."""
        top = min(seq + self.ahead, self.n)
        if self.pending:  # those due now first (older seqs), the others kept
            due = [p for p in self.pending if p[1][_SEQ] <= top]
            if due:
                self.pending = [p for p in self.pending if p[1][_SEQ] > top]
                self._take(due, seq, top, counted=True)
        self._take(zip(arrived, msgs, strict=True), seq, top)

    def _take(self, items, seq: int, top: int, counted: bool = False) -> None:
        """``counted``: the items came back from ``pending`` (already counted early)."""
        for it, m in items:
            i = self.idx[it[0]]
            j = m[_SEQ]
            if j > top:  # the master stalled behind its schedule, its slave did not
                if j <= self.n:
                    self.pending.append((it, m))
                    self.early[i] += 1
                continue
            if j < 1:
                continue
            if j > seq and not counted:  # answered before the master got there: a link
                self.early[i] += 1  # faster than its sizing
            vals = m[_FB_BASE:_FB_END]
            self.cpl.feedback(i, j, vals, m[self.u_at[i]], m[_TTX], it[1])
            self.meas[i, j] = vals[0]
            self.got[i, j] = True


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
        # the record's lane: the state, the bundle, the link figures and the quality samples
        # go on the data priority, not express (batched), lossless (BLOCK), so that they
        # never queue ahead of the targets and feedbacks on the real-time lane
        self.pub_state = transport.publisher(keys.state(run), realtime=False, block=True)
        # recording.mode = "bundle": the exchange's wire bytes go to the recorder in one message
        self.bundle = cfg.recording.mode == "bundle"
        self.pub_log = (transport.publisher(keys.key(run, "master", "log"), realtime=False,
                                            block=True)
                        if self.bundle else None)
        # feedback: afap receives on the loop's thread from a FIFO; realtime by the transport's
        # callback (no receiver thread of ours between the socket and the loop). Late ones are
        # kept for the recorder's bundle and the delay-tolerant intake only.
        fb_key = f"rths/{run}/*/feedback"
        keep_late = self.bundle or (cfg.link.coupling == "delay_tolerant"
                                    and self.pace == "realtime")
        self.fb_chan = (transport.subscribe(fb_key, capacity=4096) if self.pace != "realtime"
                        else None)
        self.collector = FeedbackCollector(self.fb_chan, run, self.sites, keep_late)
        if self.fb_chan is None:
            transport.subscribe_callback(fb_key, self.collector.on_sample)
        transport.serve(keys.hello(run, "master"), self._hello)
        transport.liveliness(keys.alive(run, "master"))
        self._state = [0] * len(State.model_fields)
        # the one driver of the step core; ``request_stop`` is the one way to stop the run
        self.driver = Driver(core, progress=self._on_progress, progress_every_s=progress_every_s,
                             period_ns=self.period_ns, wake=self._wake)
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
        transport.watch_liveliness(f"{keys.ROOT}/{run}/*/alive", self._liveliness)
        self._progress_ns = 0  # afap: monotonic time of the last completed step (watchdog)
        # this test's nonce, sent in the arm and carried by every target (random, never 0):
        # a slave executes only targets of the arm it is armed for
        self.nonce = secrets.randbelow((1 << 63) - 1) + 1
        # hello answers refused because their node is not the one of their key (forged)
        self.hello_rejects = RejectCounter()
        self.insecure_nodes: list[str] = []  # nodes without TLS (their link, or their word)
        self.link_security: dict[str, dict] = {}  # node -> rths_master.link_security
        # link.coupling = "delay_tolerant" (realtime): the master on its own clock, never
        # waiting, each site's newest feedback compensated for its age (docs/distributed.md)
        self.distant = None
        self.link_stats = None  # delay-tolerant: the per-site LinkStats on master/link
        if cfg.link.coupling == "delay_tolerant" and self.pace == "realtime":
            from rths_master.distant import DistantCoupling
            from rths_master.link_stats import LinkStatsSampler
            self.distant = DistantCoupling(cfg, core, start_steps=DT_WARMUP_STEPS)
            self.link_stats = LinkStatsSampler(
                self.distant, cfg.run.dt_s, cfg.link.stats_rate_hz,
                put=transport.publisher(keys.link(run), realtime=False, block=True).put)
            # a slave answers the seq it ran, its target extrapolated ahead: on a link faster
            # than its sizing that answer can come before the master sent that seq's target
            self.collector.ahead = max(cfg.link.site(s).ahead_steps(cfg.run.dt_s)
                                       for s in self.sites)
            # behind a stall of the master the slaves keep their schedule and answer seqs it
            # has not sent yet: kept (the intake's ``pending``) up to the feedback age the
            # compensation is sized for, beyond which the run aborts anyway
            self.collector.stall_slack = max(cfg.link.site(s).max_age_steps(cfg.run.dt_s)
                                             for s in self.sites)
            self.dt_meas = np.zeros((ns, n + 1))  # measured deformation by feedback seq
            self.dt_got = np.zeros((ns, n + 1), dtype=bool)
            self.dt_ahead = [0] * ns  # answers of a seq before its target was sent
        # issue 21: the integrity monitors over time on master/quality (QualitySampler)
        self.quality = None
        if core.monitors is not None:
            from rths_master.quality_stats import QualitySampler
            core.monitors.realtime = self.pace == "realtime"
            core.monitors.delay_tolerant = self.distant is not None
            self.quality = QualitySampler(
                core.monitors, cfg.acceptance.sample_rate_hz,
                put=transport.publisher(keys.quality(run), realtime=False, block=True).put,
                held=lambda: sum(self.late_targets().values()))
            self.driver.on_step = self._on_step_quality

    def _on_step_quality(self, seq: int, period_ns: int) -> None:
        """After each step the driver completed: its period to the monitors' timing
        (lockstep: the delay-tolerant master catches up on its schedule) and a Quality
        sample when one is due."""
        if self.distant is None:
            self.core.monitors.timing.period(period_ns, seq)
        self.quality.step(seq, time.time_ns())

    def _make_pacer(self):
        """The pacer of this run's pace (``PACERS``); a subclass may wrap it."""
        return PACERS[self.pace](self)

    def request_stop(self, reason: str) -> bool:
        """Stop the run after the step in progress (or before its first) with ``reason``,
        from any thread (a dead node, a slave gone safe, the operator's STOP, a signal); the
        first reason wins (True: this one). afap: the feedback receive is woken."""
        return self.driver.request_stop(reason)

    @property
    def stop_reason(self) -> str | None:
        """Why the run was asked to stop (``request_stop``), or None."""
        return self.driver.stop_reason

    def _wake(self) -> None:
        self.collector.stopping = True
        if self.fb_chan is not None:
            self.fb_chan.wake()  # afap: do not wait for a silent node's answer

    def _on_progress(self, seq: int) -> None:
        if self.progress is not None:
            self.progress(self._progress_dict(seq))

    def _on_status(self, st) -> None:
        """A site's supervisor reports safing/safe for a reason of its own (watchdog, lost
        master, a jump after late targets, plant fault, ...): the test cannot go on; stop with
        that reason."""
        if (self._running and st.node in self.sites and st.state in ("safing", "safe")
                and not st.reason.startswith(("abort", "end")) and self.stop_reason is None):
            # an operator's STOP reached the slave first: the operator's reason, as is
            self.request_stop(st.reason if st.reason.startswith("operator stop") else
                              f"{st.node} went safe: {st.reason} (at step {self.core.k})")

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
            self.request_stop(f"{node} died (liveliness lost: {what}) at step {self.core.k}")

    def _hello(self) -> bytes:
        import os
        import socket

        from protocol.codec import encode_model
        return encode_model(Hello(node="master", config_hash=self.config_hash, pid=os.getpid(),
                                  host=socket.gethostname(), info="{}",
                                  insecure=not self.t.secure))

    # -- handshake ---------------------------------------------------------------------------
    def handshake(self, need: tuple[str, ...] | None = None,
                  timeout_s: float | None = None,
                  on_event: Callable[[str, str, dict], None] | None = None,
                  cancelled: Callable[[], str | None] | None = None) -> dict[str, dict]:
        """Wait until every node in ``need`` answers its hello with our version and hash.

        ``on_event(event, node, hello)``: ``"answered"`` once per node when it first answers,
        ``"busy"`` when a daemon is in another run's test (it is waited for). ``cancelled()``:
        a reason (e.g. the user's Ctrl-C) ends the wait with ``HandshakeCancelled``."""
        timeout_s = timeout_s or self.cfg.timing.handshake_timeout_s
        need = tuple(need) if need is not None else (*self.sites, "recorder")
        t_end = time.monotonic() + timeout_s
        seen: dict[str, dict] = {}
        busy: dict[str, str] = {}
        while True:
            if cancelled is not None and (why := cancelled()):
                raise HandshakeCancelled(why)
            for key, payload, zid in hello_replies(self.t, keys.hello_all(self.run_id), 1.0):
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
                # insecure by the link the transport sees, never by the node's word alone
                sec = self.link_security[h.node] = link_security(self.t, zid, h.insecure)
                if sec["insecure"] and h.node not in self.insecure_nodes:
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
        """Arm the slaves, run every step (the driver over ``ZenohSites``, or ``DistantSites``
        on its ``Schedule``) and finish (``_finish``: end or abort, acknowledged); returns
        what happened."""
        res = RunResult(hellos=hellos or {}, misses=self.core.misses)
        pacer = self._make_pacer()
        ex = _Exchange(self)
        if self.before_start is not None:  # --wait-for-operator: arm, then the operator's
            ex.arm(start=False)              # Start (or a STOP: stop_reason set)
            self._running = True  # a slave that goes safe meanwhile stops the test
            self.before_start()
            ex.start()
            pacer.start()
        else:
            pacer.start()
            ex.arm()
        res.os_scheduling = apply_os_scheduling(self.cfg.timing.nice, self.cfg.timing.cpus)
        self._running = True
        gc.collect()
        gc.freeze()
        gc.disable()
        t_start = time.monotonic_ns()
        abort = None
        try:
            if self.distant is None:
                abort = self.driver.run(ZenohSites(ex), pacer)
            else:  # the master on its own clock (the pacer's receiver thread still runs)
                schedule = Schedule(self.cfg.run.dt_s, self.cfg.timing.spin_s)
                abort = self.driver.run(DistantSites(self, ex, schedule), schedule)
        except KeyboardInterrupt:
            abort = "interrupted by the user (Ctrl-C)"
        finally:
            pacer.stop()
            gc.enable()
            gc.unfreeze()
            res.wall_s = (time.monotonic_ns() - t_start) * 1e-9
            res.steps = self.driver.steps
            res.overruns = self.driver.overruns
            self._finish(ex, res, abort)
        if self.progress is not None:
            self.progress(self._progress_dict(res.steps) | {"done": True})
        return res

    def link_section(self, steps: int) -> dict | None:
        """The summary's ``link`` section (delay-tolerant coupling; None in lockstep): per
        site the age of the feedback against its sizing, the return path's lag, jitter and
        loss, the compensation; the actuators' tracking by feedback seq."""
        if self.distant is None:
            if self.cfg.link.coupling == "delay_tolerant":  # afap: no clock to run on
                return {"coupling": "lockstep", "configured": "delay_tolerant",
                        "why": f"the delay-tolerant coupling runs in realtime; {self.pace} "
                               "is lockstep"}
            return None
        from rths_master.summary import tracking
        out = {"coupling": "delay_tolerant", "sites": self.distant.summary(self.status.latest),
               "tracking": {}}
        n = steps + 1
        out["sizing"] = self._sizing_hints(out["sites"])
        for i, s in enumerate(self.sites):
            if self.core.kinds[i] != "actuator":
                continue
            ok = self.dt_got[i, 1:n]
            d = self.core.rec.tgt(s, "disp_m")[1:n][ok]
            out["tracking"][s] = tracking(d, self.dt_meas[i, 1:n][ok], self.cfg.run.dt_s)
        return out

    def _sizing_hints(self, sites: dict) -> list[str]:
        """Per site ``answered_ahead`` (into ``sites``) and a hint where the link's sizing does
        not fit the link: more than a tenth of a site's answers came before the master sent
        their target (its slave runs ahead of the model: forward_ms + playout_ms exceeds the
        link's delay)."""
        hints = []
        dt = self.cfg.run.dt_s
        for i, s in enumerate(self.sites):
            early, answered = self.dt_ahead[i], int(self.dt_got[i].sum())
            sites[s]["answered_ahead"] = early
            if answered and early > 0.1 * answered:
                ls = self.cfg.link.site(s)
                hints.append(
                    f"{s}: {early:,} of {answered:,} answers came before the master sent their "
                    f"target: the link is faster than its sizing (forward_ms + playout_ms = "
                    f"{ls.forward_ms + ls.playout_ms:g} ms, {ls.ahead_steps(dt)} steps ahead), "
                    "so the slave runs ahead of the model; size forward_ms to the link's "
                    "fastest one-way delay (rths latency)")
        return hints

    def _finish(self, ex: _Exchange, res: RunResult, abort: str | None) -> None:
        """End (or abort, repeated until every live slave acknowledges it) and fill ``res``."""
        self._running = False
        self._ending = True
        cmd, reason = ("abort", abort) if abort else ("end", "")
        live = [s for s in self.sites if s not in self.dead]
        if abort:
            self.abort_acks = abort_until_acked(
                self.status, live, lambda: ex.send_control(res.steps, cmd, reason), timeout_s=1.0)
        else:
            ex.send_control(res.steps, cmd, reason)
            # each slave's Status after the end carries its final counts (late_targets)
            self.status.wait_for(lambda st: all(
                n in st and st[n].state in ("safing", "safe")
                and st[n].reason.startswith("end") for n in live), 1.0)
        if self.link_stats is not None:  # the last sample: the slaves' final counts
            self.link_stats.final(res.steps, time.time_ns(), self.status.latest)
        if self.quality is not None:  # issue 21: the last sample, the slaves' final counts
            self.quality.final(res.steps, time.time_ns())
        self.pub_state.put(encode_control(res.steps, time.time_ns(), cmd, reason, self.nonce))
        res.sent = self._sent_counts(ex.n_steps, ex.fb_sent, ex.late_sent, ex.ctl_sends)
        if self.link_stats is not None:
            res.sent["master/link"] = self.link_stats.sent
        if self.quality is not None:
            res.sent["master/quality"] = self.quality.sent
        if abort:
            res.status = "aborted"
            res.abort_reason = abort
        res.amd_limit_tripped_step = self.core.amd_limit_tripped_step
        res.late = list(self.collector.late)
        res.rejected = self.collector.rejects.count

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

    def unanswered(self) -> dict[str, int]:
        """Per feedback topic, the seqs between a site's first and last answer that it never
        answered: in the delay-tolerant coupling a slave runs the newest due seq behind a
        stall and skips the others (none in lockstep, where every step waits for its
        answer)."""
        if self.distant is None:
            return {}
        out = {}
        for i, s in enumerate(self.sites):
            got = np.flatnonzero(self.dt_got[i])
            if got.size:
                n = int(got[-1] - got[0] + 1 - got.size)
                if n:
                    out[f"{s}/feedback"] = n
        return out

    def confirm_recording(self, sent: dict[str, int], summary: dict, timeout_s: float) -> dict:
        """Ask the recorder (``keys.receipt``) to drain, close and fsync its file and say what
        it wrote; returns the ``summary["recording"]`` section: sent, written, missing per
        topic, lost, error. No answer within ``timeout_s``: ``error`` says so."""
        from rths_master.summary import recording_receipt
        req = json.dumps({"sent": sent, "pace": self.pace, "summary": summary,
                          "unanswered": self.unanswered()}, default=str).encode()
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

    def summary_sections(self, res: RunResult, run_id: str) -> dict[str, dict]:
        """The summary sections only the Zenoh master knows (``build_summary(**...)``): the
        latency section's per-slave figures and counts, the master's own counts (late
        targets, rejected messages, abort acks, insecure and dead nodes) and the run id."""
        lat = self.latency_section(res.steps)
        lat.update(os_scheduling=res.os_scheduling, late_feedback=int(sum(res.late)),
                   overruns=res.overruns)
        master = {
            "late_targets": self.late_targets(),  # per site: dropped by its slave and held
            "rejected_messages": res.rejected,
            "abort_acks": self.abort_acks,
            # a Status or hello answer whose node is not the one of its key (forged): refused
            "rejected_status": self.status.rejects.count,
            "rejected_hellos": self.hello_rejects.count,
            "link_security": {n: d["how"] for n, d in sorted(self.link_security.items())},
            "insecure_nodes": sorted(set(self.insecure_nodes)
                                     | (set() if self.t.secure else {"master"})),
            "dead_nodes": sorted(self.dead),
            "dead_nodes_t_ns": dict(self.dead),  # when the master noticed (time.time_ns())
        }
        return {"latency": lat, "master": master, "run": {"run_id": run_id},
                "link": self.link_section(res.steps)}

    def late_targets(self) -> dict[str, int]:
        """Per site: late targets its supervisor dropped and held (Status ``late``, the latest
        seen; the run goes on, the master counts each as a miss)."""
        return {n: int(self.status.latest[n].late) for n in self.sites
                if n in self.status.latest}

    def close(self) -> None:
        if self.fb_chan is not None:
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
