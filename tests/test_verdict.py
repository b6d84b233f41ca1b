"""Every test gets a verdict (issue 21): the paper's test in-process (rths.inprocess: the
master's step core and both slaves' real loops, PID + TSC against the emulated plants) judged
by the default [acceptance]; the unstable loop flagged before it goes unstable; the AMD at its
velocity limit; injected stalls and a held slave in realtime."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from harness import WrappedLoop

from protocol.transport import MemoryBus, MemoryTransport
from rths.inprocess import run_inprocess
from rths.verdict import EXIT_INVALID, exit_code, verdict_lines
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_slave.site_loops import make_loop

PAPER = "examples/paper/elcentro20_amd.toml"
GM = 'ground_motion.records_dir="/work/shared/ground_motions"'
pytestmark = pytest.mark.skipif(not Path("/work/shared/ground_motions").is_dir(),
                                reason="ground motions not available")
UNCOMPENSATED = ("sites.actuator.controller.tsc_order=0", 'force_correction.kind="none"')
# the paper's test on a linear specimen (no hysteresis to dissipate what the lag adds), AMD
# off, no delay compensation: negative damping beyond the structure's own, the loop diverges
UNSTABLE = ('sites.actuator.specimen.model="linear"', *UNCOMPENSATED,
            "amd_control.enabled=false", "run.duration_s=12")


def _cfg(*sets: str):
    return load_config(PAPER, [GM, *sets])


def _codes(v: dict) -> dict[str, str]:
    return {(r["criterion"], r["site"]): r["status"] for r in v["criteria"]}


def test_paper_compensated_afap_is_valid():
    s, _ = run_inprocess(_cfg())
    v = s["verdict"]
    assert s["status"] == "completed"
    assert v["verdict"] == "valid", v["reason"]
    assert v["deciding"] == [] and exit_code(s) == 0
    assert all(r["status"] == "pass" for r in v["criteria"])
    act = v["sites"]["actuator"]
    # the residual lag the HPF force correction works against (TSC 7 ms of ~20 ms)
    assert 0.008 < act["delay_s"] < 0.015 and act["tracking_indicator"] > 0
    assert act["saturations"] == 0 and act["saturation_events"] == []
    assert verdict_lines(s)[0] == "verdict: VALID"


def test_without_delay_compensation_the_test_is_invalid():
    s, _ = run_inprocess(_cfg(*UNCOMPENSATED))
    v = s["verdict"]
    assert s["status"] == "completed"  # it ran to the end ...
    assert v["verdict"] == "invalid" and exit_code(s) == EXIT_INVALID  # ... and is not valid
    assert "energy_error (actuator)" in v["deciding"]
    c = _codes(v)
    assert c[("tracking_indicator", "actuator")] in ("warn", "fail")
    assert c[("delay", "actuator")] in ("warn", "fail")
    # the compensated run's energy error is a fraction of this one's
    comp, _ = run_inprocess(_cfg())
    e_comp = comp["verdict"]["sites"]["actuator"]["energy_error_ratio"]
    assert v["sites"]["actuator"]["energy_error_ratio"] > 5 * e_comp


def _drive(cfg, clock_ns=None, realtime: bool = False):
    """The in-process driver (as rths_master.local.run_local) that also keeps, at every
    monitor check, each criterion's code; ``clock_ns(k)``: the driver's clock at the end of
    step k (fed to the monitors' timing, as the Zenoh master does)."""
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    mon = core.monitors
    mon.realtime = realtime
    loops = [make_loop(cfg, n) for n in cfg.site_names()]
    outs = [lp.out for lp in loops]
    hist, reason = [], None
    t_prev = clock_ns(0) if clock_ns else 0
    for _ in range(core.n_steps):
        k = core.predict()
        for lp, t in zip(loops, core.targets, strict=True):
            lp.step(t[0], t[1], t[2], t[3])
        core.correct(outs)
        if clock_ns is not None:
            t = clock_ns(k)
            mon.timing.period(t - t_prev, k)
            t_prev = t
        reason = core.check()
        if k % mon.check_every == 0:
            hist.append((k, {(r["criterion"], r["site"]): r["code"] for r in mon.results()},
                         abs(core.x[0])))
        if reason is not None:
            break
    return core, hist, reason


def test_unstable_loop_is_flagged_by_the_indicator_and_the_energy_error_before():
    core, hist, reason = _drive(_cfg(*UNSTABLE))
    assert reason is not None and "actuator at its limits" in reason  # it did go unstable
    k_end = core.k
    drift = np.abs(core.rec.x[:k_end + 1, 0])
    peak = drift.max()
    # unstable from when the drift passes a third of where it ended (growing without bound)
    k_unstable = int(np.flatnonzero(drift > peak / 3)[0])

    def first(crit: str, code: int) -> int:
        return next(k for k, c, _x in hist if c.get((crit, "actuator"), 0) >= code)

    k_ti, k_e = first("tracking_indicator", 1), first("energy_error", 2)
    assert k_ti < k_unstable and k_e < k_unstable
    # flagged while the response was still small
    assert drift[k_e] < peak / 10

    # with the abort rule on, it stops safely at that crossing, the monitor named
    s, _ = run_inprocess(_cfg(*UNSTABLE, 'acceptance.abort_on=["energy_error"]'))
    assert s["status"] == "aborted" and s["steps"] <= k_e
    assert s["abort_reason"].startswith("acceptance monitor energy_error (actuator)")
    assert "(abort_on)" in s["abort_reason"]
    assert s["peak_drift_m"] < peak / 10
    assert s["verdict"]["verdict"] == "invalid" and exit_code(s) == 2  # aborted
    # the abort rule leaves a correct test alone
    ok, _ = run_inprocess(_cfg('acceptance.abort_on=["energy_error"]'))
    assert ok["status"] == "completed" and ok["verdict"]["verdict"] == "valid"


def test_amd_at_its_velocity_limit_is_a_saturation_event_and_a_fail():
    s, _ = run_inprocess(_cfg("sites.table.amd.max_velocity_mps=1.0"))
    v = s["verdict"]
    tab = v["sites"]["table"]
    assert s["status"] == "completed" and s["limit_trips"] == []  # silent before issue 21
    assert tab["saturations"] >= 1
    ev = tab["saturation_events"][0]
    assert ev["flag"] == "AMD velocity limit" and abs(ev["value"]) == pytest.approx(1.0, 0.01)
    assert _codes(v)[("saturation", "table")] == "fail"
    assert "saturation (table)" in v["deciding"] and exit_code(s) == EXIT_INVALID


def test_injected_stalls_make_a_realtime_test_questionable_or_invalid():
    cfg = _cfg("run.duration_s=6")
    dt_ns = int(cfg.run.dt_s * 1e9)

    def clock(stall_ns: int, at: int):
        return lambda k: k * dt_ns + (stall_ns if k >= at else 0)

    core, _, reason = _drive(cfg, clock(150_000_000, 1000), realtime=True)
    v = core.monitors.verdict()
    assert reason is None and v["verdict"] == "invalid"
    assert v["deciding"] == ["stall", "period_deviation"]
    assert "stall 152.0 ms >= fail 100.0 ms" in v["reason"]
    assert core.monitors.timing.stall_step == 1000
    core, _, _ = _drive(cfg, clock(12_000_000, 500), realtime=True)
    v = core.monitors.verdict()
    assert v["verdict"] == "questionable" and "stall" in v["deciding"]
    # the same stalls in afap are the exchange's pace, not a fault
    core, _, _ = _drive(cfg, clock(150_000_000, 1000), realtime=False)
    assert core.monitors.verdict()["verdict"] == "valid"


class _HeldFor(WrappedLoop):
    """A real slave loop whose step ``at`` blocks until the master has passed step
    ``until`` (the master goes on, on deadline misses): an exact stall of the slave."""

    def __init__(self, inner, core: StepCore, at: int, until: int) -> None:
        super().__init__(inner)
        self.core, self.at, self.until = core, at, until
        self.n = 0

    def step(self, *args: float) -> None:
        self.n += 1
        if self.n == self.at:
            while self.core.k < self.until:  # a condition, not a duration
                time.sleep(0.001)
        self.inner.step(*args)


def test_a_held_slave_in_realtime_is_named_by_the_verdict():
    from rths_master.loop import MasterLoop
    from rths_slave.runtime import SlaveRuntime
    from rths_slave.servo import ServoLoop

    cfg = load_config(None, ["run.dt_s=0.05", "sites.table.plant.substeps=10",
                             "run.duration_s=3", "run.tail_s=0",
                             "timing.max_consecutive_misses=50"])
    h = config_hash(cfg)
    bus = MemoryBus()
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    held = _HeldFor(ServoLoop(cfg.sites["actuator"], cfg.run.dt_s), core, at=10, until=25)
    slaves = [SlaveRuntime("actuator", "t", held, MemoryTransport(bus), h, log=lambda m: None,
                           site_index=0),
              SlaveRuntime("table", "t", ServoLoop(cfg.sites["table"], cfg.run.dt_s),
                           MemoryTransport(bus), h, log=lambda m: None, site_index=1)]
    threads = [threading.Thread(target=s.serve_forever) for s in slaves]
    for t in threads:
        t.start()
    loop = MasterLoop(cfg, core, MemoryTransport(bus), "t", h, pace="realtime")
    try:
        loop.handshake(("actuator", "table"), timeout_s=5)
        res = loop.run()
    finally:
        for t in threads:
            t.join(10)
        loop.close()
    assert res.status == "completed", res.abort_reason
    assert res.misses[0] >= 25 - 10  # every step it was held missed its deadline
    v = core.monitors.section(res.status)
    assert v["verdict"] == "invalid"
    assert "misses (actuator)" in v["deciding"]
    assert res.sent["master/quality"] >= 2  # samples and the final one, counted


def test_a_delay_tolerant_slave_that_skipped_its_due_steps_is_judged():
    """The delay-tolerant coupling: a slave behind a stall of its own runs the newest due
    seq and skips the others (its target jumps). The share of the steps it skipped is a
    criterion of its site (``skipped``: warn 1 %, fail 5 %), live and at the end; in
    lockstep there is no such count, and it is not judged."""
    from rths_master.quality_stats import QualitySampler

    core, _, reason = _drive(_cfg("run.duration_s=4"))
    mon = core.monitors
    k = core.k
    assert reason is None and mon.verdict()["verdict"] == "valid"
    # lockstep: the count is not the coupling's, not judged (the canary below is)
    mon.set_skipped({"actuator": k})
    assert mon.verdict()["verdict"] == "valid"
    assert all(r["criterion"] != "skipped" for r in mon.results())
    mon.delay_tolerant = True
    mon.set_skipped({"actuator": 0, "table": 0})
    assert _codes(mon.verdict())[("skipped", "actuator")] == "pass"
    assert mon.verdict()["verdict"] == "valid"  # a run that skipped nothing stays valid
    mon.set_skipped({"actuator": int(0.02 * k)})
    v = mon.verdict()
    assert v["verdict"] == "questionable" and v["deciding"] == ["skipped (actuator)"]
    assert "skipped (actuator) 2.00 % >= warn 1.00 %" in v["reason"]
    mon.set_skipped({"actuator": int(0.10 * k) + 1})  # the table's count stays as it was
    v = mon.verdict()
    assert v["verdict"] == "invalid" and v["deciding"] == ["skipped (actuator)"]
    sec = mon.section()
    assert sec["sites"]["actuator"]["skipped"] == int(0.10 * k) + 1
    assert sec["sites"]["table"]["skipped"] == 0
    # live: the Quality samples read the slaves' counts through their Status
    counts = {"actuator": 0, "table": 0}
    q = QualitySampler(mon, 10.0, skipped=lambda: dict(counts))
    first = {m.site: m for m in q.final(k, 0)}
    assert first["actuator"].verdict == "valid" and first["actuator"].worst == 0
    counts["table"] = int(0.06 * k)
    last = {m.site: m for m in q.final(k, 1)}
    assert last["table"].worst == 2 and last["actuator"].worst == 0
    assert last["table"].verdict == "invalid" and "skipped (table)" in last["table"].crossed
