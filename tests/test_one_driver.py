"""One driver steps the step core: in the product code only ``rths_master/driver.py`` calls
``StepCore.predict`` / ``StepCore.correct`` / ``StepCore.correct_forces`` (the canary: the
scan finds the driver's own calls, so a scan that matched nothing cannot pass); replay too is
a driver's run, over the recording's sites (``recordings.replay.RecordedSites``), no
exception. And the driver itself: a stop requested from another thread ends
the run after the step in progress with that reason, the first reason wins."""

from __future__ import annotations

import ast
import threading
from pathlib import Path

import pytest

from rths_core.config import load_config
from rths_master.core import N_FB, StepCore
from rths_master.driver import Driver, FreeRun
from rths_master.ground import prepare_ground
from rths_master.site import LocalSites

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ("protocol", "plant_emulators", "rths_core", "rths_slave", "rths_slave_actuator",
           "rths_slave_table", "rths_master", "recordings", "rths")
DRIVER = "rths_master/driver.py"
STEP_CALLS = ("predict", "correct", "correct_forces")


def _core_names(tree: ast.AST) -> set[str]:
    """Names bound to a ``StepCore`` in a module: ``core``, ``self.core``, anything assigned
    from ``StepCore(...)`` or annotated ``StepCore``."""
    names = {"core", "self.core"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) \
                and ast.unparse(node.value.func).endswith("StepCore"):
            names.update(ast.unparse(t) for t in node.targets)
        if isinstance(node, ast.arg) and node.annotation is not None \
                and ast.unparse(node.annotation).endswith("StepCore"):
            names.add(node.arg)
        if isinstance(node, ast.AnnAssign) and ast.unparse(node.annotation).endswith("StepCore"):
            names.add(ast.unparse(node.target))
    return names


def step_calls() -> dict[str, list[str]]:
    """``file:line call`` of every ``<core>.predict(...)`` / ``<core>.correct(...)`` in the
    product code, by file."""
    out: dict[str, list[str]] = {}
    for pkg in PRODUCT:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(), rel)
            cores = _core_names(tree)
            for node in ast.walk(tree):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                        and node.func.attr in STEP_CALLS \
                        and ast.unparse(node.func.value) in cores:
                    out.setdefault(rel, []).append(f"{rel}:{node.lineno} {ast.unparse(node)}")
    return out


def test_only_the_driver_steps_the_core():
    calls = step_calls()
    # the canary: the scan sees the driver's own predict and correct
    found = " ".join(calls.get(DRIVER, []))
    assert ".predict()" in found and ".correct(" in found, calls.get(DRIVER)
    others = [c for f, cs in calls.items() if f != DRIVER for c in cs]
    assert others == [], "the step core is stepped outside the driver:\n" + "\n".join(others)


class _Spring:
    """A site whose measured force is k times its target displacement (a linear specimen)."""

    def __init__(self, k_npm: float, on_step=None) -> None:
        self.k = k_npm
        self.out = [0.0] * (N_FB - 1) + [0]
        self.on_step = on_step
        self.n = 0

    def step(self, disp_m, vel_mps, accel_mps2, force_n) -> None:
        self.out[0] = disp_m
        self.out[3] = self.k * disp_m
        self.n += 1
        if self.on_step is not None:
            self.on_step(self.n)


def _core() -> StepCore:
    cfg = load_config(None, ["run.duration_s=1.0", "ground_motion.pad_s=0.1"])
    ag, zg = prepare_ground(cfg)
    return StepCore(cfg, ag, zg, force_correction=False)


def test_request_stop_ends_the_run_after_the_step_in_progress():
    core = _core()
    driver = Driver(core)
    woken = []
    driver.wake = lambda: woken.append(True)
    stop_at = 37

    def maybe_stop(n: int) -> None:  # from another thread, while step 37 is in progress
        if n == stop_at:
            t = threading.Thread(target=driver.request_stop, args=("operator stop: test",))
            t.start()
            t.join()
            assert not driver.request_stop("a second reason")  # the first one wins

    loops = [_Spring(1e5, maybe_stop if i == 0 else None) for i in range(core.n_sites)]
    reason = driver.run(LocalSites(loops), FreeRun())
    assert reason == "operator stop: test"
    assert driver.steps == core.k == stop_at
    assert woken == [True, True]
    assert all(lp.n == stop_at for lp in loops)


def test_a_stop_before_the_start_runs_no_step():
    core = _core()
    driver = Driver(core)
    assert driver.request_stop("stopped before the start")
    loops = [_Spring(1e5) for _ in range(core.n_sites)]
    assert driver.run(LocalSites(loops), FreeRun()) == "stopped before the start"
    assert driver.steps == core.k == 0 and all(lp.n == 0 for lp in loops)


@pytest.mark.serial  # five ticks timed to 1 ms: real time, with no other test's CPU beside it
def test_the_delay_tolerant_schedule_stamps_each_step_with_its_send_time():
    """``Schedule``: the run's first step is stamped with the time it is sent (not a step
    ahead: a slave takes the least lag of its warm-up as its schedule's offset, so a first
    target stamped dt ahead took a step off every later target's playout), and each later
    step one dt after the one before, on the wall clock and the monotonic one alike."""
    import time

    from rths_master.driver import Schedule

    dt_ns = 2_000_000
    for first in (1, 100):  # a run from step 0, or from a later one: no sleep to catch up
        sch = Schedule(dt_ns * 1e-9, 0.0005)
        sch.begin(time.monotonic_ns())
        time.sleep(0.01)  # the first send comes a while after the start (the handshake's end)
        t_send = time.time_ns()
        stamp = sch.stamp_ns(first)
        assert abs(stamp - t_send) < 1_000_000, (first, (stamp - t_send) * 1e-6)
        t0 = time.monotonic_ns()
        for seq in range(first, first + 5):
            assert sch.stamp_ns(seq) == stamp + (seq - first) * dt_ns
            sch.tick(seq, time.monotonic_ns())
        # five ticks: to the next step's time each, 5 dt after the first send (not 6)
        took_ms = (time.monotonic_ns() - t0) * 1e-6
        assert 4 * dt_ns * 1e-6 < took_ms < 5 * dt_ns * 1e-6 + 1.0, (first, took_ms)
    # begin anchors anew: a second run's first step is stamped now too
    sch.begin(time.monotonic_ns())
    assert abs(sch.stamp_ns(7) - time.time_ns()) < 1_000_000
