"""One run's exchange with the slaves over Zenoh (``Exchange``): per step every site's targets
out (one ``Targets`` put, or one ``Target`` per site; seq, the send time [ns], the arm's
nonce), the collector's feedback into the master's arrays (RTT and the slaves' time stamps,
ns), the step's ``State`` out or, in bundle mode, into the recorder's ``Bundle``, sent every
``bundle_steps`` steps (``recording.bundle_period_s``) or once it holds ``BUNDLE_MAX_BYTES``,
and before the end or abort; the controls (arm, start, end, abort); the counts of what the
recorder should log.
"""

from __future__ import annotations

import time

from protocol.codec import encode_control, encode_fields
from protocol.messages import Bundle, State, Target, Targets
from protocol.pace import arm_reason
from rths_master.feedback_collector import FB_BASE, FB_END, FB_T_RX, FB_T_TX

__all__ = ["AFAP_BUNDLE_PERIOD_S", "BUNDLE_MAX_BYTES", "Exchange", "bundle_period_s",
           "bundle_steps"]

_ST = State.TYPE_ID
_TG = Target.TYPE_ID
_BUNDLE = Bundle.TYPE_ID
_TARGETS = Targets.TYPE_ID
# a Bundle is sent once its messages' bytes reach this: far below the largest message a node
# accepts (``protocol.access_control.MAX_MESSAGE_BYTES``, 64 KiB), whatever the sites' number
BUNDLE_MAX_BYTES = 16_384
# ``recording.bundle_period_s`` unset, afap: one Bundle per this much of the record [s].
# Measured on this 2-core VM (afap, the paper's test; 3 alternating pairs): the recorder's
# CPU per step 88-123 -> 24-40 us; in realtime the per-step Bundle is kept: one per 0.02 s
# raised the misses at 1 kHz in 4 of 4 pairs (170-300 -> 187-541 of 20,000)
AFAP_BUNDLE_PERIOD_S = 0.02


def bundle_period_s(configured_s: float | None, pace: str) -> float:
    """The run's Bundle period [s]: ``recording.bundle_period_s`` if set, else one per step
    (0) in realtime and ``AFAP_BUNDLE_PERIOD_S`` otherwise (afap: throughput, not latency)."""
    if configured_s is not None:
        return configured_s
    return 0.0 if pace == "realtime" else AFAP_BUNDLE_PERIOD_S


def bundle_steps(period_s: float, dt_s: float) -> int:
    """Steps per recorder Bundle: round(period_s / dt_s), at least one."""
    return max(1, int(round(period_s / dt_s)))


class Exchange:
    """One run's transport: every site's targets out, its feedback in (into the loop's
    arrays), the step's state or recorder bundle out; counts what the recorder should log.
    Lists are built once and reused every step; a target's bytes are encoded once. In bundle
    mode the steps' messages gather in ``items`` (each step's targets, feedbacks, late
    feedbacks, then its state) until ``publish_state`` or ``flush_bundle`` sends them.

    ``loop``: the ``rths_master.loop.MasterLoop`` (not imported here: it imports this
    module) whose step core, collector, publishers, nonce, pace and time-stamp arrays are
    used."""

    def __init__(self, loop) -> None:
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
        # the Bundle being gathered: its items, their wire bytes, its steps and its first seq
        self.items: list[list] = []
        self.items_bytes = 0
        self.bundled = 0
        self.bundle_seq = 0
        self.bundle_steps = loop.bundle_steps or 1  # (1 in mode "all": no Bundle is sent)
        self.t_send = 0
        # what the recorder should log (bundle mode: the bundles' items and master/state's
        # controls; "all": every put of the master); compared on the receipt
        self.n_steps = 0
        self.fb_sent = [0] * ns
        self.late_sent: dict[str, int] = {}
        self.ctl_sends = 0
        self.state_buf = [0] * len(State.model_fields)  # the step's State fields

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
                    fbs[i] = m[FB_BASE:FB_END]
                    r = t_rx[i] - t_send
                    self.rtt[i][seq] = r
                    rtt_step[i] = r
                    self.srx[i][seq] = m[FB_T_RX]
                    self.stx[i][seq] = m[FB_T_TX]
                else:
                    rtt_step[i] = -1
            if self.put_log is not None:
                self._bundle_items(got, t_send, t_rx, col.raw)
        self.loop.t_send[seq] = t_send
        return got

    def _bundle_items(self, got: list[bool], t_send: int, t_rx: list[int],
                      raws: list[bytes]) -> None:
        k_t, enc = self.k_target, self.enc_t
        items = self.items
        n = 0
        for i in range(self.ns):
            items.append([k_t[i], t_send, enc[i]])
            n += len(enc[i])
        for i in range(self.ns):
            if got[i]:
                items.append([self.k_feedback[i], t_rx[i], raws[i]])
                n += len(raws[i])
                self.fb_sent[i] += 1
        col = self.col
        if col.late_items:
            self._late(col.late_items)
            col.late_items = []
            col.late_msgs = []
        self.items_bytes += n

    def bundle_arrived(self, t_send: int, arrived: list) -> None:
        """Bundle mode, delay-tolerant: this step's targets and the feedbacks ``arrived``
        since the last (counted per stream for the recorder's receipt)."""
        items, enc = self.items, self.enc_t
        for i in range(self.ns):
            items.append([self.k_target[i], t_send, enc[i]])
            self.items_bytes += len(enc[i])
        self._late(arrived)

    def _late(self, arrived: list) -> None:
        """Feedbacks taken out of the collector's late items into the bundle, counted per
        stream for the recorder's receipt."""
        sent = self.late_sent
        for it in arrived:
            sent[it[0]] = sent.get(it[0], 0) + 1
            self.items_bytes += len(it[2])
        self.items.extend(arrived)

    def publish_state(self, seq: int) -> None:
        """The corrected step's State (bundle mode: in the bundle with the exchange). Put after
        the exchange: a put while the slaves answer competes with them for the cores
        (measured: deferring it into the next step's wait made afap 0-25 % slower)."""
        t_st = time.time_ns()
        b_state = encode_fields(_ST, self.core.state_fields(t_st, self.rtt_step,
                                                            self.state_buf))
        if self.put_log is not None:
            if not self.bundled:
                self.bundle_seq = seq
            self.items.append(["master/state", t_st, b_state])
            self.items_bytes += len(b_state)
            self.bundled += 1
            if self.bundled >= self.bundle_steps or self.items_bytes >= BUNDLE_MAX_BYTES:
                self.flush_bundle()
        else:
            self.put_state(b_state)
        self.n_steps += 1

    def flush_bundle(self) -> None:
        """Send the Bundle gathered so far (if any): its seq is its first step's."""
        if self.items and self.put_log is not None:
            self.put_log(encode_fields(_BUNDLE, (self.bundle_seq, time.time_ns(), self.items)))
            self.items = []
        self.items_bytes = 0
        self.bundled = 0
