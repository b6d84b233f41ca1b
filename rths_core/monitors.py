"""Integrity monitors of an RTHS test: per site, updated once per step from the step's target
``c`` and measured response ``m`` (and the measured force), plus the run's timing. Pure
numerics: no network, no clock, no disk; storage allocated at construction, the per-step
``update`` allocation-free (a saturation event, rare, appends one tuple).

Tracking indicator (Mercan & Ricles 2009, "Experimental studies on real-time testing of
structures with elastomeric dampers", J. Struct. Eng. 135(9)): the area of the
synchronisation subspace plot (m against c), TI = 0.5 (TA - A) with A = int m dc,
TA = int c dm, by the trapezoidal rule

    TI_k = TI_{k-1} + 0.25 [(c_k + c_{k-1})(m_k - m_{k-1}) - (m_k + m_{k-1})(c_k - c_{k-1})]
         = TI_{k-1} + 0.5 (c_{k-1} m_k - c_k m_{k-1})

TI > 0 and growing: m lags c (negative damping added to the model); < 0: m leads. A pure
delay tau on c = a sin(w t) (step h) adds exactly 0.5 a^2 sin(w tau) sin(w h) per step,
pi a^2 sin(w tau) per cycle as h -> 0.

Energy error (Mosqueda, Stojadinovic & Mahin 2007, "Real-time error monitoring for hybrid
simulation. Part I", J. Struct. Eng. 133(8)): the energy the tracking error puts into the
model, the work the specimen really took (measured force f on the measured displacement)
minus the work the model booked (the force it used, f~, on the commanded displacement)

    E_err = s_e sum_k [f_bar_k (x_m,k - x_m,k-1) - f~_bar_k (x_c,k - x_c,k-1)]

with f_bar = (f_k + f_k-1) / 2 (> 0: energy added; s_e the site's energy scale to the model's
frame: s_f / s_d for a specimen, s_amd for a table's AMD). Without a force correction
(f~ = f) it is Mosqueda's sum f_bar (dx_m - dx_c); with one, what the correction leaves. For a
spring f = k m under a pure delay E_err = k TI (plus the end terms k/2 (m_N^2 - m_N c_N)).
It is judged relative to max(|input energy|, |energy the site took|) (``energy_ratio``).

Delay of m behind c over a sliding window of W steps, a least-squares fit of
m(t) = c(t - tau) ~ c(t) - tau c'(t):

    tau = sum_w (c - m) dc / sum_w dc^2 * h        (dc = c_k - c_{k-1})

(running sums over ring buffers; for a pure delay on a sine tau_est = sin(w tau) / w; 0 while
the window is at rest).

Tracking errors J1-J3 (Ou et al. 2015, as ``rths_core.metrics.tracking_errors``) so far:
J1 = RMS(m - c), J2 = J1 / RMS(c), J3 = J1 / max|c|.
"""

from __future__ import annotations

import math

from protocol import messages as _m

# every saturation / limit flag of a feedback, by name (an event on each rising edge)
# (bit, name, the Feedback value an event reports)
SATURATION_FLAGS: tuple[tuple[int, str, str], ...] = (
    (_m.FLAG_SATURATED, "command saturated", "cmd_m"),
    (_m.FLAG_VEL_LIMIT, "AMD velocity limit", "amd_vel_mps"),
    (_m.FLAG_LIMIT_SWITCH, "AMD limit sensor", "amd_stroke_m"),
    (_m.FLAG_STOPPER, "AMD stopper", "amd_stroke_m"), (_m.FLAG_STROKE, "stroke", "disp_m"),
    (_m.FLAG_FORCE, "force", "force_n"), (_m.FLAG_ACCEL, "table acceleration", "accel_mps2"),
    (_m.FLAG_REFUSED, "target refused", "disp_m"), (_m.FLAG_VELOCITY, "target velocity", "vel_mps"),
    (_m.FLAG_JUMP, "per-step jump", "disp_m"))
SATURATION_MASK = 0
for _bit, _name, _field in SATURATION_FLAGS:
    SATURATION_MASK |= _bit
# bit -> index of its event's value in a feedback row (protocol.messages.FEEDBACK_VALUES)
EVENT_VALUE = {bit: _m.FEEDBACK_VALUES.index(field) for bit, _n, field in SATURATION_FLAGS}
MAX_EVENTS = 1000  # events kept per site (all are counted)
_TINY = 1e-300


class SiteMonitor:
    """One site's monitors. ``update(c, m, f, fc, xc, xm, flags, k, fb)`` once per step:
    ``c``/``m`` the tracked target and measured signal (displacement of a specimen,
    acceleration of a table), ``f`` the measured force and ``fc`` the force the model used
    (after the force correction) [N], ``xc``/``xm`` the commanded and
    measured displacement the force works through [m], ``v`` a value per flag for the events
    ``fb(bit)`` the value an event of a flag reports, ``flags`` the feedback's, ``k`` the
    step."""

    __slots__ = ("name", "h", "w", "e_scale", "c0", "m0", "f0", "fc0", "xc0", "xm0", "ti", "e_err",
                 "e_site", "e_site_max", "se2", "sc2", "n", "c_peak", "sp", "sq", "rp", "rq",
                 "rti", "j", "sp_all", "sq_all", "flags0", "events", "n_events", "ti_rate")

    def __init__(self, name: str, dt_s: float, window_steps: int, energy_scale: float = 1.0
                 ) -> None:
        if dt_s <= 0 or window_steps < 2:
            raise ValueError(f"dt_s must be > 0 and window_steps >= 2, got {dt_s}, "
                             f"{window_steps}")
        self.name = name
        self.h = float(dt_s)
        self.w = int(window_steps)
        self.e_scale = float(energy_scale)
        self.rp = [0.0] * self.w
        self.rq = [0.0] * self.w
        self.rti = [0.0] * self.w
        self.events: list[tuple[int, str, float]] = []
        self.reset()

    def reset(self) -> None:
        self.c0 = self.m0 = self.f0 = self.fc0 = self.xc0 = self.xm0 = 0.0
        self.ti = self.e_err = self.e_site = self.e_site_max = self.ti_rate = 0.0
        self.se2 = self.sc2 = self.c_peak = self.sp = self.sq = self.sp_all = self.sq_all = 0.0
        self.n = 0
        self.j = 0
        self.flags0 = 0
        self.rp[:] = [0.0] * self.w
        self.rq[:] = self.rp
        self.rti[:] = self.rp
        self.events.clear()
        self.n_events = 0

    def update(self, c: float, m: float, f: float, fc: float, xc: float, xm: float,
               flags: int, k: int, fb) -> None:
        c0, m0 = self.c0, self.m0
        self.ti += 0.5 * (c0 * m - c * m0)
        s = 0.5 * self.e_scale
        es = s * (f + self.f0) * (xm - self.xm0)
        self.e_err += es - s * (fc + self.fc0) * (xc - self.xc0)
        es += self.e_site
        self.e_site = es
        if es > self.e_site_max:
            self.e_site_max = es
        elif -es > self.e_site_max:
            self.e_site_max = -es
        e = m - c
        self.se2 += e * e
        self.sc2 += c * c
        self.n += 1
        if c > self.c_peak:
            self.c_peak = c
        elif -c > self.c_peak:
            self.c_peak = -c
        dc = c - c0
        p = -e * dc
        q = dc * dc
        j = self.j
        rp, rq, rti = self.rp, self.rq, self.rti
        self.sp += p - rp[j]
        self.sq += q - rq[j]
        rp[j] = p
        self.sp_all += p
        self.sq_all += q
        rq[j] = q
        self.ti_rate = (self.ti - rti[j]) / (self.w * self.h)
        rti[j] = self.ti
        j += 1
        self.j = 0 if j == self.w else j
        self.c0, self.m0, self.f0, self.fc0, self.xc0, self.xm0 = c, m, f, fc, xc, xm
        rising = flags & ~self.flags0 & SATURATION_MASK
        self.flags0 = flags
        if rising:
            self._events(rising, k, fb)

    def _events(self, rising: int, k: int, fb) -> None:
        for bit, name, _field in SATURATION_FLAGS:
            if rising & bit:
                self.n_events += 1
                if len(self.events) < MAX_EVENTS:
                    self.events.append((k, name, float(fb(bit))))

    # -- read-outs (not per step) -------------------------------------------------------------
    @property
    def delay_s(self) -> float:
        """tau over the window [s] (0 at rest)."""
        sq = self.sq
        return self.sp / sq * self.h if sq > 1e-24 else 0.0

    @property
    def delay_run_s(self) -> float:
        """tau over the whole run so far [s] (the same fit over every step; 0 at rest)."""
        sq = self.sq_all
        return self.sp_all / sq * self.h if sq > 1e-24 else 0.0

    @property
    def j1(self) -> float:
        return math.sqrt(self.se2 / self.n) if self.n else 0.0

    @property
    def j2(self) -> float:
        return math.sqrt(self.se2 / self.sc2) if self.sc2 > _TINY else 0.0

    @property
    def j3(self) -> float:
        return self.j1 / self.c_peak if self.c_peak > _TINY else 0.0

    def energy_ratio(self, input_energy_j: float) -> float:
        """E_err / max(|input energy|, the largest |energy the site took|) [-]."""
        den = max(abs(input_energy_j), self.e_site_max)
        return self.e_err / den if den > _TINY else 0.0

    @property
    def ti_lag_s(self) -> float:
        """The lag the indicator's area corresponds to, h TI / sum dc^2 [s]: for a pure delay
        tau on a sine 0.5 sin(w tau) cot(w h / 2) h, about sin(w tau) / w (comparable across
        sites, signals and amplitudes; > 0: lag)."""
        sq = self.sq_all
        return self.ti / sq * self.h if sq > 1e-24 else 0.0


class RunTiming:
    """The run's timing: per step the driver's period (``period(ns)``) gives the longest
    stall (the largest period) and the largest deviation from dt; the held (late) targets
    and the delay-tolerant coupling's feedback age are set by the driver."""

    __slots__ = ("dt_ns", "stall_max_ns", "dev_max_ns", "stall_step", "periods", "held",
                 "age_max_ns")

    def __init__(self, dt_s: float) -> None:
        self.dt_ns = int(round(dt_s * 1e9))
        self.reset()

    def reset(self) -> None:
        self.stall_max_ns = self.dev_max_ns = self.stall_step = self.periods = 0
        self.held = self.age_max_ns = 0

    def period(self, period_ns: int, k: int) -> None:
        """Step ``k`` ended ``period_ns`` after the previous one."""
        self.periods += 1
        if period_ns > self.stall_max_ns:
            self.stall_max_ns = period_ns
            self.stall_step = k
        d = period_ns - self.dt_ns
        if d < 0:
            d = -d
        if d > self.dev_max_ns:
            self.dev_max_ns = d
