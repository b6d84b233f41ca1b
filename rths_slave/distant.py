"""The slave's end of a delay-tolerant link: targets into the playout buffer with their due
time on the slave's own clock, and one execution per tick of that clock, run ``ahead`` steps
by extrapolation (docs/distributed.md). Pure: the caller passes every time (int ns, the
slave's clock) and owns the loop and the supervisor's rules around it.

    receive(seq, t_send_ns, t_rx_ns, values)   into the buffer; the estimator's lag
    tick(t_ns, out) -> seq or 0                the next seq is due: taken from the buffer
                                               (or bridged), then extrapolated ``ahead``
                                               steps; ``out`` holds what to execute for the
                                               returned seq (0: nothing due yet)

    due(s) = t_send(s) + offset + playout       offset: the estimator's floor (clock offset
                                                + fastest forward delay) after ``warmup``
                                                targets, then fixed: the schedule does not
                                                move with the floor (a faster route only
                                                fills the buffer, a slower one makes targets
                                                stale and the master's feedback older)
"""

from __future__ import annotations

from rths_core.numerics.link import LinkDelayEstimator
from rths_slave.playout import HAVE, MISSING, PlayoutBuffer


class SlaveLink:
    """One slave's link: estimator, bounded playout buffer, extrapolation ahead."""

    __slots__ = ("dt_ns", "playout_ns", "ahead", "warmup", "est", "buf", "_base", "_held",
                 "skipped", "last_code", "seq_base", "offset_ns")

    def __init__(self, dt_s: float, playout_ms: float, ahead_steps: int, n_values: int, *,
                 capacity: int = 256, order: int = 2, max_extrapolate: int = 10,
                 window: int = 5000, warmup: int = 250) -> None:
        if playout_ms < 0 or ahead_steps < 0 or capacity <= ahead_steps or warmup < 1:
            raise ValueError("playout_ms >= 0, 0 <= ahead_steps < capacity, warmup >= 1")
        self.warmup = int(warmup)
        self.dt_ns = int(round(dt_s * 1e9))
        self.playout_ns = int(round(playout_ms * 1e6))
        self.ahead = int(ahead_steps)
        self.est = LinkDelayEstimator(window=window)
        self.buf = PlayoutBuffer(capacity, n_values, dt_s, order=order,
                                 max_extrapolate=max_extrapolate)
        self._base = [0.0] * n_values  # the target the extrapolation starts from
        self._held = [0.0] * n_values
        self.reset()

    def reset(self) -> None:
        self.est.reset()
        self.buf.reset()
        self.skipped = 0
        self.last_code = HAVE
        self.seq_base = 0  # the seq of the target executed (before ``ahead``)
        self.offset_ns: int | None = None  # the schedule's offset, fixed after the warm-up

    def receive(self, seq: int, t_send_ns: int, t_rx_ns: int, values) -> int:
        """A target arrived: into the buffer (``rths_slave.playout`` codes: OK, STALE, ...)."""
        self.est.update(seq, t_send_ns, t_rx_ns)
        buf = self.buf
        if self.offset_ns is None and seq > buf.executed + buf.capacity // 2:
            buf.discard_through(seq - buf.capacity // 2)  # warming up: keep the newest half
        return buf.push(seq, t_send_ns, values)  # due times: t_send + offset + playout

    def tick(self, t_ns: int, out: list) -> int:
        """One tick of the slave's clock at ``t_ns``: the seq to execute now (0: none due),
        its values in ``out``. More than one seq due (a stall) runs the newest due and counts
        the others as skipped (not counted at the start, after the warm-up)."""
        buf = self.buf
        start = self.offset_ns is None
        if start:
            if self.est.received < self.warmup:
                return 0
            self.offset_ns = self.est.floor_ns
        lead = self.offset_ns + self.playout_ns
        due = buf.next_due_ns()
        if due is None or due + lead > t_ns:
            return 0
        base = self._base
        code = buf.take(base)
        while True:  # behind (a stall, or the start): run the newest due, skip the others
            nxt = buf.next_due_ns()
            if nxt is None or nxt + lead > t_ns:
                break
            code = buf.take(base)
            if not start:
                self.skipped += 1
        self.last_code = code
        s = buf.executed
        self.seq_base = s
        h = self.ahead
        if code == MISSING:  # beyond the bridge: hold what ran last
            for i in range(len(out)):
                out[i] = self._held[i]
        elif h == 0 or buf.extrap.seq < 0:
            for i in range(len(out)):
                out[i] = base[i]
        else:
            buf.extrap.predict(h + s - buf.extrap.seq, out)
        held = self._held
        for i in range(len(out)):
            held[i] = out[i]
        return s + h
