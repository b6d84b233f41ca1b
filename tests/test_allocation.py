"""Allocate in configure, compute in step: the per-step paths keep no new memory."""

import math
import tracemalloc

import numpy as np

from rths_core.config import Config
from rths_master.core import StepCore
from rths_slave.servo import ServoLoop

N = 10_000


def growth(step, n=N, warmup=500):
    for i in range(warmup):
        step(i)
    tracemalloc.start()
    snap0 = tracemalloc.take_snapshot()
    for i in range(warmup, warmup + n):
        step(i)
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    return sum(s.size_diff for s in snap1.compare_to(snap0, "filename"))


def test_master_model_and_slave_loops_do_not_grow():
    cfg = Config()
    t = np.arange(N + 600) * cfg.run.dt_s
    ag = 0.5 * np.sin(2 * math.pi * 2 * t)
    core = StepCore(cfg, ag, -ag / (2 * math.pi * 2) ** 2)
    act = ServoLoop(cfg.sites["actuator"], cfg.run.dt_s)
    tab = ServoLoop(cfg.sites["table"], cfg.run.dt_s)
    outs = [act.out, tab.out]

    def step(_i):
        core.predict()
        a, tt = core.targets
        act.step(a[0], a[1], a[2], a[3])
        tab.step(tt[0], tt[1], tt[2], tt[3])
        core.correct(outs)
        core.check()

    assert growth(step) < 2048
    assert abs(core.x[0]) > 1e-4  # it really ran
