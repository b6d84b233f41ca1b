"""Each safety rule of the slave supervisor (``rths_slave.supervisor``), once for both serve
strategies: lockstep (``rths_slave.lockstep.LockstepServe``) and delay-tolerant
(``rths_slave.distant.DistantServe``, the slave on its own clock from a playout buffer). A
real ``SlaveRuntime`` and servo loop on the in-memory bus, in realtime; the test is the
master, streaming targets every dt in a thread, as a master does in that coupling.

Rules: targets before the arm and of another test's nonce are dropped, never executed (with
this test's own executed, the canary); an operator's STOP, the master's lost liveliness and
the watchdog (the stream stops) take the slave safe; a target beyond a limit is refused and
held, flagged, never executed.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections.abc import Callable

import pytest

from protocol import keys
from protocol.codec import FEEDBACK_I, decode, encode_control, encode_target
from protocol.messages import FLAG_REFUSED, FLAG_STROKE
from protocol.pace import arm_reason
from protocol.transport import MemoryBus, MemoryTransport
from rths_core.config import load_config
from rths_master.status_watch import StatusWatch
from rths_slave.distant import DistantServe
from rths_slave.lockstep import LockstepServe
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop
from rths_slave.supervisor import WATCHDOG_LATE_NS, Supervisor

RUN = "strat"
NONCE = 4242
DT = "0.005"  # the delay-tolerant warm-up (250 targets) takes 1.25 s
STRATEGIES = {"lockstep": [], "delay_tolerant": ["link.coupling='delay_tolerant'",
                                                  "link.default.playout_ms=10"]}


def _until(cond: Callable[[], bool], timeout_s: float = 30.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


class Bench:
    """The actuator's supervisor in a thread, the test its master (realtime)."""

    def __init__(self, coupling: str) -> None:
        self.cfg = load_config(None, [f"run.dt_s={DT}", "run.pace='realtime'",
                                      "safety.watchdog_steps=100", *STRATEGIES[coupling]])
        self.bus = MemoryBus()
        self.m = MemoryTransport(self.bus)
        self.fb = self.m.subscribe(keys.feedback(RUN, "actuator"), capacity=100_000)
        self.watch = StatusWatch(self.m, RUN)
        loop = ServoLoop(self.cfg.sites["actuator"], self.cfg.run.dt_s)
        self.rt = SlaveRuntime("actuator", RUN, loop, MemoryTransport(self.bus), "h",
                               safety=self.cfg.safety, pace="realtime", log=lambda m: None,
                               link=self.cfg.link)
        assert isinstance(self.rt, Supervisor)
        assert (self.rt.link is not None) == (coupling == "delay_tolerant")
        self.pub = self.m.publisher(keys.target(RUN, "actuator"), block=True)
        self.reason: list[str] = []
        self.th = threading.Thread(target=lambda: self.reason.append(self.rt.serve_forever()))
        self.th.start()
        assert self.watch.wait_for(lambda s: "actuator" in s, 5)
        self.seq = 0
        self.stop_stream = threading.Event()
        self.streamer: threading.Thread | None = None

    def arm(self) -> None:
        self.pub.put(encode_control(0, time.time_ns(), "arm", arm_reason("realtime"), NONCE))
        assert self.watch.wait_for(lambda s: s["actuator"].state == "armed", 5)

    def put(self, d: float = 0.0, nonce: int = NONCE) -> None:
        """A target; of another test (``nonce``): with the seq this test sends next."""
        if nonce == NONCE:
            self.seq += 1
        self.pub.put(encode_target(self.seq + (nonce != NONCE), time.time_ns(), d, 0.0, 0.0,
                                   0.0, nonce))

    def stream(self, disp: Callable[[int], float] = lambda k: 0.0, n: int = 10**9,
               foreign: float | None = None) -> None:
        """Targets every dt (absolute ticks) in a thread until ``stop()`` or ``n`` sent;
        ``foreign``: every 5th step, first a target of displacement ``foreign`` of another
        test (another nonce, this test's next seq: a replay)."""
        dt = float(DT)

        def run() -> None:
            t0 = time.monotonic()
            for k in range(n):
                if self.stop_stream.is_set():
                    return
                if foreign is not None and k % 5 == 0:
                    self.put(foreign, nonce=NONCE + 1)
                self.put(disp(k))
                rem = t0 + (k + 1) * dt - time.monotonic()
                if rem > 0:
                    time.sleep(rem)

        self.streamer = threading.Thread(target=run, daemon=True)
        self.streamer.start()

    def stop(self) -> None:
        self.stop_stream.set()
        if self.streamer is not None:
            self.streamer.join(10)

    def feedback(self) -> list[list]:
        return [decode(r.payload) for r in iter(self.fb.try_recv, None)]

    def state(self) -> str:
        return self.watch.latest["actuator"].state

    def close(self) -> None:
        self.stop()
        if self.th.is_alive():
            self.pub.put(encode_control(self.seq + 1, time.time_ns(), "end", "", NONCE))
        self.th.join(30)
        self.watch.close()
        assert not self.th.is_alive()


@pytest.fixture(params=list(STRATEGIES))
def bench(request):
    b = Bench(request.param)
    b.coupling = request.param
    yield b
    b.close()


def _serving(b: Bench) -> type:
    """The strategy class the supervisor runs now (from the running thread's frames)."""
    import sys

    frames = sys._current_frames()
    f = frames.get(b.th.ident)
    while f is not None:
        obj = f.f_locals.get("self")
        if isinstance(obj, LockstepServe | DistantServe):
            return type(obj)
        f = f.f_back
    return type(None)


def test_running_executes_this_tests_targets_on_the_configured_strategy(bench):
    """The canary of the rules below: this test's targets are executed and answered, by the
    strategy of the configured coupling."""
    bench.arm()
    bench.stream(lambda k: 1e-4)
    assert _until(lambda: bench.rt.steps >= 50)
    assert _serving(bench) is (DistantServe if bench.coupling == "delay_tolerant"
                               else LockstepServe)
    assert bench.state() in ("running", "armed")
    bench.stop()
    assert bench.rt.dropped_nonce == 0 and bench.rt.refused == 0


def test_targets_before_the_arm_are_dropped_as_idle(bench):
    for _ in range(5):
        bench.put(1e-4)
    assert _until(lambda: bench.rt.dropped_idle == 5)
    assert bench.rt.steps == 0 and bench.feedback() == []


def test_targets_of_another_tests_nonce_are_never_executed(bench):
    bench.arm()
    bench.stream(lambda k: 1e-4, foreign=5e-4)
    assert _until(lambda: bench.rt.steps >= 100 and bench.rt.dropped_nonce >= 20)
    bench.stop()
    fbs = bench.feedback()
    assert fbs and all(m[FEEDBACK_I["exec_disp_m"]] in (0.0, 1e-4) for m in fbs)
    assert any(m[FEEDBACK_I["exec_disp_m"]] == 1e-4 for m in fbs)  # this test's: executed
    assert bench.rt.refused == 0 and bench.state() in ("running", "armed")


def test_an_operator_stop_goes_safe(bench):
    bench.arm()
    bench.stream()
    assert _until(lambda: bench.rt.steps >= 20)
    bench.rt.operator_stop("operator stop by test at bench")
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 10)
    assert "operator stop" in bench.watch.latest["actuator"].reason


def test_a_lost_master_goes_safe(bench):
    master = MemoryTransport(bench.bus)
    master.liveliness(keys.alive(RUN, "master"))
    bench.arm()
    bench.stream()
    assert _until(lambda: bench.rt.steps >= 20)
    master.close()  # the master's token is gone (its process killed)
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 10)
    assert "master lost" in bench.watch.latest["actuator"].reason


def test_the_watchdog_goes_safe_when_targets_stop(bench):
    bench.arm()
    bench.stream(n=500)  # then the link is cut
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 20)
    st = bench.watch.latest["actuator"]
    assert "watchdog" in st.reason and st.executed >= 20, (st.reason, st.executed)


def _hold_the_gil(s: float) -> None:
    """Hold this process's GIL for ``s`` seconds (no other thread of the process runs Python
    meanwhile: as if the OS did not run it): C calls of a few ms each until the deadline, with
    the interpreter's switch interval beyond it, so a thread that wakes meanwhile (the
    slave's watchdog) waits for the GIL past the hold instead of asking for it after 5 ms.
    (A hold of one C call sized by a timed sum came out at 0.63-0.71 s of 0.9 s: a short sum
    runs slower per term than a long one here.)"""
    old = sys.getswitchinterval()
    sys.setswitchinterval(s + 5.0)
    try:
        t_end = time.perf_counter() + s
        while time.perf_counter() < t_end:
            sum(range(100_000))
    finally:
        sys.setswitchinterval(old)


def test_a_late_watchdog_says_how_long_the_process_did_not_run(bench):
    """When the process was not run past the watchdog's bound (here: its GIL held for 0.4 s
    beyond it), the safing reason says how late the watchdog acted and by how much the
    process's waits overslept; within ``WATCHDOG_LATE_NS`` of the bound it says nothing more
    (the canary)."""
    wd_s = bench.cfg.safety.watchdog_steps * float(DT)
    bench.arm()
    bench.stream(n=400)
    bench.streamer.join(30)
    t_last = time.monotonic()
    _hold_the_gil(wd_s + 0.4)
    held_s = time.monotonic() - t_last
    assert held_s > wd_s + 0.15, held_s
    assert bench.watch.wait_for(lambda s: s["actuator"].state == "safe", 20)
    reason = bench.watch.first("actuator", "safing")[1].reason
    m = re.search(r"; ([0-9.]+) ms past its bound, its waits overslept by up to ([0-9.]+) ms",
                  reason)
    assert m, reason
    late_ms, over_ms = map(float, m.groups())
    assert late_ms > 100 and over_ms > 100, (reason, held_s)
    # the canary: within WATCHDOG_LATE_NS of its bound a watchdog's reason says nothing more
    assert bench.rt._late_note(WATCHDOG_LATE_NS) == ""
    assert "past its bound" in bench.rt._late_note(WATCHDOG_LATE_NS + 1)


def test_a_target_beyond_the_stroke_is_refused_and_held(bench):
    stroke = bench.cfg.sites["actuator"].plant.stroke_m
    bench.arm()
    # at rest through the delay-tolerant warm-up (250 targets), then a slow ramp beyond the
    # stroke: every step within the jump limit, the end outside
    bench.stream(lambda k: min(max(k - 300, 0) * 2e-4, 2 * stroke), n=1500)
    assert _until(lambda: bench.rt.refused >= 10, 40)
    bench.stop()
    fbs = bench.feedback()
    refused = [m for m in fbs if m[FEEDBACK_I["flags"]] & FLAG_REFUSED]
    assert any(m[FEEDBACK_I["flags"]] & FLAG_STROKE for m in refused)
    assert max(abs(m[FEEDBACK_I["exec_disp_m"]]) for m in fbs) <= stroke  # never executed
