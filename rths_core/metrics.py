"""Evaluation metrics for RTHS runs: tracking errors, delay estimates, hysteresis energy.

Pure functions on 1-D numpy arrays (any consistent units unless stated).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "delay_frequency_domain",
    "delay_xcorr",
    "equivalent_damping_ratio",
    "j1_mm",
    "loop_area",
    "peak_abs",
    "tracking_errors",
]


def _pair(a: ArrayLike, b: ArrayLike, names: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1:
        raise ValueError(f"{names[0]} and {names[1]} must be 1-D")
    if x.shape != y.shape:
        raise ValueError(f"{names[0]} and {names[1]} differ in length: {x.size} != {y.size}")
    if x.size == 0:
        raise ValueError(f"{names[0]} and {names[1]} are empty")
    return x, y


def _rms(x: np.ndarray) -> float:
    return math.sqrt(float(np.mean(x * x)))


def tracking_errors(desired: ArrayLike, measured: ArrayLike) -> dict[str, float]:
    """Tracking-error indicators of Ou et al. (2015).

    With the error ``D_e = D_m − D_d``::

        J1 = RMS(D_e)                    (units of the input)
        J2 = RMS(D_e) / RMS(D_d)         (-)
        J3 = RMS(D_e) / max|D_d|         (-)

    where ``RMS(x) = sqrt(mean(x²))``.

    Parameters
    ----------
    desired, measured : array_like
        Desired ``D_d`` and measured ``D_m`` signals, same length.

    Returns
    -------
    dict
        ``{"J1": ..., "J2": ..., "J3": ...}``; J2, J3 are ``inf`` (or ``nan`` when
        D_e is also 0) if D_d is identically zero.
    """
    d, m = _pair(desired, measured, ("desired", "measured"))
    rms_e = _rms(m - d)
    rms_d = _rms(d)
    peak_d = float(np.max(np.abs(d)))
    with np.errstate(divide="ignore", invalid="ignore"):
        j2 = float(np.float64(rms_e) / np.float64(rms_d))
        j3 = float(np.float64(rms_e) / np.float64(peak_d))
    return {"J1": rms_e, "J2": j2, "J3": j3}


def j1_mm(desired_m: ArrayLike, measured_m: ArrayLike) -> float:
    """J1 = RMS(D_m − D_d) in mm for displacements given in m (the paper reports mm)."""
    return 1000.0 * tracking_errors(desired_m, measured_m)["J1"]


def delay_xcorr(
    desired: ArrayLike, measured: ArrayLike, dt_s: float, max_lag_s: float = 0.2
) -> float:
    """Delay (s) of ``measured`` behind ``desired`` from the cross-correlation peak.

    ``c[k] = Σ_n d̃[n] m̃[n + k]`` (means removed) for |k| ≤ max_lag_s/dt_s; the delay is
    the peak lag refined to sub-sample precision with a parabola through the peak and
    its neighbours, ``δ = ½ (c[k−1] − c[k+1]) / (c[k−1] − 2 c[k] + c[k+1])``,
    ``delay = (k + δ) dt``. Positive when measured lags (``m(t) ≈ d(t − delay)``).

    Parameters
    ----------
    desired, measured : array_like
        Same-length signals sampled at ``dt_s``.
    dt_s : float
        Sample step (s).
    max_lag_s : float
        Largest |delay| searched (s).
    """
    d, m = _pair(desired, measured, ("desired", "measured"))
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    d = d - d.mean()
    m = m - m.mean()
    from scipy import signal  # noqa: PLC0415 (analysis only; off the nodes' start-up)

    corr = signal.correlate(m, d, mode="full", method="auto")
    lags = signal.correlation_lags(m.size, d.size, mode="full")
    max_lag = max(1, int(round(max_lag_s / dt_s)))
    keep = np.abs(lags) <= max_lag
    corr, lags = corr[keep], lags[keep]
    i = int(np.argmax(corr))
    frac = 0.0
    if 0 < i < corr.size - 1:
        c0, c1, c2 = corr[i - 1], corr[i], corr[i + 1]
        denom = c0 - 2.0 * c1 + c2
        if denom < 0.0:  # a true maximum
            frac = 0.5 * (c0 - c2) / denom
    return float((lags[i] + frac) * dt_s)


def delay_frequency_domain(
    desired: ArrayLike,
    measured: ArrayLike,
    dt_s: float,
    fmin_hz: float | None = None,
    fmax_hz: float | None = None,
) -> tuple[float, float, float]:
    """Frequency-domain evaluation index: amplitude ratio, phase and equivalent delay.

    With ``X_d, X_m`` the FFTs (``numpy.fft.rfft``, no window, no mean removal) and the
    bins ``f`` in ``[fmin_hz, fmax_hz]``::

        I   = Σ (X_m / X_d) |X_d|² / Σ |X_d|² = Σ X_m X_d* / Σ |X_d|²
        f_c = Σ f |X_d|² / Σ |X_d|²                  (power-weighted mean frequency)
        amp_ratio = |I|,  phase_rad = arg I,  delay_s = −phase_rad / (2π f_c)

    For ``m(t) = A d(t − τ)`` with d narrow-band around f_c: amp_ratio = A,
    delay_s = τ (while 2π f_c τ < π). For a broadband d the index averages e^{−j2πfτ}
    over the band, so amp_ratio falls below A and delay_s is only approximate: narrow the
    band around the response frequency. Use whole periods (or a tapered record) to limit
    leakage.

    Parameters
    ----------
    desired, measured : array_like
        Same-length signals sampled at ``dt_s``.
    dt_s : float
        Sample step (s).
    fmin_hz, fmax_hz : float or None
        Band limits (Hz). Default: all bins with f > 0 (DC excluded) up to Nyquist.

    Returns
    -------
    (amp_ratio, phase_rad, delay_s) : tuple of float
    """
    d, m = _pair(desired, measured, ("desired", "measured"))
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    xd = np.fft.rfft(d)
    xm = np.fft.rfft(m)
    f = np.fft.rfftfreq(d.size, dt_s)
    band = f > 0.0 if fmin_hz is None else f >= fmin_hz
    if fmax_hz is not None:
        band &= f <= fmax_hz
    power = np.abs(xd[band]) ** 2
    total = float(power.sum())
    if not total > 0.0:
        raise ValueError("desired has no energy in the selected band")
    index = complex(np.sum(xm[band] * np.conj(xd[band])) / total)
    f_c = float(np.sum(f[band] * power) / total)
    phase = math.atan2(index.imag, index.real)
    return abs(index), phase, -phase / (2.0 * math.pi * f_c)


def loop_area(disp: ArrayLike, force: ArrayLike) -> float:
    """Signed area ∮ f dx of a force–displacement path (J for m and N).

    Trapezoidal rule over the samples, closed by the segment from the last sample back
    to the first::

        E = Σ_k ½ (f[k] + f[k+1]) (x[k+1] − x[k]),   k = 0..n−1, index n ≡ 0

    Sign convention: with x on the horizontal and f on the vertical axis, a loop
    traversed **clockwise** gives E > 0: the work done on the element over the cycle,
    i.e. the energy it dissipates. Counter-clockwise (energy generated, e.g. the
    negative damping from an uncompensated delay) gives E < 0. Example: x = X sin ωt,
    f = k x + c ẋ over one period gives E = π c ω X². For several cycles E is the sum of
    the loop areas.
    """
    x, f = _pair(disp, force, ("disp", "force"))
    xc = np.append(x, x[0])
    fc = np.append(f, f[0])
    return float(np.sum(0.5 * (fc[1:] + fc[:-1]) * np.diff(xc)))


def equivalent_damping_ratio(disp: ArrayLike, force: ArrayLike) -> float:
    """Equivalent viscous damping ratio of a hysteresis loop.

    ::

        ζ_eq = E_D / (4π E_S),   E_S = ½ k_sec X²,
        X = (x_max − x_min) / 2,   k_sec = (f(x_max) − f(x_min)) / (x_max − x_min)

    with ``E_D = loop_area(disp, force)`` and f(x_max), f(x_min) the forces at the
    samples of largest and smallest displacement. For f = k x + c ẋ at x = X sin ωt:
    ζ_eq = c ω / (2 k).
    """
    x, f = _pair(disp, force, ("disp", "force"))
    i_max, i_min = int(np.argmax(x)), int(np.argmin(x))
    span = x[i_max] - x[i_min]
    if not span > 0.0:
        raise ValueError("disp has no range; the loop is degenerate")
    k_sec = (f[i_max] - f[i_min]) / span
    amp = 0.5 * span
    e_s = 0.5 * k_sec * amp * amp
    if e_s == 0.0:
        raise ValueError("secant stiffness is zero; the equivalent damping ratio is undefined")
    return float(loop_area(x, f) / (4.0 * math.pi * e_s))


def peak_abs(x: ArrayLike) -> float:
    """Peak absolute value ``max |x|``."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.size == 0:
        raise ValueError("x is empty")
    return float(np.max(np.abs(arr)))
