"""ShakingTable against the analytic second-order servo with dead time."""

from __future__ import annotations

import cmath
import math
import tracemalloc

import numpy as np
import pytest

from plant_emulators.shaking_table import ShakingTable, ShakingTableParams
from plant_emulators.transfer_function import TransferFunctionParams

DT = 0.002


def _run_sine(
    table: ShakingTable, f_hz: float, amp: float, seconds: float
) -> dict[str, np.ndarray]:
    w = 2 * math.pi * f_hz
    n = int(round(seconds / DT))
    out = {k: np.empty(n) for k in ("d", "v", "a")}
    for k in range(n):
        table.step(amp * math.sin(w * (k + 0.5) * DT))  # mid-step sampling: see TF tests
        out["d"][k], out["v"][k], out["a"][k] = table.disp_m, table.vel_mps, table.accel_mps2
    out["t"] = (np.arange(n) + 1) * DT
    return out


def test_params_validation() -> None:
    with pytest.raises(ValueError, match="damping_ratio"):
        ShakingTableParams(damping_ratio=0.0)
    with pytest.raises(ValueError, match="dead_time_s"):
        ShakingTableParams(dead_time_s=-0.1)


def test_sine_steady_state_matches_analytic() -> None:
    p = ShakingTableParams()
    f_hz, amp = 2.0, 0.01
    r = _run_sine(ShakingTable(p, DT), f_hz, amp, 5.0)
    w = 2 * math.pi * f_hz
    wn, z, lag = 2 * math.pi * p.natural_freq_hz, p.damping_ratio, p.dead_time_s
    g = wn**2 * cmath.exp(-1j * w * lag) / (wn**2 - w**2 + 2j * z * wn * w)
    keep = r["t"] >= 1.0 - 1e-9
    t = r["t"][keep]
    sinc = math.sin(w * DT / 2) / (w * DT / 2)
    # The held (ZOH) command makes the fast servo (ω_n·dt = 0.13) ripple at the sample rate;
    # ÿ at the sample instants carries ~1 % of that ripple, y and ẏ much less.
    for key, factor, tol in (("d", 1.0, 1e-3), ("v", 1j * w, 2e-3), ("a", -(w**2), 0.015)):
        expect = amp * sinc * np.imag(g * factor * np.exp(1j * w * t))
        err = np.max(np.abs(r[key][keep] - expect))
        assert err < tol * amp * abs(g * factor), key


def test_accel_is_second_derivative_of_disp() -> None:
    r = _run_sine(ShakingTable(ShakingTableParams(), DT), 2.0, 0.01, 3.0)
    d, v, a = r["d"], r["v"], r["a"]
    fd2 = (d[2:] - 2 * d[1:-1] + d[:-2]) / DT**2
    fd1 = (d[2:] - d[:-2]) / (2 * DT)
    # central differences are O(dt²·y'''') off; with the sample-rate ripple that is ~0.8 %
    assert np.max(np.abs(fd2 - a[1:-1])) < 0.012 * np.max(np.abs(a))
    assert np.max(np.abs(fd1 - v[1:-1])) < 0.005 * np.max(np.abs(v))


def test_step_response_second_order() -> None:
    """Underdamped unit step, dead time L: y = 1 − e^{−ζωτ}(cos ω_d τ + ζ/√(1−ζ²) sin ω_d τ)."""
    p = ShakingTableParams(damping_ratio=0.3)
    table = ShakingTable(p, DT)
    wn, z, lag = 2 * math.pi * p.natural_freq_hz, p.damping_ratio, p.dead_time_s
    wd = wn * math.sqrt(1 - z * z)
    for k in range(1, 300):
        table.step(0.01)
        tau = k * DT - lag
        expect = 0.0 if tau <= 1e-12 else 0.01 * (
            1 - math.exp(-z * wn * tau) * (math.cos(wd * tau) + z / math.sqrt(1 - z * z)
                                           * math.sin(wd * tau)))
        assert table.disp_m == pytest.approx(expect, abs=1e-11)


def test_noise_reset_and_stroke() -> None:
    p = ShakingTableParams(noise_std_mps2=0.05, seed=3, stroke_m=0.02)
    table = ShakingTable(p, DT)
    first = []
    for _ in range(300):
        table.step(0.05)
        first.append(table.measured_accel_mps2)
    assert table.disp_m == 0.02 and table.stroke_limited
    table.reset()
    assert table.disp_m == 0.0 and table.accel_mps2 == 0.0
    again = []
    for _ in range(300):
        table.step(0.05)
        again.append(table.measured_accel_mps2)
    assert first == again


def test_tf_override() -> None:
    tf = TransferFunctionParams(num=(1.0,), den=(0.02, 1.0))  # relative degree 1
    table = ShakingTable(ShakingTableParams(tf=tf), DT)
    table.step(0.01)
    assert table.disp_m == pytest.approx(0.01 * (1 - math.exp(-DT / 0.02)))
    assert table.vel_mps == pytest.approx((0.01 - table.disp_m) / 0.02)


def test_step_allocation_free() -> None:
    table = ShakingTable(ShakingTableParams(noise_std_mps2=0.01), DT)
    for k in range(200):
        table.step(0.01 * math.sin(0.02 * k))
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(10_000):
        table.step(0.01 * math.sin(0.02 * k))
        _ = table.accel_mps2 + table.vel_mps + table.disp_m + table.measured_accel_mps2
    growth = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert growth < 500
