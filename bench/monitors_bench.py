"""The integrity monitors' per-step cost per site (issue 21; target <= 5 us per site).

Two figures, best of 5 repeats: ``update_us``, one ``SiteMonitor.update`` (the per-site
numerics); ``step_us_per_site``, the step core's predict + correct + check with the monitors
on minus with them off (``acceptance.enabled = false``), divided by the sites (the hub's
input energy and the saturation scan included). Run alone:

    .venv/bin/python -m bench.monitors_bench

(the machine's load shows in the figures: say so when quoting them).
"""

from __future__ import annotations

import math
import time

import numpy as np


def _update_us(n: int) -> float:
    from rths_core.monitors import SiteMonitor

    mon = SiteMonitor("s", 0.002, 500, 8.0)
    t = np.arange(n) * 0.002
    c = (0.01 * np.sin(2 * math.pi * 2 * t)).tolist()
    m = (0.01 * np.sin(2 * math.pi * 2 * (t - 0.012))).tolist()
    up = mon.update
    best = float("inf")
    for _ in range(5):
        mon.reset()
        t0 = time.perf_counter()
        for k in range(n):
            up(c[k], m[k], 1e6 * m[k], 1e6 * m[k], c[k], m[k], 0, k, None)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def _step_us(enabled: bool, n: int) -> tuple[float, int]:
    from bench.sine_core import sine_core
    from rths_core.config import load_config

    cfg = load_config(None, [f"acceptance.enabled={str(enabled).lower()}"])
    # fixed feedbacks with a lagging displacement: the monitors' arithmetic, not a plant's
    core, fbs = sine_core(cfg, n + 1)
    best = float("inf")
    for _ in range(5):
        core.reset()
        t0 = time.perf_counter()
        for _k in range(n):
            core.predict()
            for fb, tg in zip(fbs, core.targets, strict=True):
                fb[0] = 0.9 * tg[0]
                fb[2] = 0.9 * tg[2]
            core.correct(fbs)
            core.check()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6, core.n_sites


def monitors_bench(n: int = 20_000) -> dict:
    """The monitors' cost [us]: per update, and per site of a step core's step."""
    on, ns = _step_us(True, n)
    off, _ = _step_us(False, n)
    return {"update_us": _update_us(n), "step_on_us": on, "step_off_us": off,
            "step_us_per_site": (on - off) / ns, "sites": ns, "steps": n}


def line(r: dict) -> str:
    return (f"monitors: {r['step_us_per_site']:.2f} us per site per step (step core "
            f"{r['step_on_us']:.1f} us with, {r['step_off_us']:.1f} us without, {r['sites']} "
            f"sites); SiteMonitor.update {r['update_us']:.2f} us")


if __name__ == "__main__":
    print(line(monitors_bench()))
