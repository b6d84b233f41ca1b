"""RCColumn hysteresis: elastic range, backbone, Takeda rules, robustness, calibration."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_emulators.rc_column import RCColumn, RCColumnParams
from plant_emulators.rc_column_calibration import run_protocol, static_protocol, summarize

P = RCColumnParams()
MM = 1e-3


def test_params_validation() -> None:
    with pytest.raises(ValueError, match="k0_n_per_m"):
        RCColumnParams(k0_n_per_m=0.0)
    with pytest.raises(ValueError, match="yield_disp_m"):
        RCColumnParams(yield_disp_m=0.001)
    with pytest.raises(ValueError, match="crack_force_n < yield_force_n"):
        RCColumnParams(yield_force_n=20e3)
    with pytest.raises(ValueError, match="softening_n_per_m"):
        RCColumnParams(softening_n_per_m=1.0)


def test_initial_stiffness_and_elastic_cycles() -> None:
    col = RCColumn(P)
    assert P.k0_n_per_m == 12.5e6
    for d in np.concatenate([np.linspace(0, 1.5, 30), np.linspace(1.5, -1.5, 60),
                             np.linspace(-1.5, 1.0, 50)]) * MM:
        assert col.force(float(d)) == pytest.approx(12.5e6 * d, abs=1e-6)
        assert col.tangent_n_per_m == 12.5e6
    delta, force = run_protocol(RCColumn(P), static_protocol((0.0015,)))
    assert summarize(delta, force)["energy_per_cycle_j"][0] == pytest.approx(0.0, abs=1e-9)


def test_monotonic_push_follows_symmetric_backbone() -> None:
    pos, neg = RCColumn(P), RCColumn(P)
    for d in np.linspace(0.0, 40 * MM, 401)[1:]:
        fp, fn = pos.force(float(d)), neg.force(float(-d))
        assert fp == pytest.approx(P.backbone(float(d)), rel=1e-12)
        assert fn == -fp
    # backbone corner points
    assert P.backbone(P.crack_disp_m) == pytest.approx(P.crack_force_n)
    assert P.backbone(P.yield_disp_m) == pytest.approx(P.yield_force_n)
    assert P.backbone(P.peak_disp_m) == pytest.approx(P.peak_force_n)
    assert P.backbone(1.0) == P.residual_force_n


def test_calibration_targets() -> None:
    """Essentially linear to ~2 mm, yield ~6.5 mm / 65 kN, peak 80 kN at 16 mm."""
    assert 1.5 * MM <= P.crack_disp_m <= 2.0 * MM
    assert 5 * MM <= P.yield_disp_m <= 7 * MM and 60e3 <= P.yield_force_n <= 70e3
    assert 12 * MM <= P.peak_disp_m <= 20 * MM
    assert P.backbone(30 * MM) < P.peak_force_n


def test_static_protocol_energy_grows_and_loops_repeat() -> None:
    prot = static_protocol()
    assert len(prot) == 1 + 4 * 50 * 3 * 5 and prot[0] == 0.0 and prot[-1] == 0.0
    col = RCColumn(P)
    delta, force = run_protocol(col, prot)
    s = summarize(delta, force)
    e = s["energy_per_cycle_j"]
    assert all(b > a for a, b in zip(e[1:], e[2:], strict=False))  # strictly from 3 mm on
    assert e[0] >= 0.0
    assert all(v > 0.0 for v in e[1:])
    # secant stiffness decreases with amplitude, starting at k0
    k = s["secant_stiffness_n_per_m"]
    assert k[0] == pytest.approx(12.5e6)
    assert all(b < a for a, b in zip(k, k[1:], strict=False))
    # symmetric peaks
    assert np.allclose(s["peak_force_pos_n"], -np.array(s["peak_force_neg_n"]))
    # no cyclic degradation in the Takeda rules: cycles 2 and 3 at an amplitude coincide
    n = 4 * 50
    for j in range(5):
        c2 = force[1 + (3 * j + 1) * n: 1 + (3 * j + 2) * n]
        c3 = force[1 + (3 * j + 2) * n: 1 + (3 * j + 3) * n]
        assert np.allclose(c2, c3, atol=1e-6)
    # after the protocol the column is not at rest force-free at zero deformation
    assert col.peak_deformation_m == pytest.approx(7.5 * MM)


def _unloading_stiffness(peak_m: float) -> float:
    col = RCColumn(P)
    for d in np.linspace(0.0, peak_m, 200)[1:]:
        col.force(float(d))
    f0 = col.force_n
    f1 = col.force(peak_m - 1e-5)
    return (f0 - f1) / 1e-5


def test_unloading_stiffness_degrades_after_yield() -> None:
    k_crack = _unloading_stiffness(6 * MM)
    k10 = _unloading_stiffness(10 * MM)
    k20 = _unloading_stiffness(20 * MM)
    kcy = (P.crack_force_n + P.yield_force_n) / (P.crack_disp_m + P.yield_disp_m)
    assert _unloading_stiffness(1 * MM) == pytest.approx(P.k0_n_per_m)
    assert k_crack == pytest.approx(kcy)
    assert k10 == pytest.approx(kcy * (P.yield_disp_m / (10 * MM)) ** 0.4, rel=1e-9)
    assert k20 < k10 < k_crack < P.k0_n_per_m


def test_reload_aims_at_previous_peak_and_inner_loop_returns() -> None:
    col = RCColumn(P)
    for d in np.linspace(0, 10 * MM, 101)[1:]:
        col.force(float(d))
    f_peak = col.force_n
    # unload to zero force, then reload toward the negative peak (cracking point, unvisited)
    col.force(-P.crack_disp_m)
    assert col.force_n == pytest.approx(-P.crack_force_n)
    # back to +10 mm: lands on the previous peak
    assert col.force(10 * MM) == pytest.approx(f_peak)
    # inner loop: partial unload then reload retraces to the same point
    col.force(8 * MM)
    col.force(9 * MM)
    assert col.force(10 * MM) == pytest.approx(f_peak)
    assert col.force(10.5 * MM) == pytest.approx(P.backbone(10.5 * MM))
    assert col.tangent_n_per_m == pytest.approx(P.hardening_stiffness_n_per_m)


def test_large_step_equals_fine_path() -> None:
    fine, coarse = RCColumn(P), RCColumn(P)
    for target in (12 * MM, -8 * MM, 20 * MM, -25 * MM, 3 * MM):
        start = fine.deformation_m
        for d in np.linspace(start, target, 500)[1:]:
            fine.force(float(d))
        coarse.force(target)
        assert coarse.force_n == pytest.approx(fine.force_n, rel=1e-9, abs=1e-6)


paths = st.lists(st.floats(min_value=-0.06, max_value=0.06, allow_nan=False), min_size=1,
                 max_size=200)


@settings(max_examples=200, deadline=None)
@given(paths)
def test_random_paths_finite_and_bounded(path: list[float]) -> None:
    col = RCColumn(P)
    for d in path:
        f = col.force(d)
        assert math.isfinite(f) and math.isfinite(col.tangent_n_per_m)
        # never beyond the strongest backbone point reached so far
        dm = col.peak_deformation_m
        fmax = max(P.backbone(a) for a in (min(dm, P.peak_disp_m), dm, P.crack_disp_m))
        assert abs(f) <= fmax * (1 + 1e-9) + 1e-6
    col.force(0.1)
    assert col.force_n == pytest.approx(P.backbone(0.1))


@settings(max_examples=100, deadline=None)
@given(paths, st.integers(min_value=2, max_value=20))
def test_subdivision_invariance(path: list[float], n: int) -> None:
    """Rate independence: subdividing every monotonic segment changes nothing."""
    a, b = RCColumn(P), RCColumn(P)
    prev = 0.0
    for d in path:
        for x in np.linspace(prev, d, n + 1)[1:]:
            b.force(float(x))
        a.force(d)
        prev = d
        assert a.force_n == pytest.approx(b.force_n, rel=1e-9, abs=1e-6)


def test_nonfinite_input_rejected_and_reset() -> None:
    col = RCColumn(P)
    with pytest.raises(ValueError, match="finite"):
        col.force(float("nan"))
    col.force(0.02)
    col.force(-0.01)
    col.reset()
    assert col.force_n == 0.0 and col.peak_deformation_m == 0.0
    assert col.force(1 * MM) == pytest.approx(12.5e3)


def test_force_allocation_free() -> None:
    col = RCColumn(P)
    rng = np.random.default_rng(0)
    path = [float(v) for v in 0.02 * np.sin(np.arange(10_200) * 0.05) + 1e-3
            * rng.standard_normal(10_200)]
    for d in path[:200]:
        col.force(d)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for d in path[200:]:
        col.force(d)
        _ = col.tangent_n_per_m
    growth = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert growth < 500
