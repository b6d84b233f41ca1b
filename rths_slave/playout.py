"""The slave's playout buffer for a delay-tolerant link: targets wait, by seq, for their
execution time; the slave takes one per tick of its own clock, the next seq, whether it came or
not. Pure (the caller passes every time, int ns, on the slave's clock), bounded, allocation-free.

    due_ns(seq) = t_exec_ns(seq) + floor_ns      t_exec: the master's stamp (send + playout),
                                                 floor: min(t_rx - t_send), the clock offset
                                                 plus the fastest forward delay
    push:  seq <= executed           -> STALE    it arrived after its execution time: dropped
           seq >= executed + cap     -> OVERFLOW beyond the bound: dropped
    take:  the next seq buffered     -> HAVE
           missing, gap <= max_extrapolate -> EXTRAPOLATED (the TSC idea: a Taylor series of
                                               the last targets, rths_core.numerics.link)
           missing, gap beyond       -> MISSING  (the caller holds and counts; its watchdog
                                               takes it safe)
"""

from __future__ import annotations

from rths_core.numerics.link import TargetExtrapolator

OK, STALE, OVERFLOW, DUPLICATE = 0, 1, 2, 3
HAVE, EXTRAPOLATED, MISSING = 0, 1, 2


class PlayoutBuffer:
    """``capacity`` targets of ``n_values`` each, ahead of the last executed seq."""

    __slots__ = ("capacity", "n", "dt_ns", "max_extrapolate", "_vals", "_seq", "_due",
                 "executed", "_last_due", "extrap", "gap", "stale", "overflow", "extrapolated",
                 "missing", "depth")

    def __init__(self, capacity: int, n_values: int, dt_s: float, *, order: int = 2,
                 max_extrapolate: int = 5, orders: tuple[int, ...] | None = None) -> None:
        if capacity < 1 or n_values < 1 or dt_s <= 0 or max_extrapolate < 0:
            raise ValueError("capacity >= 1, n_values >= 1, dt_s > 0, max_extrapolate >= 0")
        self.capacity, self.n = int(capacity), int(n_values)
        self.dt_ns = int(round(dt_s * 1e9))
        self.max_extrapolate = int(max_extrapolate)
        self._vals = [[0.0] * self.n for _ in range(self.capacity)]
        self._seq = [-1] * self.capacity
        self._due = [0] * self.capacity
        self.extrap = TargetExtrapolator(order, dt_s, self.n, orders)
        self.reset()

    def reset(self, executed: int = 0) -> None:
        """Empty; the next seq to execute is ``executed + 1``."""
        for i in range(self.capacity):
            self._seq[i] = -1
        self.executed = executed
        self._last_due = None
        self.extrap.reset()
        self.gap = 0  # consecutive seqs executed without their target
        self.stale = self.overflow = self.extrapolated = self.missing = 0
        self.depth = 0

    def push(self, seq: int, due_ns: int, values) -> int:
        """Buffer the target of ``seq`` due at ``due_ns``: OK, STALE, OVERFLOW or DUPLICATE."""
        if seq <= self.executed:
            self.stale += 1
            ex = self.extrap
            if seq == ex.seq + 1:  # late, but the history the next extrapolation needs
                ex.push(seq, values)
            return STALE
        if seq > self.executed + self.capacity:
            self.overflow += 1
            return OVERFLOW
        i = seq % self.capacity
        if self._seq[i] == seq:
            return DUPLICATE
        row = self._vals[i]
        for j in range(self.n):
            row[j] = values[j]
        self._seq[i] = seq
        self._due[i] = due_ns
        self.depth += 1
        return OK

    def discard_through(self, seq: int) -> None:
        """Drop everything up to ``seq`` uncounted (before the start); the next seq to execute
        is ``seq + 1``."""
        if seq <= self.executed:
            return
        for i in range(self.capacity):
            if 0 <= self._seq[i] <= seq:
                self._seq[i] = -1
                self.depth -= 1
        self.executed = seq

    def next_due_ns(self) -> int | None:
        """When the next seq is to run: its own due time if buffered, else one dt after the
        last executed one's (None: nothing executed and nothing buffered yet)."""
        s = self.executed + 1
        i = s % self.capacity
        if self._seq[i] == s:
            return self._due[i]
        if self._last_due is None:
            return None
        return self._last_due + self.dt_ns

    def take(self, out: list) -> int:
        """Execute the next seq: fill ``out`` and return HAVE, EXTRAPOLATED or MISSING (``out``
        then keeps the previous values: hold)."""
        s = self.executed + 1
        i = s % self.capacity
        self.executed = s
        if self._seq[i] == s:
            row = self._vals[i]
            for j in range(self.n):
                out[j] = row[j]
            self._seq[i] = -1
            self.depth -= 1
            self._last_due = self._due[i]
            self.extrap.push(s, row)
            self.gap = 0
            return HAVE
        if self._last_due is not None:
            self._last_due += self.dt_ns
        self.gap += 1
        if self.extrap.seq >= 0 and self.gap <= self.max_extrapolate:
            self.extrap.predict(s - self.extrap.seq, out)
            self.extrapolated += 1
            return EXTRAPOLATED
        self.missing += 1
        return MISSING
