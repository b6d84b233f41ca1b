"""Discrete filters for the force correction (one pole, bilinear transform).

HPF(s) = s / (s + w_c), w_c = 2 pi f_c. Tustin with c = 2/dt:

    y_k = ((c - w_c) y_{k-1} + c (u_k - u_{k-1})) / (c + w_c)

Phase lead at f: phi = atan(f_c / f), i.e. a time lead phi / (2 pi f).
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


class Passthrough:
    __slots__ = ()

    def reset(self) -> None:
        pass

    def step(self, u: float) -> float:
        return u


def time_lead_s(cutoff_hz: float, freq_hz: float) -> float:
    """Continuous HPF time lead atan(f_c/f) / (2 pi f) [s]."""
    return math.atan(cutoff_hz / freq_hz) / (2.0 * math.pi * freq_hz)
