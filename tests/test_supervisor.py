"""The slave supervisor (rths_slave.runtime) driven by hand on the in-memory bus: lifecycle and
Status, next-seq and freshness checks, watchdog, limits that refuse, abort acknowledgement, a
safe ramp paced in wall time. Real slave loops and runtimes; only the master is the test."""

from __future__ import annotations

import threading
import time

import pytest

from protocol import keys
from protocol.codec import FEEDBACK_I, decode, encode_control, encode_fields, encode_target
from protocol.messages import (
    FLAG_ACCEL,
    FLAG_HELD,
    FLAG_JUMP,
    FLAG_LIMIT_SWITCH,
    FLAG_REFUSED,
    FLAG_STROKE,
    FLAG_VELOCITY,
    FLAGS_LIMIT,
    Targets,
)
from protocol.pace import arm_reason
from protocol.slave_out import CMD
from protocol.transport import MemoryBus, MemoryTransport
from rths_core.config import ConfigError, load_config
from rths_master.status_watch import StatusWatch, abort_until_acked
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop

RUN = "sup"


class Bench:
    """One slave runtime in a thread; the test is its master."""

    def __init__(self, node="actuator", pace="realtime", dt="0.02", *sets: str) -> None:
        self.cfg = load_config(None, [f"run.dt_s={dt}", *sets])
        self.bus = MemoryBus()
        self.m = MemoryTransport(self.bus)
        loop = ServoLoop(self.cfg.sites[node], self.cfg.run.dt_s)
        self.node = node
        self.logs: list[str] = []
        self.fb = self.m.subscribe(keys.feedback(RUN, node))
        self.watch = StatusWatch(self.m, RUN)
        self.rt = SlaveRuntime(node, RUN, loop, MemoryTransport(self.bus), "h",
                               safety=self.cfg.safety, pace=pace, log=self.logs.append)
        self.pub = self.m.publisher(keys.target(RUN, node))
        self.reason: list[str] = []
        self.th = threading.Thread(target=lambda: self.reason.append(self.rt.serve_forever()))
        self.th.start()
        assert self.watch.wait_for(lambda s: node in s, 5)
        self.seq = 0

    def arm(self, pace="realtime") -> None:
        self.pub.put(encode_control(0, time.time_ns(), "arm", arm_reason(pace)))
        assert self.watch.wait_for(lambda s: s[self.node].state == "armed", 5)

    def target(self, d=0.0, v=0.0, a=0.0, f=0.0, t_ns=None, seq=None, wait=True):
        self.seq = self.seq + 1 if seq is None else seq
        self.pub.put(encode_target(self.seq, time.time_ns() if t_ns is None else t_ns, d, v, a,
                                   f))
        if wait:
            return decode(self.fb.recv().payload)
        return None

    def state(self) -> str:
        return self.watch.latest[self.node].state

    def close(self) -> None:
        if self.th.is_alive():
            self.pub.put(encode_control(self.seq, time.time_ns(), "end"))
        self.th.join(30)
        self.watch.close()


@pytest.fixture
def bench(request):
    b = Bench(*getattr(request, "param", ()))
    yield b
    b.close()


@pytest.mark.parametrize("bench", [("actuator", "afap")], indirect=True)
def test_lifecycle_is_published(bench):
    bench.arm("afap")  # afap: no freshness check, so a loaded machine cannot add a safing
    for k in range(5):
        bench.target(d=1e-4 * k)
    assert bench.state() == "running" and bench.rt.steps == 5
    bench.pub.put(encode_control(5, time.time_ns(), "end"))
    bench.th.join(10)
    assert bench.watch.wait_for(lambda s: "actuator" in s and s["actuator"].state == "safe", 5)
    states = [s.state for _, s in bench.watch.history]
    order = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert order == ["waiting", "armed", "running", "safing", "safe"]
    assert bench.reason == ["end"]
    assert bench.watch.latest["actuator"].executed == 5


@pytest.mark.parametrize("bench", [("table", "afap", "0.002")], indirect=True)
def test_a_slave_without_a_site_index_rejects_combined_targets(bench):
    """Its slot in a Targets message is never guessed from its name ("table" is not site 1):
    the message is rejected with a reason, and the same step on its own stream (the canary)
    does run."""
    bench.arm("afap")
    shared = bench.m.publisher(keys.targets(RUN))
    shared.put(encode_fields(Targets.TYPE_ID, [1, time.time_ns(), [0.0] * 4 + [1e-4] * 4, 0]))
    fb = bench.target(d=1e-4)  # seq 1 again: the Targets one was not executed
    assert fb[FEEDBACK_I["seq"]] == 1 and bench.rt.steps == 1
    assert bench.rt.rejects.count == 1
    assert "'table', which has no site index" in bench.rt.rejects.first[0]


def test_a_negative_site_index_is_a_clear_error():
    cfg = load_config(None, [])
    with pytest.raises(ValueError, match="site_index -1 of 'table': must be >= 0"):
        SlaveRuntime("table", RUN, ServoLoop(cfg.sites["table"], cfg.run.dt_s),
                     MemoryTransport(MemoryBus()), "h", site_index=-1)


def test_status_at_about_10_hz(bench):
    time.sleep(1.05)
    n = sum(1 for t, s in bench.watch.history if s.state == "waiting")
    assert 8 <= n <= 14


def _until(cond, timeout_s: float = 5.0) -> None:
    """Wait (polling) until ``cond()`` holds: the message has arrived, not a guess of when."""
    t_end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.005)


def test_not_armed_targets_are_dropped(bench):
    bench.target(d=0.001, wait=False)
    _until(lambda: bench.rt.dropped >= 1)
    assert bench.rt.steps == 0 and bench.rt.dropped == 1
    assert bench.fb.try_recv() is None


def test_late_target_is_dropped_held_counted_and_the_run_goes_on(bench):
    bench.arm()
    for k in range(1, 4):
        bench.target(d=1e-4 * k)
    # seq 4 was sent 5 dt ago (late: its send time is the controllable delay): never executed
    bench.target(d=0.003, t_ns=time.time_ns() - 5 * 20_000_000, wait=False)
    _until(lambda: bench.rt.late >= 1)
    assert bench.rt.late == 1 and bench.rt.dropped_stale == 1 and bench.rt.steps == 3
    # its answer says it was held: the loop kept its previous target (0.3 mm) for that dt,
    # not moving towards 3 mm
    fb = decode(bench.fb.recv().payload)
    assert fb[FEEDBACK_I["seq"]] == 4 and fb[FEEDBACK_I["flags"]] & FLAG_HELD
    assert abs(fb[FEEDBACK_I["cmd_m"]]) < 1.5e-3
    assert bench.rt.loop._r_prev == pytest.approx(3e-4)
    assert bench.watch.wait_for(lambda s: s["actuator"].late == 1, 5)  # shown in the Status
    # the next fresh target (seq 5, within the jump limit of the held command) runs: the run
    # goes on, no safing
    fb = bench.target(d=4e-4)
    assert fb[FEEDBACK_I["seq"]] == 5 and not fb[FEEDBACK_I["flags"]] & FLAG_REFUSED
    for k in range(6, 10):
        assert bench.target(d=1e-4 * (k - 1))[FEEDBACK_I["seq"]] == k
    assert bench.rt.steps == 8 and bench.state() == "running"
    assert not any(s.state in ("safing", "safe") for _, s in bench.watch.history)


def test_late_target_then_a_jump_from_the_held_command_goes_safe(bench):
    bench.arm()
    for _ in range(3):
        bench.target()
    bench.target(d=0.004, t_ns=time.time_ns() - 5 * 20_000_000, wait=False)  # late: held at 0
    _until(lambda: bench.rt.late >= 1)
    # 20 mm from the held command: beyond the 10 mm per-step jump limit -> safing, not held
    jump = bench.cfg.sites["actuator"].plant.max_step_m
    bench.target(d=2 * jump, wait=False)
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 5)
    st = bench.watch.latest["actuator"]
    assert "jump limit from the command held over 1 late target" in st.reason, st.reason
    assert st.executed == 3 and st.late == 1
    fb = decode(bench.fb.recv().payload)  # the late one: answered as held
    assert fb[FEEDBACK_I["seq"]] == 4 and fb[FEEDBACK_I["flags"]] & FLAG_HELD
    assert bench.fb.try_recv() is None  # the jumping target did not run
    assert abs(bench.rt.loop.out[CMD]) < 1e-3


@pytest.mark.parametrize("bench", [("actuator", "realtime", "0.02", "safety.watchdog_steps=10")],
                         indirect=True)  # the bound under test: explicit (0.2 s)
def test_late_targets_without_a_valid_one_for_the_watchdog_go_safe(bench):
    bench.arm()
    bench.target()
    t_last = time.monotonic()
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "running", 5)
    wd_s = bench.cfg.safety.watchdog_steps * bench.cfg.run.dt_s
    # only late targets (each 5 dt old) keep coming: none is valid, the watchdog runs on
    while time.monotonic() - t_last < wd_s + 0.2 and bench.state() == "running":
        bench.target(t_ns=time.time_ns() - 5 * 20_000_000, wait=False)
        time.sleep(0.02)
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 5)
    st = bench.watch.latest["actuator"]
    assert "watchdog" in st.reason and st.executed == 1 and st.late >= 5


def test_lost_master_liveliness_sends_the_slave_safe(bench):
    master = MemoryTransport(bench.bus)
    master.liveliness(keys.alive(RUN, "master"))
    bench.arm()
    bench.target(d=1e-4)
    t0 = time.time_ns()
    master.close()  # the master's token is gone (as when its process is killed)
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 5)
    st = bench.watch.latest["actuator"]
    assert "master lost" in st.reason
    ms = (bench.rt.t_safing_ns - t0) * 1e-6
    wd_ms = bench.cfg.safety.watchdog_steps * bench.cfg.run.dt_s * 1e3
    assert ms < wd_ms / 4, ms  # liveliness, not the watchdog


def test_master_liveliness_is_ignored_while_waiting(bench):
    master = MemoryTransport(bench.bus)
    master.liveliness(keys.alive(RUN, "master"))
    master.close()
    time.sleep(0.1)
    assert bench.state() == "waiting"  # nothing armed, nothing to make safe
    bench.arm()
    assert bench.target(d=1e-4)[FEEDBACK_I["seq"]] == 1  # canary: the slave serves


def test_out_of_order_target_is_dropped(bench):
    bench.arm()
    bench.target()
    bench.target(seq=3, wait=False)  # 2 is missing
    assert bench.watch.wait_for(lambda s: "actuator" in s and s["actuator"].state == "safe", 5)
    assert bench.rt.steps == 1 and bench.rt.dropped_order == 1
    assert "out of order" in bench.watch.latest["actuator"].reason


@pytest.mark.parametrize("bench", [("actuator", "realtime", "0.02", "safety.watchdog_steps=10")],
                         indirect=True)  # the bound under test: explicit (0.2 s)
def test_watchdog_in_steps_of_dt(bench):
    bench.arm()
    for _ in range(2):
        bench.target()
    t_before = time.time_ns()  # the last target reaches the slave after this...
    bench.target()
    t_last = time.time_ns()  # ...and may reach it before this (a local put is that fast)
    assert bench.watch.wait_for(
        lambda s: "actuator" in s and s["actuator"].state in ("safing", "safe"), 5)
    wd = bench.cfg.safety.watchdog_steps * bench.cfg.run.dt_s * 1e3
    ms_lo, ms = ((bench.rt.t_safing_ns - t) * 1e-6 for t in (t_before, t_last))
    assert wd <= ms_lo, ms_lo  # never before the bound after its last target
    assert ms <= wd + bench.cfg.run.dt_s * 1e3 + 5, ms  # + one step (+ 5 ms scheduling)
    assert "watchdog" in bench.watch.latest["actuator"].reason


def test_afap_watchdog_uses_afap_timeout():
    b = Bench("actuator", "afap", "0.002", "timing.afap_timeout_s=0.3")
    try:
        b.arm("afap")
        b.target()
        time.sleep(0.15)  # 75 dt: long past watchdog_steps, still inside afap_timeout_s
        assert b.state() == "running"
        assert b.watch.wait_for(lambda s: "actuator" in s and s["actuator"].state == "safe", 5)
    finally:
        b.close()


def test_abort_is_acknowledged(bench):
    bench.arm()
    bench.target(d=0.002)
    sent = []

    def abort() -> None:
        sent.append(1)
        bench.pub.put(encode_control(1, time.time_ns(), "abort", "test"))

    acks = abort_until_acked(bench.watch, ["actuator"], abort, timeout_s=5)
    assert acks["actuator"] in ("safing", "safe")
    assert bench.watch.latest["actuator"].reason == "abort: test"
    bench.th.join(30)
    assert bench.reason == ["abort: test"]


def test_safe_ramp_runs_in_wall_time(bench):
    bench.arm()
    for k in range(1, 40):  # creep to 4 mm at 0.1 mm per step (inside every limit)
        bench.target(d=1e-4 * k)
    u0 = abs(bench.rt.loop.out[CMD])
    t0 = time.monotonic()
    bench.pub.put(encode_control(bench.seq, time.time_ns(), "abort", "ramp"))
    bench.th.join(60)
    wall = time.monotonic() - t0
    # actuator ramp: 10 mm/s, one command per dt -> u0 / 10 mm/s of wall time at least
    assert wall >= 0.9 * u0 / 0.01, (wall, u0)


@pytest.mark.parametrize(("target", "flag"), [
    ({"d": 0.06}, FLAG_STROKE),  # beyond the 50 mm stroke
    ({"d": 0.001, "v": 2.0}, FLAG_VELOCITY),
    ({"d": 0.004}, 0),  # inside every limit: executed
    ({"d": 0.02}, FLAG_JUMP),  # 20 mm in one step
])
def test_actuator_limits_refuse(bench, target, flag):
    bench.arm()
    fb = bench.target(**target)
    flags = fb[FEEDBACK_I["flags"]]
    if flag:
        assert flags & FLAG_REFUSED and flags & flag
        assert abs(fb[FEEDBACK_I["cmd_m"]]) < 1e-3  # held at 0, not moving towards the target
        assert bench.rt.refused == 1
        assert flags & FLAGS_LIMIT
    else:
        assert not flags & FLAG_REFUSED and bench.rt.refused == 0


@pytest.mark.parametrize("bench", [("table", "realtime", "0.02", "table.plant.substeps=10")],
                         indirect=True)
def test_table_limits_refuse(bench):
    bench.arm()
    fb = bench.target(d=0.3)  # beyond the 250 mm table stroke
    assert fb[FEEDBACK_I["flags"]] & (FLAG_REFUSED | FLAG_STROKE) == FLAG_REFUSED | FLAG_STROKE
    fb = bench.target(d=0.0, a=50.0)  # 5 g
    assert fb[FEEDBACK_I["flags"]] & FLAG_ACCEL
    # the AMD's limit sensor cut its motor: the device protects itself, the table goes on
    # tracking and every feedback reports the trip (the master's policy decides)
    bench.rt.loop.plant.amd._tripped = True  # the device's own latch (as after a trip)
    bench.target(d=0.001)  # the step in which the device reports its trip
    fb = bench.target(d=0.001)
    assert fb[FEEDBACK_I["flags"]] & (FLAG_REFUSED | FLAG_LIMIT_SWITCH) == FLAG_LIMIT_SWITCH
    assert bench.rt.refused == 2


@pytest.mark.parametrize("item", ["structure.mass_kg=inf", "run.dt_s=nan",
                                  "coupling.disp_scale=inf", "timing.afap_timeout_s=inf",
                                  "actuator.controller.ats_a0_bounds=[nan, 2.0]",
                                  "table.plant.stroke_m=-inf"])
def test_config_rejects_inf_and_nan(item):
    with pytest.raises(ConfigError, match="finite number|greater than"):
        load_config(None, [item])


def test_config_rejects_reversed_ats_range():
    with pytest.raises(ConfigError, match="lower bound"):
        load_config(None, ["actuator.controller.ats_a0_bounds=[2.0, 0.5]"])


@pytest.mark.parametrize("bench", [("actuator", "afap")], indirect=True)
@pytest.mark.parametrize("cmd", ["end", "abort"])
def test_another_tests_end_or_abort_never_stops_a_live_test(bench, cmd):
    """A second master under the same run id (its own arm nonce) ends or aborts its test:
    the test live here goes on, counted (``dropped_nonce``) and said once; this test's own
    end or abort (the canary) still ends it."""
    bench.arm("afap")  # nonce 0
    bench.target(d=1e-4)
    bench.pub.put(encode_control(1, time.time_ns(), cmd, "a second master's", nonce=7))
    t_end = time.monotonic() + 10
    while bench.rt.dropped_nonce == 0:  # taken and dropped (a condition, not a duration)
        assert time.monotonic() < t_end, "the other test's control was never taken"
        time.sleep(0.005)
    assert bench.th.is_alive() and bench.rt.state == "running"
    for k in range(2, 6):
        fb = bench.target(d=1e-4 * k)
        assert fb[FEEDBACK_I["seq"]] == k  # still answered, step after step
    assert bench.rt.steps == 5 and bench.rt.dropped_nonce == 1
    assert sum("of another test" in line for line in bench.logs) == 1
    bench.pub.put(encode_control(5, time.time_ns(), cmd, "its own"))  # this test's nonce
    bench.th.join(10)
    assert not bench.th.is_alive() and bench.reason[0].startswith(cmd)
