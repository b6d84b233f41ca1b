"""When a sampler's next sample is due: every ``1/rate_hz`` of the caller's time, the first
one period after the first step; behind by more than a period (a stall), the next one period
after now (no burst of catch-up samples). No clock of its own: the caller passes its time."""

from __future__ import annotations


class SampleClock:
    __slots__ = ("period_ns", "next_ns")

    def __init__(self, rate_hz: float) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period_ns = int(round(1e9 / rate_hz))
        self.next_ns: int | None = None

    def due(self, t_ns: int) -> bool:
        """A sample is due at ``t_ns`` (and the next one is scheduled)."""
        if self.next_ns is None:
            self.next_ns = t_ns + self.period_ns
            return False
        if t_ns < self.next_ns:
            return False
        self.next_ns += self.period_ns
        if self.next_ns <= t_ns:
            self.next_ns = t_ns + self.period_ns
        return True
