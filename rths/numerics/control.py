"""Slave-side tracking control: PID with anti-windup and filtered D, plus the time series
compensator (TSC) of Chae et al. (2013) as a feed-forward on the reference.

TSC (Taylor series of the reference):   r_hat = r + r' tau + r'' tau^2 / 2   (order 0, 1, 2)
PID on e = r_hat - y_m:                  u = P (e + I + D)
    I_k = I_{k-1} + e_k dt / Ti          (frozen while the output is clamped: anti-windup)
    D_k = Td * filtered de/dt            (first-order filter with time constant Tf)
The P, I, D and TSC terms are exposed so they can be recorded.
"""

from __future__ import annotations


class Tsc:
    """Backward-difference Taylor predictor of the reference, tau ahead [s]."""

    __slots__ = ("order", "tau", "dt", "_r1", "_r2", "_n")

    def __init__(self, order: int, tau_s: float, dt_s: float) -> None:
        if order not in (0, 1, 2) or tau_s < 0 or dt_s <= 0:
            raise ValueError("order in {0,1,2}, tau_s >= 0, dt_s > 0")
        self.order = order
        self.tau = tau_s
        self.dt = dt_s
        self.reset()

    def reset(self) -> None:
        self._r1 = 0.0
        self._r2 = 0.0
        self._n = 0

    def step(self, r: float) -> float:
        dt = self.dt
        out = r
        if self.order >= 1 and self._n >= 1:
            rd = (r - self._r1) / dt
            out += rd * self.tau
            if self.order == 2 and self._n >= 2:
                rdd = (r - 2.0 * self._r1 + self._r2) / (dt * dt)
                out += 0.5 * rdd * self.tau * self.tau
        self._r2 = self._r1
        self._r1 = r
        if self._n < 2:
            self._n += 1
        return out


class Pid:
    """Positional PID; ``step(e)`` returns u and keeps p, i, d (the terms, already times P)."""

    __slots__ = ("kp", "ti", "td", "tf", "dt", "limit", "p", "i", "d", "_integ", "_e1", "_df",
                 "enabled")

    def __init__(self, kp: float, ti_s: float, td_s: float, tf_s: float, dt_s: float,
                 limit: float, enabled: bool = True) -> None:
        if ti_s <= 0 or dt_s <= 0 or limit <= 0 or kp < 0 or td_s < 0 or tf_s < 0:
            raise ValueError("ti_s, dt_s, limit > 0; kp, td_s, tf_s >= 0")
        self.kp, self.ti, self.td, self.tf, self.dt = kp, ti_s, td_s, tf_s, dt_s
        self.limit = limit
        self.enabled = enabled
        self.reset()

    def reset(self) -> None:
        self._integ = 0.0
        self._e1 = 0.0
        self._df = 0.0
        self.p = self.i = self.d = 0.0

    def step(self, e: float, feedforward: float = 0.0) -> float:
        """u = clamp(feedforward + P (e + I + D)); the integrator is held while clamped."""
        if not self.enabled:
            self.p = self.i = self.d = 0.0
            return max(-self.limit, min(self.limit, feedforward))
        dt = self.dt
        kp = self.kp
        if self.td > 0.0:
            de = (e - self._e1) / dt
            beta = dt / (self.tf + dt)
            self._df += beta * (de - self._df)
            self.d = kp * self.td * self._df
        self._e1 = e
        integ = self._integ + e * dt / self.ti
        self.p = kp * e
        u = feedforward + self.p + kp * integ + self.d
        lim = self.limit
        if u > lim:
            u = lim
        elif u < -lim:
            u = -lim
        else:
            self._integ = integ
        self.i = kp * self._integ
        return u
