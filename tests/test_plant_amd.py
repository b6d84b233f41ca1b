"""ActiveMassDamper: free flight, limits, latch, stoppers, friction and the reaction force."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from plant_emulators.amd import (
    FLAG_FORCE_SATURATED,
    FLAG_LIMIT_TRIPPED,
    FLAG_ON_STOPPER,
    FLAG_VELOCITY_LIMITED,
    ActiveMassDamper,
    ActiveMassDamperParams,
    volts_to_newtons,
)

DT = 0.002
M = 52.1
FRICTIONLESS = ActiveMassDamperParams(coulomb_friction_n=0.0, viscous_friction_n_s_per_m=0.0)


def test_params_validation() -> None:
    with pytest.raises(ValueError, match="moving_mass_kg"):
        ActiveMassDamperParams(moving_mass_kg=0.0)
    with pytest.raises(ValueError, match="limit_sensor_m"):
        ActiveMassDamperParams(limit_sensor_m=0.5)
    with pytest.raises(ValueError, match="n_sub"):
        ActiveMassDamper(ActiveMassDamperParams(n_sub=3), DT)


@pytest.mark.parametrize("force, a_table", [(300.0, 0.0), (-800.0, 0.0), (200.0, 1.5)])
def test_constant_force_from_rest(force: float, a_table: float) -> None:
    """m s̈ = F − m ÿ  ⇒  s = (F/m − ÿ) t²/2, exact for the leapfrog scheme."""
    amd = ActiveMassDamper(FRICTIONLESS, DT)
    for k in range(1, 41):  # 80 ms: below the 1.5 m/s speed limit
        q = amd.step(force, a_table)
        t = k * DT
        acc = force / M - a_table
        assert amd.stroke_m == pytest.approx(acc * t * t / 2, rel=1e-9, abs=1e-15)
        assert amd.vel_mps == pytest.approx(acc * t, rel=1e-9, abs=1e-15)
        assert q == pytest.approx(-force, rel=1e-9)
        assert amd.flags == 0


def test_force_saturation() -> None:
    amd = ActiveMassDamper(FRICTIONLESS, DT)
    q = amd.step(5000.0, 0.0)
    assert amd.motor_force_n == 1500.0 and amd.saturated
    assert amd.flags & FLAG_FORCE_SATURATED
    assert q == pytest.approx(-1500.0)
    assert amd.stroke_m == pytest.approx(1500.0 / M * DT**2 / 2)
    amd.step(-1e4, 0.0)
    assert amd.motor_force_n == -1500.0
    amd.step(100.0, 0.0)
    assert not amd.saturated and not amd.flags & FLAG_FORCE_SATURATED
    assert volts_to_newtons(2.0) == 520.0 and amd.volts_to_newtons(-1.0) == -260.0


def test_velocity_limit() -> None:
    amd = ActiveMassDamper(ActiveMassDamperParams(), DT)
    vmax, limited = 0.0, False
    for _ in range(150):  # 1500 N accelerates 52.1 kg to 1.5 m/s in 52 ms, 0.3 m is 0.2 s
        amd.step(1500.0, 0.0)
        vmax = max(vmax, amd.vel_mps)
        limited |= bool(amd.flags & FLAG_VELOCITY_LIMITED)
        if amd.stroke_m > 0.3:
            break
    assert limited
    assert vmax <= 1.5 + 1e-9
    assert amd.vel_mps == pytest.approx(1.5, abs=1e-3)
    assert amd.motor_force_n == pytest.approx(10.0 + 20.0 * 1.5, rel=0.05)  # holds friction


def test_limit_sensor_latches_motor_off_and_stopper_holds() -> None:
    amd = ActiveMassDamper(ActiveMassDamperParams(), DT)
    s_max, tripped_at = 0.0, None
    for k in range(1500):
        amd.step(1500.0, 0.0)  # keep commanding full force
        s_max = max(s_max, amd.stroke_m)
        if amd.limit_tripped and tripped_at is None:
            tripped_at = k
            assert amd.stroke_m >= 0.395
            assert amd.stroke_m < 0.395 + 1.5 * DT
            assert amd.motor_force_n == 0.0
        if tripped_at is not None:
            assert amd.flags & FLAG_LIMIT_TRIPPED and amd.motor_force_n == 0.0
    assert tripped_at is not None
    assert 0.408 < s_max < 0.408 + 0.005  # hits the stopper at ~1.5 m/s, a few mm at most
    # latched: a reverse command does nothing until reset
    amd.step(-1500.0, 0.0)
    assert amd.motor_force_n == 0.0 and amd.limit_tripped
    amd.reset()
    assert not amd.limit_tripped and amd.stroke_m == 0.0
    amd.step(-1500.0, 0.0)
    assert amd.motor_force_n == -1500.0 and amd.flags == 0


def test_stopper_contact_with_table_shaking() -> None:
    """No motor; the table shakes hard enough to throw the mass on the stoppers."""
    amd = ActiveMassDamper(ActiveMassDamperParams(), DT)
    w = 2 * math.pi * 1.0
    hit, s_max = False, 0.0
    for k in range(3000):
        amd.step(0.0, 6.0 * math.sin(w * k * DT))
        hit |= bool(amd.flags & FLAG_ON_STOPPER)
        s_max = max(s_max, abs(amd.stroke_m))
        assert math.isfinite(amd.stroke_m) and math.isfinite(amd.vel_mps)
    assert hit
    assert s_max < 0.408 + 0.005


def test_reaction_is_minus_mass_times_absolute_accel() -> None:
    """q = −m (Δṡ/dt + ÿ) for every step, with friction, limits and stopper hits."""
    amd = ActiveMassDamper(ActiveMassDamperParams(), DT)
    rng = np.random.default_rng(1)
    for k in range(4000):
        a_t = 4.0 * math.sin(0.01 * k) + rng.normal(0.0, 0.5)
        f = 2000.0 * math.sin(0.013 * k) + rng.normal(0.0, 200.0)
        v0 = amd.vel_mps
        q = amd.step(f, a_t)
        assert q == pytest.approx(-M * ((amd.vel_mps - v0) / DT + a_t), rel=1e-9, abs=1e-6)


def test_coulomb_friction_sticks_below_threshold() -> None:
    p = ActiveMassDamperParams(coulomb_friction_n=10.0, viscous_friction_n_s_per_m=0.0)
    amd = ActiveMassDamper(p, DT)
    for _ in range(500):
        q = amd.step(8.0, 0.0)
    assert amd.stroke_m == 0.0 and amd.vel_mps == 0.0
    assert q == pytest.approx(0.0, abs=1e-9)  # friction balances the motor
    for _ in range(50):
        amd.step(30.0, 0.0)
    t = 50 * DT
    assert amd.vel_mps == pytest.approx((30.0 - 10.0) / M * t, rel=1e-9)


def test_step_allocation_free() -> None:
    amd = ActiveMassDamper(ActiveMassDamperParams(), DT)
    for k in range(200):
        amd.step(300.0 * math.sin(0.02 * k), math.sin(0.01 * k))
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(10_000):
        amd.step(1200.0 * math.sin(0.02 * k), 3.0 * math.sin(0.01 * k))
        _ = amd.flags + amd.stroke_m + amd.motor_force_n
    growth = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert growth < 500
