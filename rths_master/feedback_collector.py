"""The master's feedback intake: each slave's decoded Feedback kept per site for the seq it
answers, late or repeated answers kept for the recorder (and the delay-tolerant intake),
forged or corrupt ones rejected and counted; where a decoded Feedback's fields are.

afap: ``FeedbackCollector.collect`` receives on the loop's own thread; realtime:
``FeedbackCollector.on_sample`` is the transport's callback on its receive thread.
"""

from __future__ import annotations

import threading
import time

from protocol import keys
from protocol.codec import FEEDBACK_I, DecodeError, RejectCounter, decode
from protocol.messages import Feedback
from protocol.transport import WAKE, TransportClosed

__all__ = ["FB_BASE", "FB_END", "FB_SEQ", "FB_T_RX", "FB_T_TX", "SEQ_WINDOW",
           "FeedbackCollector"]

_FB = Feedback.TYPE_ID
# where a decoded Feedback's fields are (``protocol.codec.FEEDBACK_I``)
FB_SEQ = FEEDBACK_I["seq"]
FB_BASE = FEEDBACK_I["disp_m"]  # the values: m[FB_BASE:FB_END] = disp_m .. flags
FB_END = FEEDBACK_I["flags"] + 1  # (FEEDBACK_VALUES)
FB_T_RX = FEEDBACK_I["t_rx_ns"]  # the slave's receive time [ns, its clock]
FB_T_TX = FEEDBACK_I["t_tx_ns"]  # the slave's send time [ns, its clock]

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
        seq = m[FB_SEQ]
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

