"""Coupling signs and scales of the step core's site setups (Fig. 4 of the paper) and the AMD
law, with ideal sites (the specimen deformed exactly to its target)."""

import math

import numpy as np
import pytest

from rths_core.config import Config, load_config
from rths_master.core import StepCore

K_SPEC = 12.5e6  # specimen stiffness [N/m]


def cfg(**sets):
    items = [f"{k}={v}" for k, v in sets.items()]
    return load_config(None, ["force_correction.kind='none'"] + items)


ACT, TAB = 0, 1  # the default sites: actuator, table (config order)


def drive(core: StepCore, q_of=lambda c: 0.0, k_spec=K_SPEC):
    """Ideal slaves: the specimen is deformed exactly to the target, linear spring."""
    xs = []
    for _ in range(core.n_steps):
        core.predict()
        f_m = k_spec * core.targets[ACT][0]
        core.correct_forces([f_m, q_of(core)])
        xs.append(float(core.x[0]))
    return np.array(xs)


def at_rest_with(core: StepCore, x0: float, v0: float, a0: float) -> None:
    core.integ.reset(np.array([x0]), np.array([v0]), np.array([a0]))


def test_defaults_are_the_papers_table_3():
    c = Config()
    assert (c.model.mass_kg, c.model.stiffness_n_per_m, c.model.damping_n_s_per_m) \
        == (160_000, 25_000_000, 200_000)
    assert 2 * math.pi * math.sqrt(c.model.mass_kg / c.model.stiffness_n_per_m) \
        == pytest.approx(0.5, rel=0.01)
    assert list(c.sites) == ["actuator", "table"]
    assert (c.sites["actuator"].disp_scale, c.sites["actuator"].force_scale) == (0.5, 4.0)
    assert c.sites["actuator"].story == 1 and c.sites["table"].floor == 1
    assert c.amd_control.gain_n_s_per_m == 120_000


def test_targets_follow_signs_and_scales():
    n = 10
    ag = np.zeros(n + 1)
    zg = np.linspace(0.0, 0.01, n + 1)
    m = StepCore(cfg(), ag, zg)
    at_rest_with(m, 0.004, 0.1, 0.0)
    seq = m.predict()
    x, v = float(m.integ.x[0]), float(m.integ.v[0])
    assert seq == 1
    assert m.targets[ACT][0] == pytest.approx(0.5 * x)  # delta = x / 2
    assert m.targets[TAB][0] == pytest.approx(x + zg[1])  # y = x + z
    u = m.setups[TAB].u
    assert u == pytest.approx(-120_000 * v)  # u = -G x'
    assert m.targets[TAB][3] == pytest.approx(u / 20.0)  # q_d = u / s_amd
    m.correct_forces([1000.0, 10.0])
    assert m.restoring[0] == pytest.approx(4000.0)  # R = 4 f_m
    assert m.control[0] == pytest.approx(200.0)  # F = s_amd q_m


def test_story_stiffness_is_twice_the_specimen():
    """With delta = x/2 and R = 4 f_m, a specimen of k gives a story of 2k = K: T = 0.5 s."""
    dt = 0.002
    n = 3000
    ag = np.zeros(n + 1)
    m = StepCore(cfg(**{"model.damping_n_s_per_m": 0.0}), ag, np.zeros(n + 1))
    at_rest_with(m, 0.01, 0.0, -25e6 * 0.01 / 160_000)
    xs = drive(m)
    s = np.sign(xs)
    up = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    period = np.mean(np.diff(up)) * dt
    assert period == pytest.approx(0.5, rel=0.01)


def test_ground_sine_response_matches_closed_form():
    dt = 0.002
    n = int(25 / dt)
    f = 1.0
    w = 2 * math.pi * f
    a0 = 0.5
    t = np.arange(n + 1) * dt
    ag = a0 * np.sin(w * t)
    m = StepCore(cfg(), ag, -a0 / w**2 * np.sin(w * t))
    xs = drive(m)
    M, C, K = 160_000, 200_000, 25e6
    amp = M * a0 / math.sqrt((K - M * w * w) ** 2 + (C * w) ** 2)
    assert np.max(np.abs(xs[-int(3 / dt):])) == pytest.approx(amp, rel=0.01)


def test_amd_velocity_feedback_adds_about_3_percent_damping():
    """G / (2 sqrt(K M)) = 0.03 on top of the structure's 5 %, with an ideal AMD."""
    dt = 0.002
    n = int(6 / dt)
    zeros = np.zeros(n + 1)

    def decrement(amd_on: bool) -> float:
        c = cfg(**{"amd_control.enabled": str(amd_on).lower()})
        m = StepCore(c, zeros, zeros)
        at_rest_with(m, 0.01, 0.0, -25e6 * 0.01 / 160_000)
        xs = drive(m, q_of=lambda mm: mm.targets[TAB][3])  # ideal AMD: q_m = q_d
        peaks = [xs[i] for i in range(1, len(xs) - 1) if xs[i - 1] < xs[i] > xs[i + 1]]
        delta = math.log(peaks[0] / peaks[4]) / 4
        return delta / math.sqrt(4 * math.pi**2 + delta**2)

    z0, z1 = decrement(False), decrement(True)
    assert z0 == pytest.approx(0.05, abs=0.003)
    assert z1 - z0 == pytest.approx(120_000 / (2 * math.sqrt(25e6 * 160_000)), abs=0.004)
