"""MDOF integrators against the exact discrete solution (matrix exponential, first-order hold).

3-story shear building, 1.6e5 kg floors, story k 25, 20, 15 MN/m, Rayleigh 5 % (modes 1, 2):
T = 1.219, 0.473, 0.318 s. The restoring force is K x computed at every step's target.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_allocation import growth as memory_growth  # tests/ is on the path (rootdir)

from rths_core.ground.named import elcentro
from rths_core.numerics.integrators import (
    ChenRiclesMdof,
    NewmarkExplicit,
    NewmarkImplicit,
    make_integrator,
)
from rths_core.numerics.linear_response import exact_response, integrate_response
from rths_core.numerics.structure import RayleighDamping, sdof, shear_building

KINDS = ("chen-ricles", "newmark-explicit", "newmark-implicit")
DT = 0.002


@pytest.fixture(scope="module")
def building():
    return shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], RayleighDamping((0.05, 0.05)))


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


def errors(structure, dt, ag, x0=None):
    xe, _ = exact_response(structure, dt, ag, x0)
    return {k: rel_err(integrate_response(k, structure, dt, ag, x0)["x"], xe) for k in KINDS}


# ------------------------------------------------------------ exact discrete reference, 2 ms


def test_free_vibration_against_exact(building):
    x0 = np.linalg.solve(building.K, np.full(3, 1e5))  # static deflection under 100 kN/floor
    e = errors(building, DT, np.zeros(int(10 / DT) + 1), x0)
    # measured: implicit 1.2e-4, explicit 6.3e-5, Chen-Ricles 5.1e-3 (first order from a
    # displaced start, see test_chen_ricles_is_first_order_from_a_displaced_start)
    assert e["newmark-implicit"] < 1e-3
    assert e["newmark-explicit"] < 1e-3
    assert e["chen-ricles"] < 1e-2


def test_harmonic_base_excitation_against_exact(building):
    t = np.arange(int(20 / DT) + 1) * DT
    e = errors(building, DT, 2.0 * np.sin(2 * math.pi * 1.5 * t))
    # measured: implicit 8.3e-5, explicit 7.1e-5, Chen-Ricles 8.1e-5
    for kind in KINDS:
        assert e[kind] < 1e-3, (kind, e)


def test_el_centro_against_exact(building):
    gm = elcentro()
    t = np.arange(0.0, gm.duration_s + 5.0, DT)
    ag = 0.2 * np.interp(t, np.arange(gm.n) * gm.dt_s, gm.accel_mps2, right=0.0)
    xe, _ = exact_response(building, DT, ag)
    assert np.max(np.abs(xe[:, 0])) > 5e-3  # a real response: first-story drift > 5 mm
    e = {k: rel_err(integrate_response(k, building, DT, ag)["x"], xe) for k in KINDS}
    # measured: implicit 1.8e-4, explicit 9.9e-5, Chen-Ricles 1.7e-4
    for kind in KINDS:
        assert e[kind] < 1e-3, (kind, e)


# --------------------------------------------------------------------- convergence order


def measured_order(structure, kind, dts, ag_of_t, x0=None, t_end=4.0):
    errs = []
    for dt in dts:
        t = np.arange(int(round(t_end / dt)) + 1) * dt
        ag = ag_of_t(t)
        xe, _ = exact_response(structure, dt, ag, x0)
        errs.append(rel_err(integrate_response(kind, structure, dt, ag, x0)["x"], xe))
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0]), errs


DTS = (0.004, 0.002, 0.001, 0.0005)


@pytest.mark.parametrize("kind", KINDS)
def test_second_order_from_rest(building, kind):
    """Smooth input from rest (z'' = 2 sin^2(pi 1.5 t): z''(0) = 0, a_0 = 0): slope 2."""
    order, errs = measured_order(building, kind, DTS,
                                 lambda t: 2.0 * np.sin(math.pi * 1.5 * t) ** 2)
    assert abs(order - 2.0) < 0.3, (order, errs)
    assert errs[-1] < errs[0] / 30  # 8x smaller step, ~64x smaller error


def test_chen_ricles_is_first_order_from_a_displaced_start(building):
    """x_1 = x_0 + dt v_0 + dt^2 alpha a_0 misses the dt^2/2 Taylor term when a_0 != 0: an
    O(dt^2) start-up error in x_1, i.e. an O(dt) velocity error carried along (the Newmark
    schemes stay second order)."""
    x0 = np.linalg.solve(building.K, np.full(3, 1e5))
    zero = np.zeros_like
    order_cr, _ = measured_order(building, "chen-ricles", DTS, zero, x0)
    order_nm, _ = measured_order(building, "newmark-implicit", DTS, zero, x0)
    assert abs(order_cr - 1.0) < 0.3
    assert abs(order_nm - 2.0) < 0.3


def test_chen_ricles_velocity_lags_half_a_step(building):
    """CR's v_{k+1} = v_k + dt alpha a_k is first order (~ v(t - dt/2)); v + dt/2 a is second
    order. Matters where v is used downstream (AMD law -G v, energy bookkeeping)."""
    orders = {}
    for shift in (0.0, 0.5):
        errs = []
        for dt in DTS:
            t = np.arange(int(round(4.0 / dt)) + 1) * dt
            ag = 2.0 * np.sin(math.pi * 1.5 * t) ** 2
            _, ve = exact_response(building, dt, ag)
            out = integrate_response("chen-ricles", building, dt, ag)
            errs.append(rel_err(out["v"] + shift * dt * out["a"], ve))
        orders[shift] = float(np.polyfit(np.log(DTS), np.log(errs), 1)[0])
    assert abs(orders[0.0] - 1.0) < 0.3
    assert abs(orders[0.5] - 2.0) < 0.3


# ---------------------------------------------------------------------------- stability


def growth(kind: str, omega_dt: float, n_steps: int) -> float:
    """Undamped SDOF free vibration from x0 = 1: peak of the last tenth / peak of the first."""
    s = sdof(1.0, 1.0, 0.0)  # omega = 1 rad/s, dt = omega_dt
    x = integrate_response(kind, s, omega_dt, np.zeros(n_steps + 1), np.array([1.0]))["x"]
    tenth = n_steps // 10
    return float(np.max(np.abs(x[-tenth:])) / np.max(np.abs(x[:tenth])))


def test_explicit_newmark_stability_limit_is_omega_dt_2():
    assert growth("newmark-explicit", 1.95, 20_000) < 1.0 + 1e-9  # bounded, no growth
    assert growth("newmark-explicit", 2.05, 200) > 1e10  # |lambda| = 1.5625 per step


@pytest.mark.parametrize("kind", ("chen-ricles", "newmark-implicit"))
def test_unconditionally_stable_at_omega_dt_10(kind):
    assert growth(kind, 10.0, 20_000) < 1.0 + 1e-9


# ---------------------------------------------------------------- equivalences, interface


class _ScalarReference:
    """Chen-Ricles for one DOF in Python floats, written from the paper's recurrence."""

    def __init__(self, m, c, k, dt):
        self.m, self.c, self.dt = m, c, dt
        self.alpha = 4.0 * m / (4.0 * m + 2.0 * dt * c + dt * dt * k)

    def reset(self, x0, v0, a0):
        self.x, self.v, self.a = x0, v0, a0

    def predict(self):
        self.x = self.x + self.dt * self.v + self.dt * self.dt * self.alpha * self.a
        self.v = self.v + self.dt * self.alpha * self.a

    def correct(self, load_n, restoring_n):
        self.a = (load_n - self.c * self.v - restoring_n) / self.m


def test_mdof_chen_ricles_at_n1_equals_the_scalar_recurrence():
    m, c, k, dt = 160_000.0, 200_000.0, 25e6, DT
    scalar = _ScalarReference(m, c, k, dt)
    mdof = ChenRiclesMdof([[m]], [[c]], [[k]], dt)
    scalar.reset(0.01, 0.0, -k * 0.01 / m)
    mdof.reset(np.array([0.01]), np.zeros(1), np.array([-k * 0.01 / m]))
    f = np.zeros(1)
    r = np.zeros(1)
    worst = 0.0
    for i in range(2000):
        p = 1e5 * math.sin(2 * math.pi * 2.0 * i * dt)
        scalar.predict()
        mdof.predict()
        f[0] = p
        r[0] = k * mdof.x[0]
        scalar.correct(p, k * scalar.x)
        mdof.correct(f, r)
        worst = max(worst, abs(scalar.x - mdof.x[0]) / 0.01, abs(scalar.v - mdof.v[0]),
                    abs(scalar.a - mdof.a[0]) * 1e-3)
    assert worst < 1e-12


def test_implicit_os_equals_average_acceleration_newmark_for_linear_r(building):
    """With R = K x~ the split form reproduces the classic implicit (1/2, 1/4) Newmark."""
    M, C, K = building.M, building.C, building.K
    dt = 0.01
    integ = NewmarkImplicit(M, C, K, dt)
    x0 = np.array([0.01, 0.0, -0.01])
    a0 = np.linalg.solve(M, -K @ x0)
    integ.reset(x0, np.zeros(3), a0)
    x, v, a = x0.copy(), np.zeros(3), a0.copy()
    Keff = K + 2 / dt * C + 4 / dt**2 * M
    for _ in range(200):
        integ.predict()
        integ.correct(np.zeros(3), K @ integ.x)
        rhs = M @ (4 / dt**2 * x + 4 / dt * v + a) + C @ (2 / dt * x + v)
        xn = np.linalg.solve(Keff, rhs)
        vn = 2 / dt * (xn - x) - v
        an = 4 / dt**2 * (xn - x) - 4 / dt * v - a
        x, v, a = xn, vn, an
    # measured: 3.5e-16 m and 3.0e-15 m/s after 200 steps (round-off)
    assert np.max(np.abs(integ.x - x)) < 1e-13
    assert np.max(np.abs(integ.v - v)) < 1e-12


def test_targets_after_predict_and_a_pred(building):
    integ = NewmarkExplicit(building.M, building.C, building.K, DT)
    x0, v0, a0 = np.array([1e-3, 2e-3, 3e-3]), np.array([0.1, 0.0, -0.1]), np.array([1.0, 2, 3])
    integ.reset(x0, v0, a0)
    integ.predict()
    assert np.allclose(integ.x, x0 + DT * v0 + DT**2 / 2 * a0, rtol=0, atol=1e-15)
    assert np.allclose(integ.v, v0 + DT / 2 * a0, rtol=0, atol=1e-15)
    assert np.array_equal(integ.a_pred, a0)


@pytest.mark.parametrize("kind", KINDS)
def test_predict_correct_do_not_allocate(building, kind):
    integ = make_integrator(kind, building.M, building.C, building.K, DT)
    f = np.zeros(3)
    r = np.zeros(3)
    K = building.K
    integ.reset(np.array([0.01, 0.0, 0.0]), np.zeros(3), np.zeros(3))

    def step(i):
        integ.predict()
        np.dot(K, integ.x, out=r)
        f[:] = 0.0
        integ.correct(f, r)

    assert memory_growth(step) < 1024  # bytes kept over 10,000 steps after 500 of warm-up
    assert np.max(np.abs(integ.x)) > 1e-6  # it really ran


def test_make_integrator_rejects_bad_input(building):
    with pytest.raises(ValueError, match="unknown integrator"):
        make_integrator("rk4", building.M, building.C, building.K, DT)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n x n"):
        make_integrator("chen-ricles", building.M, building.C[:2, :2], building.K, DT)
    with pytest.raises(ValueError, match="dt"):
        make_integrator("newmark-implicit", building.M, building.C, building.K, 0.0)

