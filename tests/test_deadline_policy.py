"""Deadline policy: a slave that answers late causes counted misses, then a safe abort whose
reason is in the summary. Real master loop and real slave runtimes on the in-memory transport;
the slow slave's loop is wrapped so it cannot answer until the test releases it (the injected
delay is unbounded, so the counts are exact, not timing luck)."""

from __future__ import annotations

import threading

import pytest
from harness import WrappedLoop

from protocol.transport import MemoryBus, MemoryTransport
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.loop import MasterLoop
from rths_master.summary import build_summary
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop

MAX_MISS = 4


class HeldLoop(WrappedLoop):
    """Wraps a real slave loop: each ``step`` first waits for ``release`` (the injected delay)."""

    def __init__(self, inner, release: threading.Event) -> None:
        super().__init__(inner)
        self.release = release
        self.steps_started = 0

    def step(self, *args: float) -> None:
        self.steps_started += 1
        self.release.wait()
        self.inner.step(*args)


@pytest.mark.parametrize("pace", ["realtime", "afap"])
def test_late_slave_is_counted_then_aborts(pace):
    # 20 Hz: a 0.85 * 50 ms window (and a 0.2 s afap timeout) keeps the prompt slave inside
    # its deadline even when this shared machine stalls a process for tens of milliseconds
    cfg = load_config(None, ["run.dt_s=0.05", "sites.table.plant.substeps=10", "run.duration_s=2",
                             "run.tail_s=0",
                             f"timing.max_consecutive_misses={MAX_MISS}",
                             "timing.afap_timeout_s=0.2"])
    h = config_hash(cfg)
    bus = MemoryBus()
    release = threading.Event()
    held = HeldLoop(ServoLoop(cfg.sites["actuator"], cfg.run.dt_s), release)
    slaves = [
        SlaveRuntime("actuator", "t", held, MemoryTransport(bus), h, log=lambda m: None,
                     site_index=0),
        SlaveRuntime("table", "t", ServoLoop(cfg.sites["table"], cfg.run.dt_s),
                     MemoryTransport(bus), h, log=lambda m: None, site_index=1),
    ]
    reasons: dict[str, str] = {}
    threads = [threading.Thread(target=lambda s=s: reasons.setdefault(s.node, s.serve_forever()))
               for s in slaves]
    for t in threads:
        t.start()
    ag, zg = prepare_ground(cfg)
    model = StepCore(cfg, ag, zg)
    loop = MasterLoop(cfg, model, MemoryTransport(bus), "t", h, pace=pace)
    try:
        loop.handshake(("actuator", "table"), timeout_s=5)
        res = loop.run()
    finally:
        release.set()  # let the held slave drain its queue and see the abort
        for t in threads:
            t.join(10)
        loop.close()
    # realtime: every step of the held actuator misses its deadline (held, counted) until N in
    # a row abort; afap: one afap_timeout_s of silence means a dead or hung slave: abort then
    n_abort = MAX_MISS if pace == "realtime" else 1
    assert res.status == "aborted"
    assert res.steps == n_abort
    assert res.misses[0] == n_abort  # every step of the held actuator missed, counted
    assert res.misses[1] < MAX_MISS  # the prompt slave is not what stopped the test
    if pace == "realtime":
        assert f"{MAX_MISS} consecutive deadline misses of actuator" in res.abort_reason
    else:
        assert res.abort_reason.startswith("actuator silent for 0.2 s at step 1")
    assert (loop.rtt[0, 1:n_abort + 1] == -1).all()  # held values, no RTT
    s = build_summary(cfg, loop.rec, pace=pace, status=res.status,
                      abort_reason=res.abort_reason, steps=res.steps, rtt_ns=loop.rtt,
                      misses=sum(res.misses), wall_s=res.wall_s)
    assert s["status"] == "aborted" and "actuator" in s["abort_reason"]
    assert s["latency"]["deadline_misses"] == n_abort + res.misses[1]
    # both slaves got the abort and ramped to their safe state
    assert all(not t.is_alive() for t in threads)
    assert reasons["actuator"].startswith("abort") and reasons["table"].startswith("abort")
    assert all(sl.state == "safe" for sl in slaves)
    # the held slave started its first step only: what queued behind it while it was held is
    # a stale backlog its supervisor drops (counted), never executes
    assert held.steps_started == 1
    if pace == "realtime":
        assert slaves[0].dropped >= n_abort - 1
