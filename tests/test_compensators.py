"""PID, TSC, ATS and the slaves' inner loops (sub-steps, any TF, sensors)."""

import math
import tracemalloc

import numpy as np
import pytest

from protocol.slave_out import CMD, CTRL_FF
from rths.delay_test import drive, sine_delay
from rths_core.config import Config, load_config
from rths_core.numerics.control import Ats, Pid, Tracker, Tsc
from rths_slave.servo import ServoLoop

DT = 0.002
ATS = ['actuator.controller.compensator="ats"']


def test_tsc_orders_are_exact_on_polynomials():
    tau = 0.01
    t1, t2 = Tsc(1, tau, DT), Tsc(2, tau, DT)
    for k in range(10):
        t = k * DT
        a, b = t1.step(3.0 * t), t2.step(5.0 * t * t)
    assert a == pytest.approx(3.0 * (t + tau))
    # backward differences: r' is exact at t - dt/2, so the parabola is off by r'' dt tau / 2
    assert b == pytest.approx(5.0 * (t + tau) ** 2 - 5.0 * DT * tau)


def test_pid_anti_windup_and_derivative_filter():
    pid = Pid(2.0, 0.05, 0.0, 0.0, DT, limit=0.01)
    for _ in range(1000):
        u = pid.step(1.0)
    assert u == 0.01
    assert abs(pid.i) < 2.0 * 0.05  # frozen while clamped, not 1000 * dt / Ti
    u = pid.step(-0.001)
    assert u < 0.01  # leaves saturation immediately
    pd = Pid(1.0, 1e9, 0.01, 0.005, DT, limit=10.0)
    pd.step(0.0)
    pd.step(1.0)  # a unit step in e: the filtered D is a decaying pulse, not 1/dt
    d1 = pd.d
    assert 0.0 < d1 < 0.01 / DT
    for _ in range(50):
        pd.step(1.0)
    assert abs(pd.d) < 1e-3 * d1


def test_ats_identifies_a_pure_delay_and_obeys_bounds_and_rates():
    # plant: y_k = u_{k-n} (a pure delay of n steps); ATS learns a1 ~ delay
    n = 10
    at = Ats(DT, 0.5, (0.5, 2.0), (0.0, 0.1), (0.0, 0.01), (1.0, 0.1, 0.01), 1e-5)
    buf = [0.0] * n
    y = 0.0
    a1_prev = at.a1
    max_da1 = 0.0
    for k in range(6000):
        r = 0.002 * math.sin(2 * math.pi * 1.0 * k * DT)
        u = at.step(r, y)
        max_da1 = max(max_da1, abs(at.a1 - a1_prev))
        a1_prev = at.a1
        buf.append(u)
        y = buf.pop(0)
    assert at.a1 == pytest.approx(n * DT, rel=0.05)  # y after u_k is u_{k-n}
    assert at.a0 == pytest.approx(1.0, abs=0.05)
    assert max_da1 <= 0.1 * DT + 1e-15
    tight = Ats(DT, 0.5, (0.9, 1.1), (0.0, 0.005), (0.0, 0.0), (1.0, 0.1, 0.0), 1e-5)
    buf = [0.0] * n
    y = 0.0
    for k in range(3000):
        u = tight.step(0.002 * math.sin(2 * math.pi * k * DT), y)
        buf.append(u)
        y = buf.pop(0)
    assert tight.a1 == 0.005 and tight.a2 == 0.0


def test_ats_holds_without_excitation():
    at = Ats(DT, 0.5, (0.5, 2.0), (0.0, 0.1), (0.0, 0.01), (1.0, 0.1, 0.01), 1e-4,
             a1_init_s=0.02)
    for _ in range(2000):
        at.step(1e-6, 0.0)
    assert (at.a0, at.a1, at.a2) == (1.0, 0.02, 0.0)


def test_ats_in_the_actuator_loop_removes_the_delay():
    cfg = load_config(None, ATS + ["actuator.controller.enabled=false"])
    d = sine_delay(cfg, "actuator", 2.0)
    assert abs(d["delay_xcorr_s"]) < 0.004
    assert d["amp_ratio"] == pytest.approx(1.0, abs=0.05)
    loop = ServoLoop(cfg.sites["actuator"], DT)
    for k in range(3000):
        loop.step(0.002 * math.sin(2 * math.pi * 2.0 * k * DT), 0, 0, 0)
    assert loop.ctrl.ats.a1 == pytest.approx(0.043, abs=0.01)  # ~ the plant's delay
    assert loop.out[CTRL_FF] == loop.out[CMD]  # ff = the ATS command (PID off)


def test_tracker_publishes_terms():
    tr = Tracker(Config().sites["actuator"].controller, DT)
    u = tr.step(0.001, 0.0)
    assert u == pytest.approx(tr.p + tr.i + tr.d)
    assert tr.ff == 0.001  # first TSC sample has no slope yet
    u = tr.step(0.002, 0.0005)
    assert tr.ff == pytest.approx(0.002 + 0.001 / DT * 0.007)


def test_substeps_and_custom_tf_keep_the_loop_consistent():
    base = sine_delay(Config(), "actuator", 2.0)["delay_xcorr_s"]
    tf = load_config(None, ["actuator.plant.tf_num=[1.0]", "actuator.plant.tf_den=[0.03, 1.0]"])
    assert sine_delay(tf, "actuator", 2.0)["delay_xcorr_s"] == pytest.approx(base, abs=2e-4)
    sub = load_config(None, ["actuator.plant.substeps=8"])  # 4 kHz inner loop
    d = sine_delay(sub, "actuator", 2.0)["delay_xcorr_s"]
    assert abs(d - base) < DT  # interpolation between targets costs at most ~dt/2
    so = load_config(None, ["actuator.plant.tf_num=[1.0]",
                            "actuator.plant.tf_den=[2e-5, 0.031, 1.0]",
                            "actuator.plant.dead_time_s=0.012", "actuator.plant.substeps=4"])
    assert 0.005 < sine_delay(so, "actuator", 2.0)["delay_xcorr_s"] < 0.018
    tab = load_config(None, ["table.plant.substeps=4", "table.plant.quantization_m=1e-5",
                             "table.plant.disp_noise_std_m=1e-5"])
    r = 0.01 * np.sin(2 * math.pi * 2.0 * np.arange(2000) * DT)
    y = drive(tab, "table", r)
    assert np.allclose(np.round(y / 1e-5) * 1e-5, y)  # quantized
    assert np.sqrt(np.mean((y[500:] - r[500:]) ** 2)) < 0.005


@pytest.mark.parametrize("sets", [[], ATS + ["actuator.plant.substeps=4"]])
def test_loops_do_not_grow_memory(sets):
    cfg = load_config(None, sets + ["table.plant.substeps=2"])
    act = ServoLoop(cfg.sites["actuator"], DT)
    tab = ServoLoop(cfg.sites["table"], DT)

    def run(k0, n):
        for k in range(k0, k0 + n):
            r = 0.002 * math.sin(0.0251 * k)
            act.step(r, 0.0, 0.0, 0.0)
            tab.step(r, 0.0, 0.0, 10.0)

    run(0, 1000)
    tracemalloc.start()
    s0 = tracemalloc.take_snapshot()
    run(1000, 5000)
    s1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    growth = sum(st.size_diff for st in s1.compare_to(s0, "filename"))
    assert growth < 4096


def test_plant_tf_config_is_validated():
    from rths_core.config import ConfigError
    with pytest.raises(ConfigError, match="both tf_num and tf_den"):
        load_config(None, ["actuator.plant.tf_num=[1.0]"])
    with pytest.raises(ConfigError, match="deg tf_num"):
        load_config(None, ["table.plant.tf_num=[1.0, 2.0]", "table.plant.tf_den=[1.0]"])
