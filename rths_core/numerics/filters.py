"""Discrete filters for the force correction (one pole, bilinear transform).

HPF(s) = s / (s + w_c), w_c = 2 pi f_c (the paper's Eq. 6). Tustin with c = 2/dt:

    y_k = ((c - w_c) y_{k-1} + c (u_k - u_{k-1})) / (c + w_c)

Phase lead at f: phi = atan(f_c / f), i.e. a time lead phi / (2 pi f). It removes the static
part of the force (gain f / sqrt(f^2 + f_c^2) < 1, zero at DC).

Lead-lag (DC-preserving alternative): C(s) = (1 + a tau s) / (1 + tau s), a > 1. Unity gain at
DC, gain a at high frequency; phase atan(a tau w) - atan(tau w), i.e. a time lead close to
(a - 1) tau at low frequency. Parametrized by that lead Delta = (a - 1) tau [s] and a. Tustin:

    y_k = ((c tau - 1) y_{k-1} + (1 + c a tau) u_k + (1 - c a tau) u_{k-1}) / (1 + c tau)
"""

from __future__ import annotations

import math


class HighPass1:
    __slots__ = ("_a", "_b", "_u", "_y")

    def __init__(self, cutoff_hz: float, dt_s: float) -> None:
        if cutoff_hz <= 0 or dt_s <= 0:
            raise ValueError("cutoff_hz and dt_s must be > 0")
        wc = 2.0 * math.pi * cutoff_hz
        c = 2.0 / dt_s
        self._a = (c - wc) / (c + wc)
        self._b = c / (c + wc)
        self._u = 0.0
        self._y = 0.0

    def reset(self) -> None:
        self._u = 0.0
        self._y = 0.0

    def step(self, u: float) -> float:
        y = self._a * self._y + self._b * (u - self._u)
        self._u = u
        self._y = y
        return y


class LeadLag1:
    """DC-preserving phase lead (1 + a tau s) / (1 + tau s), tau = lead_s / (a - 1)."""

    __slots__ = ("_a", "_b0", "_b1", "_u", "_y")

    def __init__(self, lead_s: float, ratio: float, dt_s: float) -> None:
        if lead_s <= 0 or ratio <= 1 or dt_s <= 0:
            raise ValueError("lead_s > 0, ratio > 1, dt_s > 0")
        tau = lead_s / (ratio - 1.0)
        c = 2.0 / dt_s
        den = 1.0 + c * tau
        self._a = (c * tau - 1.0) / den
        self._b0 = (1.0 + c * ratio * tau) / den
        self._b1 = (1.0 - c * ratio * tau) / den
        self._u = 0.0
        self._y = 0.0

    def reset(self) -> None:
        self._u = 0.0
        self._y = 0.0

    def step(self, u: float) -> float:
        y = self._a * self._y + self._b0 * u + self._b1 * self._u
        self._u = u
        self._y = y
        return y


class Passthrough:
    __slots__ = ()

    def reset(self) -> None:
        pass

    def step(self, u: float) -> float:
        return u


def time_lead_s(cutoff_hz: float, freq_hz: float) -> float:
    """Continuous HPF time lead atan(f_c/f) / (2 pi f) [s]."""
    return math.atan(cutoff_hz / freq_hz) / (2.0 * math.pi * freq_hz)


def lead_lag_time_lead_s(lead_s: float, ratio: float, freq_hz: float) -> float:
    """Continuous lead-lag time lead (atan(a tau w) - atan(tau w)) / w [s], tau = lead/(a-1)."""
    w = 2.0 * math.pi * freq_hz
    tau = lead_s / (ratio - 1.0)
    return (math.atan(ratio * tau * w) - math.atan(tau * w)) / w


def make_force_correction(fc, dt_s: float) -> HighPass1 | LeadLag1 | Passthrough:
    """The force-correction filter for ``fc`` (a ``rths_core.config.ForceCorrectionConfig``)."""
    if fc.kind == "hpf":
        return HighPass1(fc.cutoff_hz, dt_s)
    if fc.kind == "phase_lead":
        return LeadLag1(fc.lead_s, fc.lead_ratio, dt_s)
    return Passthrough()
