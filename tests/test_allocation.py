"""Allocate in configure, compute in step: the per-step paths keep no new memory."""

import math
import queue
import threading
import tracemalloc
from itertools import repeat

import numpy as np

from rths_core.config import Config
from rths_master.core import StepCore
from rths_slave.servo import ServoLoop

N = 10_000
# what the steps allocate, not another thread's: a pytest-xdist worker's I/O thread (execnet)
# once kept 1.5 kB of a measurement on a loaded machine. Excluded by the innermost frame of an
# allocation (numpy's own Python frames, where our steps call them, stay counted)
NOT_OURS = [tracemalloc.Filter(False, p) for p in
            ("*/execnet/*", "*/xdist/*", threading.__file__, queue.__file__,
             tracemalloc.__file__)]


def growth(step, n=N, warmup=500):
    """Bytes kept by ``n`` calls of ``step(i)`` after ``warmup`` calls (``NOT_OURS`` left
    out)."""
    for i in range(warmup):
        step(i)
    tracemalloc.start()
    snap0 = tracemalloc.take_snapshot().filter_traces(NOT_OURS)
    for i in range(warmup, warmup + n):
        step(i)
    snap1 = tracemalloc.take_snapshot().filter_traces(NOT_OURS)
    tracemalloc.stop()
    return sum(s.size_diff for s in snap1.compare_to(snap0, "filename"))


def test_growth_counts_what_a_step_keeps_and_not_another_threads():
    kept: list = []
    assert growth(lambda i: kept.append(np.zeros(4))) > N * 32  # the canary: it keeps arrays
    # another thread keeps 50,000 buffers while the steps run (no frame of ours: threading's)
    other: list = []
    th = threading.Thread(target=other.extend, args=(map(bytearray, repeat(64, 50_000)),))

    def step(i: int) -> None:
        if i == 500:
            th.start()
        elif i == 500 + N - 1:
            th.join()
        math.sqrt(i)

    assert growth(step) < 1024
    assert len(other) == 50_000  # it did keep them, meanwhile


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
