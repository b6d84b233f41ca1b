"""The supervisor's lockstep serve strategy: one step of the slave's loop per valid target,
as it arrives (blocking on the target channel), answered at once.

Per target (``SlaveRuntime.admit``, without gaps): idle or another test's nonce -> dropped;
not the next seq -> safing. Realtime only, then freshness: ``lag = (t_rx - t_send) -
min(t_rx - t_send)``; ``lag > fresh_steps`` dt -> late: dropped, the command held for that dt
and answered flagged ``FLAG_HELD`` (``SlaveRuntime.count_late``, ``hold``); a target arriving
after the watchdog's bound -> safing. Else ``SlaveRuntime.execute``.
"""

from __future__ import annotations

import time

from protocol.codec import TARGET_I
from protocol.messages import FLAG_HELD
from protocol.transport import WAKE, TransportClosed
from rths_slave.supervisor import END, GO, SKIP, Supervisor

_I_SEQ, _I_TNS = TARGET_I["seq"], TARGET_I["t_ns"]


class LockstepServe:
    """One lockstep serve loop over the supervisor ``rt``, until a message ends it."""

    __slots__ = ("rt", "realtime")

    def __init__(self, rt: Supervisor) -> None:
        self.rt = rt
        self.realtime = rt.pace == "realtime"

    def run(self) -> None:
        rt = self.rt
        recv, now, take, on_target = rt.chan.recv, time.time_ns, rt.take, self.on_target
        while True:
            try:
                rx = recv()
            except TransportClosed:
                rt.closed()
                return
            if take(rx, now(), on_target):
                return
            if rx is WAKE and self.realtime and self.poll_to_watchdog():
                return

    def poll_to_watchdog(self) -> bool:
        """Woken ahead of the watchdog's bound (``rt.early_ns``): poll the channel up
        to it, taking what comes, and go safing at the bound itself. Back to blocking as
        soon as a valid target moved the bound away. True when the loop ends."""
        rt = self.rt
        try_recv, mono, on_target = rt.chan.try_recv, time.monotonic_ns, self.on_target
        while True:
            left = rt.watchdog_left_ns(mono())
            if left is None or left > rt.early_ns:
                return False
            if left <= 0:
                return rt.check_wake()
            try:
                rx = try_recv()
            except TransportClosed:
                rt.closed()
                return True
            if rx is not None:
                if rt.take(rx, time.time_ns(), on_target):
                    return True
                continue
            nap = min(left, 100_000)
            t0 = mono()
            time.sleep(nap * 1e-9)
            t = mono()
            rt.note_oversleep(t - t0 - nap, t)

    def on_target(self, m: list, tid: int, t_rx: int) -> bool:
        """One Target / Targets received at ``t_rx`` [ns]: dropped, held (late), refused or
        executed, and answered; True when it sent the slave safing."""
        rt = self.rt
        r = rt.admit(m, tid)
        if r == GO and self.realtime:
            r = self.fresh(m, t_rx)
        if r != GO:
            return r == END
        where = rt.values(m, tid)
        if where is None:
            return False
        seq = m[_I_SEQ]
        if rt.state != "running":
            rt.begin("first target")
        rt.expected = seq + 1
        return rt.execute(seq, where[0], where[1], t_rx)

    def fresh(self, m: list, t_rx: int) -> int:
        """Realtime: GO for a fresh target; a late one is held and answered (SKIP); END
        (safing) when valid targets stopped for the watchdog's bound (late ones do not
        count)."""
        rt = self.rt
        seq = m[_I_SEQ]
        if rt.watchdog_expired(time.monotonic_ns()):
            rt.dropped += 1
            rt.dropped_stale += 1
            rt.go_safe(f"watchdog: no valid target for {rt.watchdog_ns() * 1e-6:.0f} ms "
                       f"(target seq {seq} arrived after it)")
            return END
        lag = t_rx - m[_I_TNS]
        if lag < rt.floor_ns:
            rt.floor_ns = lag
        lag -= rt.floor_ns
        if lag > rt.fresh_ns:
            rt.count_late(seq, lag)
            rt.expected = seq + 1
            rt.hold(seq, t_rx, FLAG_HELD)
            rt.begin("first target (late, held)")
            return SKIP
        if lag > rt.max_lag_ns:
            rt.max_lag_ns = lag
        return GO
