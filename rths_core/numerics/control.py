"""Slave-side tracking control: PID with anti-windup and filtered D, plus the time series
compensator (TSC) of Chae et al. (2013) as a feed-forward on the reference.

TSC (Taylor series of the reference):   r_hat = r + r' tau + r'' tau^2 / 2   (order 0, 1, 2)
PID on e = r_hat - y_m:                  u = P (e + I + D)
    I_k = I_{k-1} + e_k dt / Ti          (frozen while the output is clamped: anti-windup)
    D_k = Td * filtered de/dt            (first-order filter with time constant Tf)
The P, I, D and TSC terms are exposed so they can be recorded.
"""

from __future__ import annotations

import math

from rths_core.numerics.compensation import LeadPi, ModelFeedforward, saturate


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
        u_free = feedforward + self.p + kp * integ + self.d
        u = saturate(u_free, self.limit)
        if u == u_free:  # not clipped: integrate (no wind-up)
            self._integ = integ
        self.i = kp * self._integ
        return u


class Ats:
    """Adaptive time series compensator (ATS) of Chae et al. (2013), allocation-free.

    Command from the reference r [m] with backward differences at the step dt:

        u_k = a0 r_k + a1 r'_k + a2 r''_k,
        r'_k = (r_k - r_{k-1}) / dt,   r''_k = (r_k - 2 r_{k-1} + r_{k-2}) / dt^2

    Adaptation: ``step(r_k, y_prev)`` gets the measurement y_{k-1} [m] that followed the
    command u_{k-1} (the loop's reported response to r_{k-1}). The coefficients are the
    least-squares fit over a moving window of W = window_s / dt samples of

        u_j = a0 y_j + a1 y'_j + a2 y''_j,   j = k-2, k-3, ..., k-1-W
        y'_j = (y_{j+1} - y_{j-1}) / (2 dt),  y''_j = (y_{j+1} - 2 y_j + y_{j-1}) / dt^2

    (central differences: one sample late, O(dt^2)), i.e. the inverse of the plant seen as a
    Taylor series in time. The normal equations (running sums, re-summed every W steps against
    round-off drift) are solved with Jacobi scaling and Cramer's rule; the solution is clamped
    to the bounds, and the coefficients move towards it at most ``rate * dt`` per step. No update
    while RMS(y) over the window is below ``min_rms_m`` (no excitation) or the system is
    singular. Initial coefficients: (1, a1_0, 0).
    """

    __slots__ = ("dt", "a0", "a1", "a2", "_lo", "_hi", "_rate", "_min_ms", "_w", "_bu", "_bx",
                 "_bv", "_ba", "_head", "_fill", "_since", "_s", "_r1", "_r2", "_y1", "_y2",
                 "_y3", "_u1", "_u2", "_n", "ff", "_init")

    def __init__(self, dt_s: float, window_s: float, a0_bounds: tuple[float, float],
                 a1_bounds_s: tuple[float, float], a2_bounds_s2: tuple[float, float],
                 rate_per_s: tuple[float, float, float], min_rms_m: float = 1e-4,
                 a1_init_s: float = 0.0) -> None:
        bounds = (a0_bounds, a1_bounds_s, a2_bounds_s2)
        if dt_s <= 0 or window_s < 10 * dt_s or any(lo > hi for lo, hi in bounds):
            raise ValueError("dt_s > 0, window_s >= 10 dt_s, bounds as (lo, hi) with lo <= hi")
        if any(r < 0 for r in rate_per_s) or min_rms_m < 0:
            raise ValueError("rates and min_rms_m must be >= 0")
        self.dt = dt_s
        self._lo = [b[0] for b in bounds]
        self._hi = [b[1] for b in bounds]
        self._rate = [r * dt_s for r in rate_per_s]
        self._min_ms = min_rms_m * min_rms_m
        self._w = int(round(window_s / dt_s))
        w = self._w
        self._bu = [0.0] * w
        self._bx = [0.0] * w
        self._bv = [0.0] * w
        self._ba = [0.0] * w
        # sums: xx, xv, xa, vv, va, aa, ux, uv, ua
        self._s = [0.0] * 9
        self._init = (min(max(1.0, self._lo[0]), self._hi[0]),
                      min(max(a1_init_s, self._lo[1]), self._hi[1]),
                      min(max(0.0, self._lo[2]), self._hi[2]))
        self.reset()

    def reset(self) -> None:
        self.a0, self.a1, self.a2 = self._init
        for buf in (self._bu, self._bx, self._bv, self._ba):
            for i in range(self._w):
                buf[i] = 0.0
        for i in range(9):
            self._s[i] = 0.0
        self._head = self._fill = self._since = 0
        self._r1 = self._r2 = 0.0
        self._y1 = self._y2 = self._y3 = 0.0
        self._u1 = self._u2 = 0.0
        self._n = 0
        self.ff = 0.0

    def _add(self, u: float, x: float, v: float, a: float, sign: float) -> None:
        s = self._s
        s[0] += sign * x * x
        s[1] += sign * x * v
        s[2] += sign * x * a
        s[3] += sign * v * v
        s[4] += sign * v * a
        s[5] += sign * a * a
        s[6] += sign * u * x
        s[7] += sign * u * v
        s[8] += sign * u * a

    def _push(self, u: float, x: float, v: float, a: float) -> None:
        h = self._head
        if self._fill == self._w:
            self._add(self._bu[h], self._bx[h], self._bv[h], self._ba[h], -1.0)
        else:
            self._fill += 1
        self._bu[h] = u
        self._bx[h] = x
        self._bv[h] = v
        self._ba[h] = a
        self._add(u, x, v, a, 1.0)
        self._head = 0 if h + 1 == self._w else h + 1
        self._since += 1
        if self._since >= self._w:  # re-sum against round-off drift of the running sums
            self._since = 0
            for i in range(9):
                self._s[i] = 0.0
            for i in range(self._fill):
                self._add(self._bu[i], self._bx[i], self._bv[i], self._ba[i], 1.0)

    def _adapt(self) -> None:
        s = self._s
        if self._fill < self._w or s[0] < self._min_ms * self._fill:
            return
        if s[3] <= 0.0 or s[5] <= 0.0:
            return
        # Jacobi scaling: z_i = d_i a_i, normalized matrix has a unit diagonal
        d0, d1, d2 = s[0] ** 0.5, s[3] ** 0.5, s[5] ** 0.5
        m01, m02, m12 = s[1] / (d0 * d1), s[2] / (d0 * d2), s[4] / (d1 * d2)
        b0, b1, b2 = s[6] / d0, s[7] / d1, s[8] / d2
        det = 1.0 + 2.0 * m01 * m02 * m12 - m01 * m01 - m02 * m02 - m12 * m12
        if det < 1e-9:
            return
        c01, c02, c12 = m02 * m12 - m01, m01 * m12 - m02, m01 * m02 - m12  # adjugate
        z0 = ((1.0 - m12 * m12) * b0 + c01 * b1 + c02 * b2) / det
        z1 = (c01 * b0 + (1.0 - m02 * m02) * b1 + c12 * b2) / det
        z2 = (c02 * b0 + c12 * b1 + (1.0 - m01 * m01) * b2) / det
        lo, hi, rate = self._lo, self._hi, self._rate
        self.a0 = _toward(self.a0, min(max(z0 / d0, lo[0]), hi[0]), rate[0])
        self.a1 = _toward(self.a1, min(max(z1 / d1, lo[1]), hi[1]), rate[1])
        self.a2 = _toward(self.a2, min(max(z2 / d2, lo[2]), hi[2]), rate[2])

    def step(self, r: float, y_prev: float) -> float:
        """Return the command u_k [m] for the reference r_k, given y_{k-1} [m]."""
        dt = self.dt
        n = self._n
        if n >= 3:  # regress u_{k-2} on y at k-2 (central differences need y_{k-1})
            y1, y2, y3 = y_prev, self._y1, self._y2
            v = (y1 - y3) / (2.0 * dt)
            a = (y1 - 2.0 * y2 + y3) / (dt * dt)
            self._push(self._u2, y2, v, a)
            self._adapt()
        rd = (r - self._r1) / dt if n >= 1 else 0.0
        rdd = (r - 2.0 * self._r1 + self._r2) / (dt * dt) if n >= 2 else 0.0
        u = self.a0 * r + self.a1 * rd + self.a2 * rdd
        self._r2 = self._r1
        self._r1 = r
        self._y3 = self._y2
        self._y2 = self._y1
        self._y1 = y_prev
        self._u2 = self._u1
        self._u1 = u
        if n < 3:
            self._n = n + 1
        self.ff = u
        return u


class FilteredAts(Ats):
    """ATS whose least-squares fit sees the command and the measurement through the same
    low-pass filter F (``filter_order`` first-order sections at ``cutoff_hz``), robust to
    sensor noise: for a linear plant u = a0 y + a1 y' + a2 y'' implies F u = a0 F y + a1 (F y)'
    + a2 (F y)'' (F commutes with the derivatives), while the noise on the differences of y,
    ~ sigma / dt^2 at 4096 Hz (660 m/s^2 for 16 um) against a signal of ~1 m/s^2, shrinks to
    ~ sigma (2 pi f_c)^2 sqrt(f_c dt). Unfiltered (:class:`Ats`) the regressors' noise biases the
    fit towards zero (errors in variables): a1 and a2 collapse. The command is computed on the
    unfiltered target as in :class:`Ats`; the other parameters are :class:`Ats`'s.
    """

    __slots__ = ("_fy", "_fu", "_alpha", "cutoff_hz")

    def __init__(self, dt_s: float, window_s: float, a0_bounds: tuple[float, float],
                 a1_bounds_s: tuple[float, float], a2_bounds_s2: tuple[float, float],
                 rate_per_s: tuple[float, float, float], min_rms_m: float = 1e-4,
                 a1_init_s: float = 0.0, cutoff_hz: float = 20.0, filter_order: int = 3) -> None:
        if not (cutoff_hz > 0 and 1 <= filter_order <= 8 and cutoff_hz < 0.5 / dt_s):
            raise ValueError("FilteredAts: 0 < cutoff_hz < Nyquist, filter_order in 1..8")
        self.cutoff_hz = cutoff_hz
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)  # exact pole
        self._fy = [0.0] * filter_order
        self._fu = [0.0] * filter_order
        super().__init__(dt_s, window_s, a0_bounds, a1_bounds_s, a2_bounds_s2, rate_per_s,
                         min_rms_m, a1_init_s)

    def reset(self) -> None:
        super().reset()
        for i in range(len(self._fy)):
            self._fy[i] = 0.0
            self._fu[i] = 0.0

    def _filter(self, state: list[float], x: float) -> float:
        a = self._alpha
        for i in range(len(state)):
            x = state[i] + a * (x - state[i])
            state[i] = x
        return x

    def step(self, r: float, y_prev: float) -> float:
        """The command u_k [m] for r_k given y_{k-1} [m]; the fit sees F y and F u."""
        u = super().step(r, self._filter(self._fy, y_prev))
        self._u1 = self._filter(self._fu, u)  # the regression's u_{k-1}, filtered like y
        return u


def _toward(a: float, target: float, max_step: float) -> float:
    """Move a towards target by at most max_step."""
    d = target - a
    if d > max_step:
        return a + max_step
    if d < -max_step:
        return a - max_step
    return target


class Tracker:
    """A slave's displacement controller r -> u at its inner step dt [s], chosen by config.

    compensator "tsc":  u = PID(TSC(r) - y_m)          (PID off: u = TSC(r))
    compensator "ats":  u = ATS(r) + PID(r - y_m)      (PID off: u = ATS(r))
    "ats_filtered":     the same with :class:`FilteredAts` (the fit on low-passed signals)
    "lead_pi":          u = PI(Gt r - y_m), the vRTHS sample controller
                        (:class:`~rths_core.numerics.compensation.LeadPi`, PI = P (1 + 1/(Ti s)))
    "model_ff":         u = sum c_i r^(i) + PI(r - y_m)
                        (:class:`~rths_core.numerics.compensation.ModelFeedforward`)

    ``c`` is a ``rths_core.config.PidConfig`` (its ``compensator`` one of
    ``rths_core.compensator_config``). After ``step`` the terms p, i, d (the feedback's,
    already times P) and ff (the TSC reference, the ATS or model command, the led target) [m]
    are available for recording. ``pid.limit`` is the command's clamp for every compensator.
    """

    __slots__ = ("pid", "tsc", "ats", "alt", "p", "i", "d", "ff", "_ats_on", "limit", "_kp")

    def __init__(self, c, dt_s: float) -> None:
        self.pid = Pid(c.p_gain, c.ti_s, c.td_s, c.derivative_filter_s, dt_s, c.output_limit_m,
                       enabled=c.enabled)
        self.limit = c.output_limit_m
        comp = c.compensator
        kind = comp.kind
        self.tsc = Tsc(comp.order, comp.tau_s, dt_s) if kind == "tsc" else None
        self._ats_on = kind in ("ats", "ats_filtered")
        self.ats = None
        if self._ats_on:
            args = (dt_s, comp.window_s, comp.a0_bounds, comp.a1_bounds_s,
                    comp.a2_bounds_s2, comp.rate_per_s, comp.min_rms_m)
            self.ats = (Ats(*args, a1_init_s=comp.a1_init_s) if kind == "ats" else
                        FilteredAts(*args, a1_init_s=comp.a1_init_s, cutoff_hz=comp.filter_hz,
                                    filter_order=comp.filter_order))
        self._kp = c.p_gain if c.enabled else 0.0
        ki = self._kp / c.ti_s
        self.alt = None
        if kind == "lead_pi":
            self.alt = LeadPi(dt_s, comp.gain, comp.pole_rad_s, self._kp, ki, c.output_limit_m)
        elif kind == "model_ff":
            self.alt = ModelFeedforward(comp.coeffs, dt_s, self._kp, ki, c.output_limit_m)
        self.p = self.i = self.d = self.ff = 0.0

    def reset(self) -> None:
        self.pid.reset()
        for part in (self.tsc, self.ats, self.alt):
            if part is not None:
                part.reset()
        self.p = self.i = self.d = self.ff = 0.0

    def step(self, r: float, y_m: float) -> float:
        """Command u [m] for the reference r [m] given the latest measurement y_m [m]."""
        alt = self.alt
        if alt is not None:
            u = alt.step(r, y_m)
            self.ff = alt.ff
            self.p = self._kp * alt.e
            self.i = alt.fb - self.p
            self.d = 0.0
            return u
        pid = self.pid
        if self._ats_on:
            ff = self.ats.step(r, y_m)
            u = pid.step(r - y_m, ff) if pid.enabled else pid.step(0.0, ff)
        else:
            ff = self.tsc.step(r)
            u = pid.step(ff - y_m) if pid.enabled else pid.step(0.0, ff)
        self.ff = ff
        self.p = pid.p
        self.i = pid.i
        self.d = pid.d
        return u


def ramp_to_zero(u: float, du: float) -> float:
    """One step of a rate-limited ramp of ``u`` towards 0 by at most ``du`` (safe states)."""
    if abs(u) <= du:
        return 0.0
    return u - du if u > 0.0 else u + du
