"""The integrity monitors (rths_core.monitors) against closed forms, and the acceptance
criteria's model (rths_core.acceptance)."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from protocol.messages import FLAG_SATURATED, FLAG_STROKE, FLAG_VEL_LIMIT
from rths_core.acceptance import AcceptanceConfig, Criterion, judge, verdict
from rths_core.metrics import tracking_errors
from rths_core.monitors import RunTiming, SiteMonitor

H = 0.001  # step [s]
F_HZ = 2.0  # 500 steps per period
A = 0.01  # amplitude [m]
TAU = 0.012  # pure delay [s]
K_S = 2.0e6  # a spring specimen f = k m [N/m]


def _delayed_sine(n_steps: int, tau: float = TAU):
    """c_k = a sin(w k h), m_k = c(k h - tau), k = 0..n_steps."""
    w = 2 * math.pi * F_HZ
    t = np.arange(n_steps + 1) * H
    return A * np.sin(w * t), A * np.sin(w * (t - tau))


def _feed(mon: SiteMonitor, c, m, k_s: float = K_S) -> None:
    for k in range(len(c)):
        f = k_s * m[k]
        mon.update(c[k], m[k], f, f, c[k], m[k], 0, k, None)


def test_tracking_indicator_and_energy_error_of_a_pure_delay():
    """c = a sin(w t), m = c(t - tau) (phase phi = w tau), steps k = 0..N, from rest.

    Tracking indicator: TI_k - TI_{k-1} = 0.5 (c_{k-1} m_k - c_k m_{k-1}); with the product
    formula sin A sin B = [cos(A-B) - cos(A+B)] / 2 the two terms' cos(A+B) are equal and

        c_{k-1} m_k - c_k m_{k-1} = a^2 [cos(phi - w h) - cos(phi + w h)] / 2
                                  = a^2 sin(phi) sin(w h)

    for every k >= 1 (the first update from rest adds 0, c_0 = 0), so exactly

        TI_N = N a^2 sin(phi) sin(w h) / 2      (-> pi a^2 sin(phi) per cycle as h -> 0).

    Energy error with f = k m, no force correction (f~ = f):
    E = sum f_bar (dm - dc). sum f_bar dm telescopes to k (m_N^2 - m_0^2) / 2 (plus the first
    step's k m_0^2 / 2 from rest); sum f_bar dc = k/2 [m_N c_N - m_0 c_0 - N a^2 sin(phi)
    sin(w h)] by the same identity, so with c_0 = 0

        E_N = k TI_N + k m_N (m_N - c_N) / 2      (> 0: the lag adds energy).
    """
    n = 2000  # four periods
    c, m = _delayed_sine(n)
    mon = SiteMonitor("s", H, 500)
    _feed(mon, c, m)
    w = 2 * math.pi * F_HZ
    ti = n * A * A * math.sin(w * TAU) * math.sin(w * H) / 2
    assert mon.ti == pytest.approx(ti, rel=1e-9)
    assert mon.ti > 0  # a lag
    assert ti / 4 == pytest.approx(math.pi * A * A * math.sin(w * TAU), rel=1e-4)  # per cycle
    e = K_S * ti + K_S * m[-1] * (m[-1] - c[-1]) / 2
    assert mon.e_err == pytest.approx(e, rel=1e-9)
    assert mon.e_err > 0
    # a lead (measured ahead) removes energy: the signs turn
    lead = SiteMonitor("s", H, 500)
    c2, m2 = _delayed_sine(n, -TAU)
    _feed(lead, c2, m2)
    assert lead.ti == pytest.approx(-ti, rel=1e-9) and lead.e_err < 0


def test_delay_estimate_of_a_pure_delay():
    """Least squares of m = c - tau c' over a window of whole periods (sums of the 2 w
    terms vanish): per step, with d = w h,

        mean (c_k - m_k)(c_k - c_{k-1}) = a^2/2 [1 - cos d - cos phi + cos(d - phi)]
        mean (c_k - c_{k-1})^2          = a^2 (1 - cos d)

    so tau_est = h [1 - cos d - cos phi + cos(d - phi)] / [2 (1 - cos d)], which tends to
    sin(phi) / w (about tau for small phi)."""
    c, m = _delayed_sine(2000)
    mon = SiteMonitor("s", H, 500)  # one period
    _feed(mon, c, m)
    w = 2 * math.pi * F_HZ
    d, phi = w * H, w * TAU
    tau = H * (1 - math.cos(d) - math.cos(phi) + math.cos(d - phi)) / (2 * (1 - math.cos(d)))
    assert mon.delay_s == pytest.approx(tau, rel=1e-6)
    assert tau == pytest.approx(math.sin(phi) / w, rel=0.01)
    assert mon.delay_s == pytest.approx(TAU, rel=0.03)
    # the whole run's fit: the same (the first step from rest aside)
    assert mon.delay_run_s == pytest.approx(tau, rel=1e-3)
    # the indicator's lag: 0.5 sin(phi) cot(d / 2) h
    assert mon.ti_lag_s == pytest.approx(0.5 * math.sin(phi) / math.tan(d / 2) * H, rel=1e-3)
    # at rest: 0, never NaN
    rest = SiteMonitor("s", H, 500)
    _feed(rest, np.zeros(10), np.zeros(10))
    assert rest.delay_s == 0.0 and rest.j2 == 0.0 and rest.ti_lag_s == 0.0


def test_j1_j3_so_far_are_the_metrics_definitions():
    c, m = _delayed_sine(1234)
    mon = SiteMonitor("s", H, 100)
    _feed(mon, c, m)
    j = tracking_errors(c, m)
    assert mon.j1 == pytest.approx(j["J1"], rel=1e-12)
    assert mon.j2 == pytest.approx(j["J2"], rel=1e-12)
    assert mon.j3 == pytest.approx(j["J3"], rel=1e-12)


def test_tracking_indicator_rate_over_the_window():
    c, m = _delayed_sine(1500)
    mon = SiteMonitor("s", H, 500)
    _feed(mon, c, m)
    w = 2 * math.pi * F_HZ
    per_step = A * A * math.sin(w * TAU) * math.sin(w * H) / 2
    assert mon.ti_rate == pytest.approx(per_step / H, rel=1e-9)  # [m^2 / s]


def test_saturation_events_on_rising_edges_with_their_values():
    mon = SiteMonitor("table", H, 10)
    vals = {FLAG_SATURATED: 0.15, FLAG_VEL_LIMIT: 1.5, FLAG_STROKE: 0.2}
    flags = [0, FLAG_VEL_LIMIT, FLAG_VEL_LIMIT, 0, FLAG_VEL_LIMIT | FLAG_SATURATED,
             FLAG_STROKE, 0]
    for k, fl in enumerate(flags):
        mon.update(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, fl, k, vals.__getitem__)
    assert mon.events == [(1, "AMD velocity limit", 1.5), (4, "command saturated", 0.15),
                          (4, "AMD velocity limit", 1.5), (5, "stroke", 0.2)]
    assert mon.n_events == 4
    mon.reset()
    assert mon.events == [] and mon.n_events == 0


def test_energy_error_is_net_of_the_force_correction():
    """The model booked f~ on the commanded displacement: a correction that restores the
    force the commanded displacement would have seen (f~ = k c) leaves only the elastic
    energies' difference: both sums telescope (from rest), E_N = k (m_N^2 - c_N^2) / 2, no
    growth with the cycles."""
    c, m = _delayed_sine(2000)
    mon = SiteMonitor("s", H, 500)
    for k in range(len(c)):
        mon.update(c[k], m[k], K_S * m[k], K_S * c[k], c[k], m[k], 0, k, None)
    assert mon.e_err == pytest.approx(K_S * (m[-1] ** 2 - c[-1] ** 2) / 2, rel=1e-9)
    assert mon.ti > 0  # the tracking itself still lags


def test_run_timing_longest_stall_and_deviation():
    t = RunTiming(0.002)
    for k, p in enumerate([2_000_000, 2_100_000, 61_000_000, 1_900_000], start=1):
        t.period(p, k)
    assert t.stall_max_ns == 61_000_000 and t.stall_step == 3
    assert t.dev_max_ns == 59_000_000


def test_criteria_and_verdict():
    acc = AcceptanceConfig()
    assert judge(acc, "j2", 0.10)["status"] == "pass"
    assert judge(acc, "j2", acc.j2.warn)["status"] == "warn"
    assert judge(acc, "j2", acc.j2.fail)["status"] == "fail"
    res = [judge(acc, "j2", 0.05, "actuator"), judge(acc, "energy_error", 0.4, "actuator"),
           judge(acc, "stall", 0.2)]
    v = verdict(res)
    assert v["verdict"] == "invalid" and v["deciding"] == ["stall"]
    assert "stall 200.0 ms >= fail 100.0 ms" in v["reason"]
    v = verdict(res[:2])
    assert v["verdict"] == "questionable" and v["deciding"] == ["energy_error (actuator)"]
    assert verdict(res[:1])["verdict"] == "valid"
    off = AcceptanceConfig(stall=Criterion(warn=0.01, fail=0.05, enabled=False))
    assert judge(off, "stall", 1.0)["status"] == "pass"


def test_acceptance_config_refuses_bad_criteria():
    with pytest.raises(ValidationError, match="fail .* below warn"):
        Criterion(warn=0.5, fail=0.1)
    with pytest.raises(ValidationError, match="abort_on: unknown criteria energy"):
        AcceptanceConfig(abort_on=("energy",))
    with pytest.raises(ValueError):
        SiteMonitor("s", 0.0, 10)
