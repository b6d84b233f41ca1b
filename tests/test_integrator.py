"""The Chen-Ricles integrator at one DOF against closed-form answers."""

import math

import numpy as np
import pytest

from rths_core.numerics.integrators import ChenRiclesMdof

M, C, K = 160_000.0, 200_000.0, 25_000_000.0


def run_sdof(m, c, k, dt, n, x0=0.0, v0=0.0, load=lambda t: 0.0):
    integ = ChenRiclesMdof([[m]], [[c]], [[k]], dt)
    integ.reset(np.array([x0]), np.array([v0]), np.array([(load(0.0) - c * v0 - k * x0) / m]))
    xs = np.zeros(n + 1)
    xs[0] = x0
    f, r = np.zeros(1), np.zeros(1)
    for i in range(1, n + 1):
        integ.predict()
        f[0] = load(i * dt)
        r[0] = k * integ.x[0]
        integ.correct(f, r)
        xs[i] = integ.x[0]
    return xs


def test_alpha_is_the_chen_ricles_value():
    dt = 0.002
    integ = ChenRiclesMdof([[M]], [[C]], [[K]], dt)
    assert integ.alpha[0, 0] == pytest.approx(4 * M / (4 * M + 2 * dt * C + dt * dt * K))


def test_damped_free_vibration_matches_closed_form():
    dt = 0.002
    wn = math.sqrt(K / M)
    zeta = C / (2 * math.sqrt(K * M))
    wd = wn * math.sqrt(1 - zeta**2)
    x0 = 0.01
    n = 2000
    xs = run_sdof(M, C, K, dt, n, x0=x0)
    t = np.arange(n + 1) * dt
    exact = x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(xs - exact)) < 0.002 * x0 * 10  # < 2 % of x0 over 4 s (8 cycles)
    assert np.max(np.abs(xs - exact)) > 0  # it is a numerical solution, not the formula


def test_period_elongation_equals_trapezoidal_rule():
    """For linear systems CR equals the trapezoidal rule: w~ dt = 2 atan(w dt / 2)."""
    dt = 0.02  # coarse, to make the elongation measurable
    wn = math.sqrt(K / M)
    xs = run_sdof(M, 0.0, K, dt, 5000, x0=1.0)
    # zero up-crossings -> numerical period
    s = np.sign(xs)
    up = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    frac = xs[up] / (xs[up] - xs[up + 1])
    tz = (up + frac) * dt
    period = np.mean(np.diff(tz))
    expected = 2 * math.pi * dt / (2 * math.atan(wn * dt / 2))
    assert period == pytest.approx(expected, rel=1e-3)
    # and no amplitude decay or growth (no numerical damping, stable)
    assert np.max(np.abs(xs[-500:])) == pytest.approx(np.max(np.abs(xs[:500])), rel=1e-3)


def test_harmonic_steady_state_amplitude():
    dt = 0.002
    f = 1.5
    w = 2 * math.pi * f
    p0 = 100_000.0
    n = int(20 / dt)
    xs = run_sdof(M, C, K, dt, n, load=lambda t: p0 * math.sin(w * t))
    amp = np.max(np.abs(xs[-int(4 / dt):]))
    exact = p0 / math.sqrt((K - M * w * w) ** 2 + (C * w) ** 2)
    assert amp == pytest.approx(exact, rel=0.01)


def test_resonance_amplitude_is_static_over_two_zeta():
    dt = 0.002
    wn = math.sqrt(K / M)
    p0 = 50_000.0
    zeta = C / (2 * math.sqrt(K * M))
    xs = run_sdof(M, C, K, dt, int(30 / dt), load=lambda t: p0 * math.sin(wn * t))
    amp = np.max(np.abs(xs[-int(3 / dt):]))
    assert amp == pytest.approx(p0 / K / (2 * zeta), rel=0.02)


def test_invalid_parameters_raise():
    with pytest.raises(ValueError):  # a zero mass: singular (numpy's LinAlgError)
        ChenRiclesMdof([[0.0]], [[1.0]], [[1.0]], 0.002)
    with pytest.raises(ValueError):
        ChenRiclesMdof([[1.0]], [[1.0]], [[1.0]], 0.0)
