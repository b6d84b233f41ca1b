"""Energy balance of a nonlinear run: 3-story building, Bouc-Wen / bilinear first story,
El Centro x 0.5 (first-story drift ~ 29 mm, 4.8 x yield).

E_input = -int v^T M iota z'' dt = E_kinetic + E_damping + int R^T dx (trapezoid), at the end.
"""

from __future__ import annotations

import numpy as np
import pytest

from rths_core.ground.named import elcentro
from rths_core.numerics.hysteresis import Bilinear, BoucWen
from rths_core.numerics.linear_response import integrate_response
from rths_core.numerics.restoring import NumericalRestoring, energy_balance
from rths_core.numerics.structure import RayleighDamping, shear_building

DT = 0.002
FY = 150e3  # first story: k0 = 25 MN/m, dy = 6 mm


@pytest.fixture(scope="module")
def ground():
    gm = elcentro()
    t = np.arange(0.0, gm.duration_s + 5.0, DT)
    return 0.5 * np.interp(t, np.arange(gm.n) * gm.dt_s, gm.accel_mps2, right=0.0)


@pytest.fixture(scope="module")
def building():
    return shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], RayleighDamping((0.05, 0.05)))


def run(kind, building, ground, spring):
    nr = NumericalRestoring(building, springs={0: spring})
    return integrate_response(kind, building, DT, ground, restoring=nr.compute)


@pytest.mark.parametrize(("kind", "spring"), [
    ("newmark-implicit", "bouc_wen"), ("newmark-explicit", "bouc_wen"), ("chen-ricles", "bouc_wen"),
    ("newmark-implicit", "bilinear"),
])
def test_energy_balance_closes_within_one_percent(building, ground, kind, spring):
    sp = BoucWen(25e6, FY, 0.05) if spring == "bouc_wen" else Bilinear(25e6, FY, 0.05)
    out = run(kind, building, ground, sp)
    drift = out["x"][:, 0]
    assert np.max(np.abs(drift)) > 4 * FY / 25e6  # well into the nonlinear range
    v = out["v"]
    if kind == "chen-ricles":
        # CR's v_{k+1} = v_k + dt alpha a_k lags the true velocity by ~dt/2 (first order, see
        # test_chen_ricles_velocity_lags_half_a_step); v + dt/2 a is second order
        v = v + DT / 2 * out["a"]
    e = energy_balance(building, DT, out["x"], v, out["r"], ground)
    assert e.input_j[-1] > 4e4
    assert e.restoring_j[-1] > 0.4 * e.input_j[-1]  # hysteresis dissipates ~half the input
    # measured |error| / input: implicit 2.3e-5, explicit 4e-11, Chen-Ricles 1.9e-5
    assert abs(e.error_j[-1]) < 0.01 * e.input_j[-1]
