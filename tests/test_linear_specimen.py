"""A linear specimen with stiffness, damping and mass, f = k delta + c delta' + m delta'':
through the story setup (delta = s_d x, R = s_f f) the model sees K + s_f s_d k, C + s_f s_d c
and M + s_f s_d m. Free vibration with ideal sites (the specimen deformed to its target)
against the closed form of that SDOF."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rths.ideal_sites import ideal_loop
from rths_core.config import ConfigError, load_config
from rths_master.core import StepCore

DT = 0.002
K_SPEC, C_SPEC, M_SPEC = 12.5e6, 40_000.0, 40_000.0
S = 4.0 * 0.5  # s_f * s_d


def free_vibration(c_spec: float, m_spec: float, seconds: float = 6.0) -> np.ndarray:
    cfg = load_config(None, ['sites.actuator.specimen.model="linear"',
                             f"sites.actuator.specimen.damping_n_s_per_m={c_spec}",
                             f"sites.actuator.specimen.mass_kg={m_spec}",
                             "model.damping_n_s_per_m=0", 'force_correction.kind="none"',
                             "amd_control.enabled=false"])
    n = int(seconds / DT)
    core = StepCore(cfg, np.zeros(n + 1), np.zeros(n + 1), force_correction=False)
    loops = [ideal_loop(cfg.sites[name], DT) for name in cfg.site_names()]
    x0 = 0.01
    core.integ.reset(np.array([x0]), np.array([0.0]), np.array([-25e6 * x0 / 160_000]))
    act = loops[0]
    act.specimen._d = 0.5 * x0  # the specimen starts deformed, at rest
    act.specimen._v = 0.0
    xs = []
    for _ in range(n):
        core.predict()
        for lp, t in zip(loops, core.targets, strict=True):
            lp.step(*t)
        core.correct([lp.out for lp in loops])
        xs.append(float(core.x[0]))
    return np.array(xs)


def _period_and_damping(xs: np.ndarray) -> tuple[float, float]:
    peaks = [i for i in range(1, len(xs) - 1) if xs[i - 1] < xs[i] > xs[i + 1] and xs[i] > 0]
    period = float(np.mean(np.diff(peaks))) * DT
    delta = math.log(xs[peaks[0]] / xs[peaks[4]]) / 4
    return period, delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)


def test_specimen_mass_lengthens_the_period():
    period, _ = _period_and_damping(free_vibration(0.0, M_SPEC))
    m_eff = 160_000 + S * M_SPEC
    assert period == pytest.approx(2 * math.pi * math.sqrt(m_eff / 25e6), rel=0.01)
    period0, _ = _period_and_damping(free_vibration(0.0, 0.0))
    assert period0 == pytest.approx(0.5027, rel=0.01)


def test_specimen_damping_damps_the_story():
    _, zeta = _period_and_damping(free_vibration(C_SPEC, 0.0))
    assert zeta == pytest.approx(S * C_SPEC / (2 * math.sqrt(25e6 * 160_000)), rel=0.1)
    _, zeta0 = _period_and_damping(free_vibration(0.0, 0.0))
    assert zeta0 < 0.002  # no damping anywhere: the integrator alone adds next to none


def test_damping_and_mass_are_for_the_linear_specimen_only():
    with pytest.raises(ConfigError, match="model = 'linear'"):
        load_config(None, ["sites.actuator.specimen.mass_kg=10"])
