"""Story springs (linear, bilinear, Bouc-Wen) and the numerical restoring force R(x)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_allocation import growth  # bytes kept over 10,000 calls after 500 of warm-up

from rths_core.numerics.hysteresis import Bilinear, BoucWen, LinearSpring
from rths_core.numerics.restoring import NumericalRestoring
from rths_core.numerics.structure import (
    RayleighDamping,
    Structure,
    StructureError,
    shear_building,
)

K0, FY, R = 10e6, 50e3, 0.1  # dy = 5 mm


# ---------------------------------------------------------------------------- bilinear


def test_bilinear_closed_form_path():
    sp = Bilinear(K0, FY, R)
    path = [  # drift [m], force [N]: elastic, yield, hardening, unloading at k0, reverse yield
        (0.002, 20e3),
        (0.005, 50e3),
        (0.010, 55e3),  # fy + r k0 (d - dy)
        (0.008, 35e3),  # unloads at k0
        (0.000, -45e3),  # elastic range 2 fy: reverse yield at 55 - 100 kN (kinematic)
        (-0.010, -55e3),  # post-yield slope r k0
        (-0.005, -5e3),  # reloading at k0
        (0.010, 55e3),  # back on the upper bound: a closed loop
    ]
    for d, f in path:
        assert sp.force(d) == pytest.approx(f, abs=1e-6), d
    sp.reset()
    assert sp.force(0.003) == pytest.approx(30e3)


def test_bilinear_is_exact_for_any_step_size():
    fine, coarse = Bilinear(K0, FY, R), Bilinear(K0, FY, R)
    d = 0.02 * np.sin(np.linspace(0, 6 * math.pi, 3001))
    f_fine = [fine.force(x) for x in d]
    # monotonic branches in one jump each: to the first peak, then to the first trough
    assert coarse.force(d[250]) == pytest.approx(f_fine[250], abs=1e-6)
    assert coarse.force(d[750]) == pytest.approx(f_fine[750], abs=1e-6)


# ---------------------------------------------------------------------------- Bouc-Wen


def test_bouc_wen_virgin_curve_is_tanh_for_n2():
    """n = 2, beta = gamma = 1/2, loading: dz/dd = (1 - z^2) / dy  ->  z = tanh(d / dy)."""
    sp = BoucWen(K0, FY, R, n=2.0)
    dy = FY / K0
    worst = 0.0
    for d in np.linspace(0.0, 0.03, 301)[1:]:
        exact = R * K0 * d + (1 - R) * FY * math.tanh(d / dy)
        worst = max(worst, abs(sp.force(float(d)) - exact))
    assert worst < 1e-7 * FY  # measured 1.0e-9 FY


def cyclic(sp, amp_m, cycles=3, per_cycle=400):
    t = np.arange(cycles * per_cycle + 1) / per_cycle
    d = amp_m * np.sin(2 * math.pi * t)
    return d, np.array([sp.force(float(x)) for x in d])


def test_bouc_wen_loop_is_closed_symmetric_and_inside_the_bilinear_envelope():
    sp = BoucWen(K0, FY, R, n=2.0)
    dy = FY / K0
    d, f = cyclic(sp, 4 * dy)
    p = 400
    c2, c3 = f[p:2 * p], f[2 * p:3 * p]
    assert np.max(np.abs(c3 - c2)) < 1e-6 * FY  # closed from the second cycle on
    assert np.max(np.abs(f[2 * p:2 * p + p // 2] + f[2 * p + p // 2:3 * p])) < 1e-6 * FY
    envelope = R * K0 * np.abs(d) + (1 - R) * FY
    assert np.all(np.abs(f) <= envelope * (1 + 1e-12))
    assert abs(sp.z) <= 1.0 + 1e-12
    bil = Bilinear(K0, FY, R)
    _, fb = cyclic(bil, 4 * dy)
    assert np.max(f[2 * p:]) > 0.9 * np.max(fb[2 * p:])  # near the bilinear peak
    # dissipated energy per cycle: bilinear 4 (1 - r) fy (D - dy) closed form; Bouc-Wen less
    area_bw = np.trapezoid(f[2 * p:3 * p + 1], d[2 * p:3 * p + 1])
    area_bl = np.trapezoid(fb[2 * p:3 * p + 1], d[2 * p:3 * p + 1])
    assert area_bl == pytest.approx(4 * (1 - R) * FY * 3 * dy, rel=1e-3)
    assert 0.5 * area_bl < area_bw < area_bl


def test_bouc_wen_substeps_are_converged():
    dy = FY / K0
    _, f = cyclic(BoucWen(K0, FY, R, n=1.0), 3 * dy, per_cycle=40)
    _, f_ref = cyclic(BoucWen(K0, FY, R, n=1.0, substeps_per_dy=1000), 3 * dy, per_cycle=40)
    assert np.max(np.abs(f - f_ref)) < 3e-5 * FY  # measured 3.7e-6 FY


@pytest.mark.parametrize("make", [lambda: LinearSpring(K0), lambda: Bilinear(K0, FY, R),
                                  lambda: BoucWen(K0, FY, R)])
def test_springs_do_not_allocate(make):
    sp = make()
    dy = FY / K0
    d = 3 * dy * np.sin(2 * math.pi * np.arange(11_000) / 400.0)
    dl = d.tolist()
    assert growth(lambda i: sp.force(dl[i])) < 1024


def test_spring_parameters_are_checked():
    with pytest.raises(ValueError):
        Bilinear(K0, -1.0, R)
    with pytest.raises(ValueError):
        Bilinear(K0, FY, 1.0)
    with pytest.raises(ValueError):
        BoucWen(K0, FY, R, n=0.0)
    with pytest.raises(ValueError):
        LinearSpring(float("inf"))


# ------------------------------------------------------------------- numerical restoring


@pytest.fixture()
def building():
    return shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], RayleighDamping())


def test_restoring_without_tested_or_springs_is_kx(building):
    nr = NumericalRestoring(building)
    x = np.array([0.01, 0.015, 0.02])
    assert np.allclose(nr.compute(x, np.zeros(3)), building.K @ x, rtol=1e-14, atol=0)


def test_tested_story_plus_its_linear_force_gives_kx(building):
    nr = NumericalRestoring(building, tested_stories={0}, springs={1: LinearSpring(20e6)})
    x = np.array([0.01, 0.015, 0.02])
    out = nr.compute(x, np.zeros(3))
    assert not np.allclose(out, building.K @ x)  # story 0 is missing until measured
    nr.add_story_force(0, 25e6 * (building.drift_operator(0) @ x), out)
    assert np.allclose(out, building.K @ x, rtol=1e-12, atol=1e-6)


def test_yielded_spring_story(building):
    nr = NumericalRestoring(building, springs={2: Bilinear(15e6, 100e3, 0.0)})
    x = np.array([0.0, 0.0, 0.02])  # story 3 drift 20 mm > dy = 6.7 mm: force capped at fy
    out = nr.compute(x, np.zeros(3))
    expected = building.K @ x
    expected[2] += 100e3 - 15e6 * 0.02
    expected[1] -= 100e3 - 15e6 * 0.02
    assert np.allclose(out, expected, rtol=1e-12, atol=1e-6)


def test_restoring_rejects_what_it_cannot_express(building):
    general = Structure(M=building.M, C=building.C, K=building.K, iota=np.ones(3))
    with pytest.raises(StructureError, match="general matrices"):
        NumericalRestoring(general, tested_stories={0})
    NumericalRestoring(general)  # fine: R = K x
    with pytest.raises(StructureError, match="both tested"):
        NumericalRestoring(building, {1}, {1: LinearSpring(20e6)})
    with pytest.raises(StructureError, match="out of range"):
        NumericalRestoring(building, {3})


def test_restoring_compute_does_not_allocate(building):
    nr = NumericalRestoring(building, {0}, {1: BoucWen(20e6, 80e3, 0.05), 2: Bilinear(15e6, 60e3)})
    out = np.zeros(3)
    xs = 0.02 * np.sin(np.arange(11_000)[:, None] * 0.02 + np.array([0.0, 0.3, 0.6]))

    def step(i):
        nr.compute(xs[i], out)

    assert growth(step) < 1024
