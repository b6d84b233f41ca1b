"""DeadTimeTF and HydraulicActuator against closed-form FOPDT answers."""

from __future__ import annotations

import cmath
import math
import tracemalloc
from collections.abc import Callable

import numpy as np
import pytest

from plant_emulators.hydraulic_actuator import HydraulicActuator, HydraulicActuatorParams
from plant_emulators.transfer_function import DeadTimeTF, TransferFunctionParams

DT = 0.002
L, T = 0.014, 0.030


def _net_growth(step: Callable[[int], object], n: int = 10_000) -> int:
    for k in range(200):
        step(k)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(n):
            step(k)
        return tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()


def _fit_sine(t: np.ndarray, y: np.ndarray, omega: float) -> complex:
    """Complex amplitude c with y ≈ Im(c e^{jωt}) (least squares on sin and cos)."""
    m = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    a, b = np.linalg.lstsq(m, y, rcond=None)[0]
    return complex(a, b)  # a sin + b cos = Im((a + jb) e^{jωt})


def _sine_response(step: Callable[[float], float], f_hz: float, dt: float) -> complex:
    """Steady-state complex gain from a unit sine; input sampled mid-step.

    A ZOH of samples taken at the middle of each hold interval has the sine itself as
    fundamental (amplitude sinc(ω dt / 2) ≈ 1), so the measured gain is that of the plant.
    """
    w = 2 * math.pi * f_hz
    n = int(round(6.0 / dt))
    y = np.empty(n)
    for k in range(n):
        y[k] = step(math.sin(w * (k + 0.5) * dt))
    t = (np.arange(n) + 1) * dt
    keep = t >= 2.0 + 1e-9  # whole periods after the transient
    sinc = math.sin(w * dt / 2) / (w * dt / 2)
    return _fit_sine(t[keep], y[keep], w) / sinc


def test_params_validation() -> None:
    with pytest.raises(ValueError, match="den"):
        TransferFunctionParams(num=(1.0,), den=(0.0, 1.0))
    with pytest.raises(ValueError, match="improper"):
        TransferFunctionParams(num=(1.0, 0.0, 0.0), den=(1.0, 1.0))
    with pytest.raises(ValueError, match="dead_time_s"):
        TransferFunctionParams(num=(1.0,), den=(1.0, 1.0), dead_time_s=-1.0)
    with pytest.raises(ValueError, match="lag_s"):
        HydraulicActuatorParams(lag_s=0.0)
    with pytest.raises(ValueError, match="stroke_m"):
        HydraulicActuatorParams(stroke_m=-1.0)


@pytest.mark.parametrize("gain", [1.0, 0.8])
def test_step_response_is_exact_fopdt(gain: float) -> None:
    act = HydraulicActuator(HydraulicActuatorParams(gain=gain), DT)
    for k in range(1, 200):
        y = act.step(1e-3)
        t = k * DT
        expect = 0.0 if t <= L + 1e-12 else gain * 1e-3 * (1 - math.exp(-(t - L) / T))
        assert y == pytest.approx(expect, abs=1e-12)  # 1e-9 of the 1e-3 m step


def test_frequency_response_matches_g_jw() -> None:
    p = TransferFunctionParams(num=(1.0,), den=(T, 1.0), dead_time_s=L)
    for f_hz in (1.0, 2.0):
        tf = DeadTimeTF(p, DT)
        g = _sine_response(tf.step, f_hz, DT)
        w = 2 * math.pi * f_hz
        g_exact = cmath.exp(-1j * w * L) / (1 + 1j * w * T)
        assert g_exact == pytest.approx(p.frequency_response(w))
        assert abs(g) == pytest.approx(abs(g_exact), rel=0.01)
        assert cmath.phase(g) == pytest.approx(cmath.phase(g_exact), rel=0.01)


def test_identification_tangent_at_inflection_recovers_l_and_t() -> None:
    """The paper's identification: tangent at the steepest point of the step response."""
    dt = 0.0005
    act = HydraulicActuator(HydraulicActuatorParams(), dt)
    y = np.array([0.0] + [act.step(0.01) for _ in range(400)])
    t = np.arange(len(y)) * dt
    slope = np.diff(y) / dt
    i = int(np.argmax(slope))
    tm, ym = 0.5 * (t[i] + t[i + 1]), 0.5 * (y[i] + y[i + 1])
    y_final = y[-1]
    l_est = tm - ym / slope[i]
    t_est = tm + (y_final - ym) / slope[i] - l_est
    assert l_est == pytest.approx(L, rel=0.03)
    assert t_est == pytest.approx(T, rel=0.03)


def test_derivatives_first_order() -> None:
    """Relative degree 1: ẏ = (α u − y)/T from the state; ÿ by backward difference."""
    tf = DeadTimeTF(TransferFunctionParams((1.0,), (T, 1.0), 0.0), DT)
    y = tf.step(1.0)
    yd, _ = tf.derivatives()
    assert yd == pytest.approx((1.0 - y) / T)


def test_second_order_derivatives_and_reset() -> None:
    w, z = 20.0, 0.5
    tf = DeadTimeTF(TransferFunctionParams((w * w,), (1.0, 2 * z * w, w * w), 0.004), DT)
    for _ in range(2000):
        tf.step(0.5)
    yd, ydd = tf.derivatives()
    assert tf.output == pytest.approx(0.5, abs=1e-9)
    assert abs(yd) < 1e-8 and abs(ydd) < 1e-6
    tf.reset(0.2)
    assert tf.step(0.2) == pytest.approx(0.2)
    tf.reset()
    assert tf.output == 0.0 and tf.step(0.0) == 0.0


def test_proper_tf_and_static_gain() -> None:
    lead = DeadTimeTF(TransferFunctionParams((2.0, 1.0), (1.0, 1.0)), DT)  # (2s+1)/(s+1)
    assert lead.step(1.0) == pytest.approx(1.0 + math.exp(-DT), rel=1e-9)
    g = DeadTimeTF(TransferFunctionParams((3.0,), (1.5,), 2 * DT), DT)
    assert [g.step(1.0) for _ in range(3)] == [0.0, 0.0, 2.0]


def test_stroke_clip_and_flag() -> None:
    act = HydraulicActuator(HydraulicActuatorParams(stroke_m=0.01), DT)
    for _ in range(200):
        y = act.step(0.02)
    assert y == 0.01 and act.stroke_limited and act.true_disp_m == 0.01


def test_noise_deterministic_and_quantized() -> None:
    p = HydraulicActuatorParams(noise_std_m=1e-5, quantization_m=1e-6, seed=7)
    a, b = HydraulicActuator(p, DT), HydraulicActuator(p, DT)
    ya = [a.step(1e-3) for _ in range(500)]
    yb = [b.step(1e-3) for _ in range(500)]
    assert ya == yb
    assert all(abs(v / 1e-6 - round(v / 1e-6)) < 1e-6 for v in ya)
    err = np.array(ya[100:]) - 1e-3
    assert 0.5e-5 < float(np.std(err)) < 2e-5
    a.reset()
    assert [a.step(1e-3) for _ in range(500)] == ya


def test_arbitrary_tf_override() -> None:
    tf = TransferFunctionParams(num=(1.0,), den=(0.01, 1.0), dead_time_s=0.0)
    act = HydraulicActuator(HydraulicActuatorParams(tf=tf), DT)
    assert act.step(0.01) == pytest.approx(0.01 * (1 - math.exp(-DT / 0.01)))


def test_step_allocation_free() -> None:
    act = HydraulicActuator(HydraulicActuatorParams(noise_std_m=1e-5, quantization_m=1e-6), DT)
    assert _net_growth(lambda k: act.step(1e-3 * math.sin(0.01 * k))) < 500
    tf = DeadTimeTF(TransferFunctionParams((400.0,), (1.0, 20.0, 400.0), 0.01), DT)

    def st(k: int) -> None:
        tf.step(math.sin(0.01 * k))
        tf.derivatives()

    assert _net_growth(st) < 500


@pytest.mark.parametrize("num, den", [
    ((1.0,), (0.03, 1.0)),  # FOPDT's lag
    ((400.0,), (1.0, 28.0, 400.0)),  # a shaking table's second order
    ((2.0, 3.0), (0.5, 2.0, 7.0)),  # a zero, den[0] != 1
    ((1.0, 0.0, 2.0), (1.0, 3.0, 5.0)),  # proper: a direct feed-through D
    ((0.0, 0.0, 4.0), (2.0, 1.0, 3.0)),  # leading numerator zeros
    ((5.0,), (2.0,)),  # static gain
    ((1.0, 2.0), (1.0, 0.0, 0.0, 0.0)),  # a triple integrator
])
def test_state_space_bit_identical_to_scipy_signal(num: tuple, den: tuple) -> None:
    """tf2ss and zoh (numpy + scipy.linalg.expm, so that a slave's start-up skips
    scipy.signal) give scipy.signal's tf2ss and cont2discrete(zoh) bit for bit."""
    import warnings

    from scipy import signal

    from plant_emulators.transfer_function import tf2ss, zoh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        ref = signal.tf2ss(np.asarray(num, float), np.asarray(den, float))
    ours = tf2ss(np.asarray(num, float), np.asarray(den, float))
    for r, o in zip(ref, ours, strict=True):
        assert r.shape == o.shape and np.array_equal(r, o)
    a, b, c, d = ours
    if a.shape[0] > 0 and len(den) > 1:
        ad, bd, _, _, _ = signal.cont2discrete((a, b, c, d), DT, method="zoh")
        ad2, bd2 = zoh(a, b, DT)
        assert np.array_equal(ad, ad2) and np.array_equal(bd, bd2)


def test_improper_tf_refused() -> None:
    from plant_emulators.transfer_function import tf2ss

    with pytest.raises(ValueError, match="Improper"):
        tf2ss(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0]))
