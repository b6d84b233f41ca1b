"""The per-step Python path warm and cold: what a step costs back to back (afap's case) and
after a step's sleep (realtime's: every node process sleeps between steps).

In process, no network: each slave's whole lockstep path for one target
(``SlaveRuntime.take``, from the received bytes: decode, admission, the servo loop and plant
emulator, the feedback's encode and put on a ``MemoryTransport``), its servo loop alone
(``SlaveLoop.step``), the master's step core (``StepCore.predict`` + ``correct`` with fixed
feedback), and an empty call. Each is timed per call, back to back (warm) and with a sleep of
the config's ``dt`` before each call (cold). The median per call [us] of each, and cold / warm.

On this project's shared VM a call after 2 ms of anything else (a sleep, or a spin of other
Python code) takes several times its back-to-back time: what it left in the caches and the
branch predictors is gone (or the vCPU runs on another core). A bare ping-pong does almost
nothing per message; a node's step does some tens of microseconds of Python, each paid cold in
realtime. Run alone:

    .venv/bin/python -m bench.cold_path
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable

import numpy as np

PAPER = "examples/paper/elcentro20_amd.toml"
RUN, NONCE = "cold", 7


Part = tuple[Callable[[int], object], Callable[[object], object]]  # (prepare(k), call(arg))


def _median_us(part: Part, n: int, gap_s: float) -> float:
    """The median time of ``call(prepare(k))`` [us], ``prepare`` untimed, over ``n`` calls,
    each after a sleep of ``gap_s`` (0: back to back)."""
    prepare, call = part
    ts = np.empty(n, dtype=np.int64)
    clock, sleep = time.perf_counter_ns, time.sleep
    for k in range(n):
        arg = prepare(k)
        if gap_s:
            sleep(gap_s)
        t0 = clock()
        call(arg)
        ts[k] = clock() - t0
    return float(np.median(ts)) * 1e-3


def _same(k: int) -> int:
    return k


def _slave_parts(cfg, site: str) -> tuple[Part, Part]:
    """(one target through the armed slave's whole path, from the received bytes to the
    feedback put (the target's encode untimed); its servo loop's step alone)."""
    from protocol import keys
    from protocol.codec import encode_control, encode_target
    from protocol.pace import arm_reason
    from protocol.transport import MemoryBus, MemoryTransport, Received
    from rths_slave.lockstep import LockstepServe
    from rths_slave.runtime import SlaveRuntime
    from rths_slave.site_loops import make_loop

    bus = MemoryBus()
    fb = MemoryTransport(bus).subscribe(keys.feedback(RUN, site), capacity=4)
    rt = SlaveRuntime(site, RUN, make_loop(cfg, site), MemoryTransport(bus), "cold",
                      safety=cfg.safety, pace="afap", log=lambda _m: None)
    on_target = LockstepServe(rt).on_target
    key = keys.target(RUN, site)
    arm = encode_control(0, time.time_ns(), "arm", arm_reason("afap"), NONCE)
    rt.take(Received(key, arm, time.time_ns()), time.time_ns(), on_target)
    if rt.state != "armed":
        raise RuntimeError(f"the {site} slave did not arm: {rt.state}")
    drain = fb.try_recv

    def target(k: int) -> bytes:  # the next seq's target, as the master sends it
        if rt.state != "running" and k:
            raise RuntimeError(f"the {site} slave left running: {rt.state}")
        drain()
        return encode_target(rt.expected, time.time_ns(), 1e-5 * (k % 100), 0.0, 0.0, 0.0,
                             NONCE)

    def whole(p: bytes) -> None:
        rt.take(Received(key, p, time.time_ns()), time.time_ns(), on_target)

    loop = make_loop(cfg, site)

    def servo(k: int) -> None:
        loop.step(1e-5 * (k % 100), 0.0, 0.0, 0.0)

    return (target, whole), (_same, servo)


def _core_part(cfg) -> Part:
    from bench.sine_core import sine_core

    n = 1 << 16
    core, fbs = sine_core(cfg, n + 1)

    def step(k: int) -> None:
        if core.k >= n - 1:
            core.reset()
        core.predict()
        for fb, tg in zip(fbs, core.targets, strict=True):
            fb[0] = 0.9 * tg[0]
        core.correct(fbs)

    return _same, step


def cold_path(n_warm: int = 20_000, n_cold: int = 2_000, config: str = PAPER) -> dict:
    """Median per call [us], warm and cold (a sleep of the config's dt before each), of each
    part; ``ratio``: cold / warm."""
    from rths_core.config import load_config

    cfg = load_config(config)
    dt_s = cfg.run.dt_s
    parts: dict[str, Part] = {"empty call": (_same, lambda _k: None)}
    for site in cfg.site_names():
        whole, servo = _slave_parts(cfg, site)
        parts[f"{site}: target to feedback"] = whole
        parts[f"{site}: servo loop"] = servo
    parts["master: step core"] = _core_part(cfg)
    out: dict = {"dt_s": dt_s, "n_warm": n_warm, "n_cold": n_cold, "parts": {}}
    was = gc.isenabled()
    gc.disable()  # as the nodes' hot loops
    try:
        for name, part in parts.items():
            _median_us(part, 200, 0.0)  # first calls: allocation, lazy imports
            warm = _median_us(part, n_warm, 0.0)
            cold = _median_us(part, n_cold, dt_s)
            out["parts"][name] = {"warm_us": warm, "cold_us": cold,
                                  "ratio": cold / warm if warm > 0 else math.inf}
    finally:
        if was:
            gc.enable()
    return out


def lines(r: dict) -> list[str]:
    head = (f"per-step Python, median per call: back to back / after a {r['dt_s'] * 1e3:g} ms "
            "sleep (as realtime), in process")
    return [head] + [f"  {name:32s} {p['warm_us']:6.1f} / {p['cold_us']:6.1f} us  "
                     f"({p['ratio']:.1f}x)" for name, p in r["parts"].items()]


if __name__ == "__main__":
    print("\n".join(lines(cold_path())))
