"""Tracking controllers beside PID+TSC and ATS (:mod:`rths_core.numerics.control`, which
also holds :class:`~rths_core.numerics.control.FilteredAts` and the ``Tracker`` that picks one
by config), each allocation-free per step (coefficients and buffers made at configure time):

* :class:`Tustin1`: a first-order section (n1 s + n0) / (d1 s + d0), Tustin at dt;
* :class:`LeadPi`: the vRTHS benchmark's sample controller (Silva et al. 2020): a phase lead
  Gt(s) = (50.8316 s + 8570.397) / (s + 8570.397) on the target and a PI Gc(s) = 2 + 95 / s on
  the error of the measurement from the led target: u = Gc (Gt r - y_m);
* :class:`ModelFeedforward`: model-based feedforward (Phillips & Spencer 2013): the inverse of
  an identified all-pole plant model b0 / (s^n + a_{n-1} s^{n-1} + ... + a0) applied to the
  target, plus a PI feedback on the tracking error;
* :func:`fit_all_pole` / :func:`identify_all_pole`: the low-order model, from a frequency
  response or from a record of command and measurement.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LeadPi", "ModelFeedforward", "Tustin1", "fit_all_pole", "identify_all_pole", "saturate",
           "multisine"]


def saturate(u: float, lim: float) -> float:
    """``u`` clipped to [-lim, lim]. The controllers here and ``control.Pid`` integrate only
    while their output is not clipped (conditional integration: no wind-up)."""
    if u > lim:
        return lim
    if u < -lim:
        return -lim
    return u


class Tustin1:
    """H(s) = (n1 s + n0) / (d1 s + d0) by the bilinear transform at ``dt_s``:

        y_k = (c0 x_k + c1 x_{k-1} - e1 y_{k-1}) / e0,
        c0 = 2 n1 / dt + n0, c1 = n0 - 2 n1 / dt, e0 = 2 d1 / dt + d0, e1 = d0 - 2 d1 / dt
    """

    __slots__ = ("_c0", "_c1", "_e1", "_x1", "_y1", "y")

    def __init__(self, n1: float, n0: float, d1: float, d0: float, dt_s: float) -> None:
        if dt_s <= 0 or not all(math.isfinite(v) for v in (n1, n0, d1, d0, dt_s)):
            raise ValueError("Tustin1: finite coefficients and dt_s > 0")
        e0 = 2.0 * d1 / dt_s + d0
        if e0 == 0.0:
            raise ValueError("Tustin1: 2 d1 / dt + d0 must be non-zero")
        self._c0 = (2.0 * n1 / dt_s + n0) / e0
        self._c1 = (n0 - 2.0 * n1 / dt_s) / e0
        self._e1 = (d0 - 2.0 * d1 / dt_s) / e0
        self.reset()

    def reset(self) -> None:
        self._x1 = self._y1 = self.y = 0.0

    def step(self, x: float) -> float:
        y = self._c0 * x + self._c1 * self._x1 - self._e1 * self._y1
        self._x1 = x
        self._y1 = y
        self.y = y
        return y


class LeadPi:
    """The vRTHS benchmark's sample controller, Tustin at ``dt_s`` [s]:

        r~ = Gt(s) r,  Gt(s) = (lead_n1 s + lead_w) / (s + lead_w)      (phase lead, DC gain 1)
        u  = Gc(s) (r~ - y_m),      Gc(s) = kp + ki / s                  (PI)

    (the order that reproduces the published J1 = 4.6 ms; u = r~ + Gc (r - y_m) gives 2 ms).

    Defaults: the published blocks (50.8316 s + 8570.397) / (s + 8570.397) and 2 + 95 / s.
    ``step(r, y_m)`` returns u [m]; ``ff`` (the led target), ``fb`` (the PI term, = u) and the
    error ``e`` [m] are kept for recording. ``limit_m`` clamps u (the PI integrator is held
    while clamped).
    """

    __slots__ = ("lead", "limit", "ff", "fb", "e", "_kp", "_ki_half_dt", "_integ", "_e1")

    def __init__(self, dt_s: float, lead_n1: float = 50.8316, lead_w_rad_s: float = 8570.397,
                 kp: float = 2.0, ki_per_s: float = 95.0, limit_m: float = math.inf) -> None:
        if not (kp >= 0 and ki_per_s >= 0 and limit_m > 0 and lead_w_rad_s > 0):
            raise ValueError("LeadPi: kp, ki_per_s >= 0, lead_w_rad_s > 0, limit_m > 0")
        self.lead = Tustin1(lead_n1, lead_w_rad_s, 1.0, lead_w_rad_s, dt_s)
        self._kp = kp
        # Tustin integrator: I_k = I_{k-1} + ki dt (e_k + e_{k-1}) / 2
        self._ki_half_dt = 0.5 * ki_per_s * dt_s
        self.limit = limit_m
        self.reset()

    def reset(self) -> None:
        self.lead.reset()
        self._integ = self._e1 = 0.0
        self.ff = self.fb = self.e = 0.0

    def step(self, r: float, y_m: float) -> float:
        ff = self.lead.step(r)
        e = ff - y_m
        self.e = e
        integ = self._integ + self._ki_half_dt * (e + self._e1)
        self._e1 = e
        fb = self._kp * e + integ
        u = saturate(fb, self.limit)
        if u == fb:  # not clipped: integrate (no wind-up)
            self._integ = integ
        self.ff, self.fb = ff, fb
        return u


class ModelFeedforward:
    """Model-based feedforward (Phillips & Spencer 2013) plus PI feedback, at ``dt_s`` [s]:

        u = c0 r + c1 r' + ... + c_n r^(n) + kp e + ki int e dt,   e = r - y_m

    c = the inverse of the identified all-pole model G(s) = 1 / (c0 + c1 s + ... + c_n s^n)
    (:func:`fit_all_pole`, :func:`identify_all_pole`); r^(i) are backward differences of the
    target (r' lags dt / 2, r'' dt: negligible at kHz rates). ``coeffs`` = (c0, c1 [s], c2
    [s^2], ...), n = 1..3. ``ff``, ``fb`` and the error ``e`` [m] are kept for recording.
    """

    __slots__ = ("coeffs", "kp", "_ki_dt", "limit", "_inv_dt", "_hist", "_diff", "_n",
                 "_integ", "ff", "fb", "e")

    def __init__(self, coeffs: tuple[float, ...], dt_s: float, kp: float = 0.0,
                 ki_per_s: float = 0.0, limit_m: float = math.inf) -> None:
        if not 2 <= len(coeffs) <= 4 or not all(math.isfinite(c) for c in coeffs):
            raise ValueError("ModelFeedforward: 2..4 finite coefficients (c0, c1, [c2, [c3]])")
        if dt_s <= 0 or kp < 0 or ki_per_s < 0 or limit_m <= 0:
            raise ValueError("ModelFeedforward: dt_s > 0, kp, ki_per_s >= 0, limit_m > 0")
        self.coeffs = tuple(float(c) for c in coeffs)
        self.kp, self._ki_dt, self.limit = kp, ki_per_s * dt_s, limit_m
        self._inv_dt = 1.0 / dt_s
        self._hist = [0.0] * len(coeffs)  # r_k, r_{k-1}, ...
        self._diff = [0.0] * len(coeffs)  # scratch: r, r', r'', ...
        self.reset()

    def reset(self) -> None:
        for i in range(len(self._hist)):
            self._hist[i] = 0.0
        self._n = 0
        self._integ = self.ff = self.fb = self.e = 0.0

    def step(self, r: float, y_m: float) -> float:
        h, d = self._hist, self._diff
        m = len(h)
        for i in range(m - 1, 0, -1):
            h[i] = h[i - 1]
        h[0] = r
        if self._n < m:
            self._n += 1
        # backward differences of orders 0..m-1 (zero until enough samples)
        for i in range(m):
            d[i] = h[i]
        ff = self.coeffs[0] * r
        inv = self._inv_dt
        for order in range(1, m):
            for i in range(m - order):
                d[i] = (d[i] - d[i + 1]) * inv
            if self._n > order:
                ff += self.coeffs[order] * d[0]
        e = r - y_m
        self.e = e
        integ = self._integ + self._ki_dt * e
        fb = self.kp * e + integ
        u_free = ff + fb
        u = saturate(u_free, self.limit)
        if u == u_free:  # not clipped: integrate (no wind-up)
            self._integ = integ
        self.ff, self.fb = ff, fb
        return u


def fit_all_pole(freq_hz: np.ndarray, response: np.ndarray, order: int = 2
                 ) -> tuple[float, ...]:
    """(c0, c1, ..., c_order) of 1 / G(s) ~ c0 + c1 s + ... by linear least squares on a
    frequency response G(j 2 pi f) (complex, ``freq_hz`` [Hz]): the model-based feedforward."""
    f = np.asarray(freq_hz, dtype=float)
    g = np.asarray(response, dtype=complex)
    if f.shape != g.shape or f.size < order + 1 or not 1 <= order <= 3:
        raise ValueError("fit_all_pole: order 1..3 and more frequencies than coefficients")
    s = 2j * np.pi * f
    A = np.stack([s**i for i in range(order + 1)], axis=1)
    target = 1.0 / g
    Ar = np.concatenate([A.real, A.imag])
    br = np.concatenate([target.real, target.imag])
    return tuple(float(c) for c in np.linalg.lstsq(Ar, br, rcond=None)[0])


def identify_all_pole(u: np.ndarray, y: np.ndarray, dt_s: float, order: int = 2,
                      cutoff_hz: float = 20.0) -> tuple[float, ...]:
    """(c0, c1, ...) of u = c0 y + c1 y' + ... from a record of the command u and the measured
    y [m] at dt_s: both zero-phase low-passed (4th-order Butterworth at ``cutoff_hz``), the
    derivatives central differences of the filtered y, then least squares."""
    from scipy.signal import butter, sosfiltfilt  # noqa: PLC0415

    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1 or u.size < 100 or not 1 <= order <= 3:
        raise ValueError("identify_all_pole: u and y of one length >= 100, order 1..3")
    sos = butter(4, cutoff_hz, fs=1.0 / dt_s, output="sos")
    uf, yf = sosfiltfilt(sos, u), sosfiltfilt(sos, y)
    cols = [yf]
    for _ in range(order):
        cols.append(np.gradient(cols[-1], dt_s))
    trim = slice(order + 1, -order - 1)
    A = np.stack([c[trim] for c in cols], axis=1)
    return tuple(float(c) for c in np.linalg.lstsq(A, uf[trim], rcond=None)[0])


def multisine(n: int, dt_s: float, amplitude_m: float = 1e-3, f_lo_hz: float = 0.2,
              f_hi_hz: float = 20.0, n_freqs: int = 40, seed: int = 1) -> np.ndarray:
    """A command for :func:`identify_all_pole`: n samples at dt_s of 40 sines from f_lo to
    f_hi [Hz], amplitudes amplitude_m / sqrt(i) (i = 1..), random phases (seeded) [m]."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt_s
    u = np.zeros(n)
    for i, f in enumerate(np.linspace(f_lo_hz, f_hi_hz, n_freqs), 1):
        u += amplitude_m / math.sqrt(i) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return u
