"""Tests for rths_core.metrics against closed-form answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import signal

from rths_core.metrics import (
    delay_frequency_domain,
    delay_xcorr,
    equivalent_damping_ratio,
    j1_mm,
    loop_area,
    peak_abs,
    tracking_errors,
)

DT_S = 0.002


def _band_limited_noise(n: int, dt_s: float, seed: int, fmax_hz: float = 10.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    sos = signal.butter(4, fmax_hz, btype="lowpass", fs=1.0 / dt_s, output="sos")
    return signal.sosfiltfilt(sos, rng.standard_normal(n))


def _fft_delay(x: np.ndarray, dt_s: float, delay_s: float) -> np.ndarray:
    """x(t − delay) by an exact (circular) Fourier shift, also for fractional samples."""
    f = np.fft.rfftfreq(x.size, dt_s)
    return np.fft.irfft(np.fft.rfft(x) * np.exp(-2j * np.pi * f * delay_s), n=x.size)


# ---------------------------------------------------------------------- tracking errors


@pytest.mark.parametrize("tau_s", [0.0, 0.004, 0.014, 0.046])
def test_tracking_errors_delayed_sine_closed_form(tau_s: float) -> None:
    amp_m, f_hz, dt_s = 0.01, 2.0, 0.001
    t = np.arange(int(round(5.0 / dt_s))) * dt_s  # 10 whole periods, the peak is sampled
    omega = 2.0 * np.pi * f_hz
    desired = amp_m * np.sin(omega * t)
    measured = amp_m * np.sin(omega * (t - tau_s))
    j = tracking_errors(desired, measured)
    rms_e = math.sqrt(2.0) * amp_m * abs(math.sin(omega * tau_s / 2.0))
    assert j["J1"] == pytest.approx(rms_e, rel=1e-9, abs=1e-15)
    assert j["J2"] == pytest.approx(rms_e / (amp_m / math.sqrt(2.0)), rel=1e-9, abs=1e-12)
    assert j["J3"] == pytest.approx(rms_e / amp_m, rel=1e-9, abs=1e-12)
    assert j1_mm(desired, measured) == pytest.approx(1000.0 * rms_e, rel=1e-9, abs=1e-12)


def test_tracking_errors_rejects_mismatched_lengths() -> None:
    with pytest.raises(ValueError, match="length"):
        tracking_errors(np.zeros(3), np.zeros(4))


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, 32, elements=finite),
    arrays(np.float64, 32, elements=finite),
    st.floats(1e-3, 1e3),
)
def test_tracking_errors_properties(d: np.ndarray, m: np.ndarray, scale: float) -> None:
    j = tracking_errors(d, m)
    assert j["J1"] >= 0.0
    if np.max(np.abs(d)) > 1e-6:
        js = tracking_errors(scale * d, scale * m)
        assert js["J1"] == pytest.approx(scale * j["J1"], rel=1e-9, abs=1e-12)
        assert js["J2"] == pytest.approx(j["J2"], rel=1e-9, abs=1e-12)
        assert js["J3"] == pytest.approx(j["J3"], rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------- delays


@pytest.mark.parametrize("delay_s", [0.014, 0.046, 0.015, -0.007])
def test_delay_xcorr_band_limited_noise(delay_s: float) -> None:
    desired = _band_limited_noise(10_000, DT_S, seed=1)
    measured = _fft_delay(desired, DT_S, delay_s)
    assert delay_xcorr(desired, measured, DT_S) == pytest.approx(delay_s, abs=1e-3)


def test_delay_xcorr_integer_delay_by_shift() -> None:
    desired = _band_limited_noise(10_000, DT_S, seed=2)
    lag = 23  # 46 ms
    measured = np.concatenate([np.zeros(lag), desired[:-lag]])
    assert delay_xcorr(desired, measured, DT_S, max_lag_s=0.1) == pytest.approx(0.046, abs=1e-3)


def test_delay_frequency_domain_sine() -> None:
    f_hz, tau_s, amp = 2.0, 0.020, 0.8
    t = np.arange(int(round(10.0 / DT_S))) * DT_S  # 20 whole periods
    desired = np.sin(2.0 * np.pi * f_hz * t)
    measured = amp * np.sin(2.0 * np.pi * f_hz * (t - tau_s))
    ratio, phase, delay = delay_frequency_domain(desired, measured, DT_S, 0.5, 10.0)
    assert ratio == pytest.approx(amp, rel=1e-6)
    assert phase == pytest.approx(-2.0 * np.pi * f_hz * tau_s, rel=1e-6)
    assert delay == pytest.approx(tau_s, rel=1e-6)


def test_delay_frequency_domain_narrow_band_noise_default_band() -> None:
    rng = np.random.default_rng(3)
    sos = signal.butter(4, [1.5, 2.5], btype="bandpass", fs=1.0 / DT_S, output="sos")
    desired = signal.sosfiltfilt(sos, rng.standard_normal(16_384))
    measured = 0.9 * _fft_delay(desired, DT_S, 0.010)
    ratio, _, delay = delay_frequency_domain(desired, measured, DT_S)
    assert ratio == pytest.approx(0.9, rel=2e-3)  # phase spread over the band is small
    assert delay == pytest.approx(0.010, rel=1e-2)


def test_delay_frequency_domain_broadband_amplitude_shrinks() -> None:
    # documented behaviour: the index averages e^{-jωτ} over the band, so |I| < A
    desired = _band_limited_noise(8192, DT_S, seed=4, fmax_hz=5.0)
    measured = 0.9 * _fft_delay(desired, DT_S, 0.01)
    ratio, _, delay = delay_frequency_domain(desired, measured, DT_S)
    assert 0.8 < ratio < 0.9
    assert delay == pytest.approx(0.01, rel=0.2)


# ---------------------------------------------------------------------- hysteresis


def _ellipse(n: int = 2000, reverse: bool = False) -> tuple[np.ndarray, np.ndarray, dict]:
    p = {"x_m": 0.006, "k_npm": 12.5e6, "c_nspm": 2.0e5, "omega": 4.0 * np.pi}
    t = np.arange(n) / n * (2.0 * np.pi / p["omega"])  # one period, last sample ≠ first
    if reverse:
        t = t[::-1]
    x = p["x_m"] * np.sin(p["omega"] * t)
    xdot = p["x_m"] * p["omega"] * np.cos(p["omega"] * t)
    f = p["k_npm"] * x + p["c_nspm"] * xdot
    return x, f, p


def test_loop_area_ellipse_and_sign() -> None:
    x, f, p = _ellipse()
    expected = np.pi * p["c_nspm"] * p["omega"] * p["x_m"] ** 2
    assert loop_area(x, f) == pytest.approx(expected, rel=5e-3)
    xr, fr, _ = _ellipse(reverse=True)  # counter-clockwise: energy generated
    assert loop_area(xr, fr) == pytest.approx(-expected, rel=5e-3)


def test_loop_area_elastic_and_clockwise_square() -> None:
    x = np.sin(np.linspace(0.0, 4.0 * np.pi, 500))
    assert loop_area(x, 3.0 * x) == pytest.approx(0.0, abs=1e-9)
    # clockwise unit square in the f–x plane: (0,1) → (1,1) → (1,0) → (0,0)
    assert loop_area([0.0, 1.0, 1.0, 0.0], [1.0, 1.0, 0.0, 0.0]) == pytest.approx(1.0)


def test_equivalent_damping_ratio_ellipse() -> None:
    x, f, p = _ellipse(n=4000)
    expected = p["c_nspm"] * p["omega"] / (2.0 * p["k_npm"])
    assert equivalent_damping_ratio(x, f) == pytest.approx(expected, rel=5e-3)


def test_peak_abs() -> None:
    assert peak_abs([1.0, -3.5, 2.0]) == 3.5
    with pytest.raises(ValueError):
        peak_abs([])
