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

import time

from protocol.codec import TARGET_I
from protocol.transport import TransportClosed
from rths_core.numerics.link import LinkDelayEstimator
from rths_slave.playout import HAVE, MISSING, OK, STALE, PlayoutBuffer
from rths_slave.supervisor import GO, Supervisor

_I_SEQ, _I_TNS = TARGET_I["seq"], TARGET_I["t_ns"]


class SlaveLink:
    """One slave's link: estimator, bounded playout buffer, extrapolation ahead."""

    __slots__ = ("dt_ns", "playout_ns", "ahead", "warmup", "est", "buf", "_base", "_held",
                 "skipped", "last_code", "seq_base", "offset_ns")

    def __init__(self, dt_s: float, playout_ms: float, ahead_steps: int, n_values: int, *,
                 capacity: int = 256, order: int = 2, max_extrapolate: int = 10,
                 window: int = 5000, warmup: int = 250,
                 orders: tuple[int, ...] | None = None) -> None:
        if playout_ms < 0 or ahead_steps < 0 or capacity <= ahead_steps or warmup < 1:
            raise ValueError("playout_ms >= 0, 0 <= ahead_steps < capacity, warmup >= 1")
        self.warmup = int(warmup)
        self.dt_ns = int(round(dt_s * 1e9))
        self.playout_ns = int(round(playout_ms * 1e6))
        self.ahead = int(ahead_steps)
        self.est = LinkDelayEstimator(window=window)
        self.buf = PlayoutBuffer(capacity, n_values, dt_s, order=order,
                                 max_extrapolate=max_extrapolate, orders=orders)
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

    def report(self) -> str:
        """One line: the forward path as this slave measured it and what its buffer did."""
        e, b = self.est, self.buf
        return (f"delay-tolerant link: forward lag p50 {e.lag_quantile_ns(0.5) * 1e-6:.1f} ms, "
                f"p99.9 {e.lag_quantile_ns(0.999) * 1e-6:.1f} ms above the fastest, jitter "
                f"{e.jitter_ns * 1e-6:.2f} ms, loss {e.loss:.2%}; playout "
                f"{self.playout_ns * 1e-6:g} ms, {self.ahead} steps ahead; {b.stale} stale, "
                f"{b.extrapolated} bridged, {b.missing} held, {self.skipped} skipped, "
                f"{b.overflow} beyond the buffer")

    def receive(self, seq: int, t_send_ns: int, t_rx_ns: int, values) -> int:
        """A target arrived: into the buffer (``rths_slave.playout`` codes: OK, STALE, ...)."""
        self.est.update(seq, t_send_ns, t_rx_ns)
        buf = self.buf
        if self.offset_ns is None and seq > buf.executed + buf.capacity // 2:
            buf.discard_through(seq - buf.capacity // 2)  # warming up: keep the newest half
        return buf.push(seq, t_send_ns, values)  # due times: t_send + offset + playout

    def next_run_ns(self) -> int | None:
        """When (the slave's clock, ns) the next seq is due: its due time plus the schedule's
        offset and the playout; None before the schedule is fixed or anything came. The
        caller ticks just after it (phase-locked: a free-running tick near the due times'
        phase would find two seqs due one tick and none the next, skipping one)."""
        if self.offset_ns is None:
            return None
        due = self.buf.next_due_ns()
        return None if due is None else due + self.offset_ns + self.playout_ns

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


def make_slave_link(link_cfg, node: str, dt_s: float) -> SlaveLink | None:
    """The ``SlaveLink`` of ``node`` for ``link_cfg`` (``rths_core.config.LinkConfig``), or
    None in lockstep."""
    if link_cfg is None or link_cfg.coupling != "delay_tolerant":
        return None
    site = link_cfg.site(node)
    ahead = site.ahead_steps(dt_s) if link_cfg.extrapolate else 0
    o = link_cfg.extrapolation_order
    return SlaveLink(dt_s, site.playout_ms, ahead, 4,
                     capacity=max(link_cfg.buffer_steps, ahead + 8), order=o,
                     max_extrapolate=link_cfg.max_extrapolate_steps,
                     orders=target_orders(o))


def target_orders(order: int) -> tuple[int, int, int, int]:
    """Extrapolation order per target value (displacement, velocity, acceleration, force):
    the configured one for the displacement, at most 1 for velocity and force, 0 (held) for
    the acceleration, whose noise an extrapolation over many steps would amplify beyond the
    table's limit (measured across 25 ms links: order 2 got targets refused)."""
    return (order, min(order, 1), 0, min(order, 1))


class DistantServe:
    """One test's serve loop of a delay-tolerant slave over the supervisor ``rt``
    (``rths_slave.supervisor.Supervisor``). Each tick:

    1. ``drain``: the target stream so far into the ``SlaveLink`` (``Supervisor.admit`` with
       gaps: targets of this test, newer than the last one; then a stale one is dropped and
       counted as late, never executed); controls and operator wakes as in lockstep;
    2. ``Supervisor.check_wake``: a lost master or an operator's STOP takes the slave safe at
       once, the watchdog when no target came in time for ``safety.watchdog_steps`` dt
       (bridged and held steps are not valid: a cut link takes it safe within that bound);
    3. ``run_due``: the seq due (``SlaveLink.tick``) through ``Supervisor.execute`` (a
       refused target held, as in lockstep);
    4. ``sleep``: to the next seq's due time plus a quarter step (phase-locked)."""

    __slots__ = ("rt", "link", "try_recv", "dt_ns", "margin_ns", "vals", "cmd", "t_next")

    def __init__(self, rt: Supervisor) -> None:
        if rt.link is None:
            raise ValueError("DistantServe needs a supervisor with a delay-tolerant link")
        self.rt = rt
        self.link: SlaveLink = rt.link
        self.try_recv = rt.chan.try_recv
        self.dt_ns = rt.dt_ns
        self.margin_ns = rt.dt_ns // 4  # past the due: the sleep's overshoot crosses no due
        self.vals = [0.0] * 4
        self.cmd = [0.0] * 4
        self.t_next = time.monotonic_ns()

    def run(self) -> None:
        rt = self.rt
        while not (self.drain() or rt.check_wake() or self.run_due()):
            self.sleep()

    def drain(self) -> bool:
        """Every message received so far (``Supervisor.take``: targets to ``admit``);
        True when the serve loop ends (a control, a wake that ends it, the transport
        closed)."""
        rt = self.rt
        try_recv, take, admit, now = self.try_recv, rt.take, self.admit, time.time_ns
        while True:
            try:
                rx = try_recv()
            except TransportClosed:
                rt.closed()
                return True
            if rx is None:
                return False
            if take(rx, now(), admit):
                return True

    def admit(self, m: list, tid: int, t_rx: int) -> bool:
        """A target of the stream, received at ``t_rx`` [ns], into the playout buffer, or
        dropped and counted: the supervisor's admission (not armed, another test's nonce, an
        old seq), stale (after its execution time: late), overflowing. Never ends the serve
        loop (False)."""
        rt = self.rt
        if rt.admit(m, tid, gaps=True) != GO:
            return False
        where = rt.values(m, tid)
        if where is None:
            return False
        v, o = where
        vals = self.vals
        vals[0], vals[1], vals[2], vals[3] = v[o], v[o + 1], v[o + 2], v[o + 3]
        seq = m[_I_SEQ]
        code = self.link.receive(seq, m[_I_TNS], t_rx, vals)
        if code == STALE:
            rt.count_late(seq)
        elif code != OK:  # beyond the buffer: dropped
            rt.dropped += 1
            rt.dropped_stale += 1
        return False

    def run_due(self) -> bool:
        """Execute and answer the seq due now, if any; True when it sent the slave safing."""
        rt, link, cmd = self.rt, self.link, self.cmd
        t_rx = time.time_ns()
        e = link.tick(t_rx, cmd)
        if not e:
            return False
        rt.begin("first target (delay-tolerant)")  # the warm-up is over: the watchdog runs
        # a target that came in time is valid for the watchdog; a bridged or held one is not
        return rt.execute(e, cmd, 0, t_rx, valid=link.last_code == HAVE)

    def sleep(self) -> None:
        """Until the next seq's due time plus ``margin_ns`` (the schedule is fixed after the
        warm-up; before it, one dt); at once after a stall of more than a step (re-anchored:
        the link's schedule catches up, the due seqs but the newest skipped)."""
        mono = time.monotonic_ns
        self.t_next += self.dt_ns
        run_ns = self.link.next_run_ns()
        if run_ns is not None:  # on the slave's clock; from the wall clock to the monotonic
            self.t_next = run_ns + self.margin_ns + (mono() - time.time_ns())
        rem = self.t_next - mono()
        if rem > 0:
            time.sleep(rem * 1e-9)
            t = mono()
            self.rt.note_oversleep(t - self.t_next, t)
        elif rem < -self.dt_ns:
            t = self.t_next = mono()
            self.rt.note_oversleep(-rem, t)  # the last tick ran this late
