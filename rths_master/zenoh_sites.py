"""The sites over Zenoh (``rths_master.site.Sites``), stepped by the driver: ``ZenohSites``
in lockstep (every site's feedback of step k awaited by the pacer) and ``DistantSites`` over
the delay-tolerant link (targets stamped with their step's scheduled time [ns], never
waiting; each site's newest feedback to ``DistantCoupling`` by ``_DistantIntake``). Both
move their messages through the run's ``Exchange``.

``DistantSites`` and ``_DistantIntake`` take the ``rths_master.loop.MasterLoop`` (not
imported here: it imports this module): its collector, coupling, link figures, the slaves'
Status and the record's arrays by feedback seq.
"""

from __future__ import annotations

import time

from rths_master.driver import Schedule
from rths_master.exchange import Exchange
from rths_master.feedback_collector import FB_BASE, FB_END, FB_SEQ, FB_T_TX

__all__ = ["DistantSites", "ZenohSites"]


class ZenohSites:
    """The sites over Zenoh in lockstep (``rths_master.site.Sites``): step ``seq``'s targets
    out (the collector armed for its answers), the feedback the pacer waited for in, the
    step's state or recorder bundle out (``Exchange``)."""

    __slots__ = ("ex", "col", "t_send")

    def __init__(self, ex: Exchange) -> None:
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

    def __init__(self, loop, ex: Exchange, schedule: Schedule) -> None:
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

    __slots__ = ("cpl", "idx", "u_at", "meas", "got", "seen", "ahead", "n", "early",
                 "pending")

    def __init__(self, loop, cpl) -> None:
        from rths_master.distant import executed_input_index

        self.cpl = cpl
        self.idx = {st: i for i, st in enumerate(loop.collector.streams)}
        self.u_at = [executed_input_index(kind) for kind in loop.core.kinds]  # in a Feedback
        self.meas, self.got, self.seen = loop.dt_meas, loop.dt_got, loop.dt_seen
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
            due = [p for p in self.pending if p[1][FB_SEQ] <= top]
            if due:
                self.pending = [p for p in self.pending if p[1][FB_SEQ] > top]
                self._take(due, seq, top, counted=True)
        self._take(zip(arrived, msgs, strict=True), seq, top)

    def _take(self, items, seq: int, top: int, counted: bool = False) -> None:
        """``counted``: the items came back from ``pending`` (already counted early)."""
        seen = self.seen
        for it, m in items:
            i = self.idx[it[0]]
            j = m[FB_SEQ]
            if 0 < j < seen.shape[1]:  # it reached the recording (the collector's window)
                seen[i, j] = True
            if j > top:  # the master stalled behind its schedule, its slave did not
                if j <= self.n:
                    self.pending.append((it, m))
                    self.early[i] += 1
                continue
            if j < 1:
                continue
            if j > seq and not counted:  # answered before the master got there: a link
                self.early[i] += 1  # faster than its sizing
            vals = m[FB_BASE:FB_END]
            self.cpl.feedback(i, j, vals, m[self.u_at[i]], m[FB_T_TX], it[1])
            self.meas[i, j] = vals[0]
            self.got[i, j] = True
