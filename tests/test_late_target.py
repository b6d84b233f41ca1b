"""One late target in a realtime run: dropped (never executed), held, counted, shown, and the
run goes on to completion. Real master loop and slave runtimes in this process, each on its own
real Zenoh session over loopback (explicit endpoints, multicast scouting off); the actuator's
target channel is wrapped so that the target of one chosen seq reaches its supervisor a set
delay late (the controllable delay: not a stall of the machine)."""

from __future__ import annotations

import threading
import time

import pytest

from protocol import keys
from protocol.codec import FEEDBACK_I, decode
from protocol.messages import FLAG_HELD, Feedback, Targets
from protocol.transport import WAKE
from protocol.zenoh_transport import open_node
from rths.orchestrate import with_loopback_ports
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.loop import MasterLoop
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop

DT_S = 0.01
LATE_SEQ = 100
DELAY_S = 1.5 * DT_S  # > fresh_steps (1) dt late; the next target (sent dt later) is fresh

# a row of the fault matrix (make faults); timing: its figures repeated at rest and under load
pytestmark = [pytest.mark.fault, pytest.mark.timing]


class _LateChannel:
    """The supervisor's target channel; ``recv`` returns target ``seq`` ``delay_s`` late."""

    def __init__(self, inner, seq: int, delay_s: float) -> None:
        self.inner, self.seq, self.delay_s = inner, seq, delay_s
        self.delayed = 0
        self.try_recv, self.close, self.wake = inner.try_recv, inner.close, inner.wake

    def recv(self):
        rx = self.inner.recv()
        if rx is not WAKE and rx.key.endswith("/slaves/target"):
            m = decode(rx.payload)
            if m[0] == Targets.TYPE_ID and m[2] == self.seq:
                self.delayed += 1
                time.sleep(self.delay_s)
        return rx


class _Spy:
    """The actuator's transport: its target channel delayed once, its feedback seqs noted."""

    def __init__(self, inner, run: str) -> None:
        self.inner = inner
        self.fb_key = keys.feedback(run, "actuator")
        self.fb_seqs: list[int] = []  # every feedback's seq, and those flagged FLAG_HELD
        self.held_seqs: list[int] = []
        self.chan: _LateChannel | None = None

    def subscribe(self, key_expr: str, capacity: int = 1024):
        self.chan = _LateChannel(self.inner.subscribe(key_expr, capacity), LATE_SEQ, DELAY_S)
        return self.chan

    def publisher(self, key: str, **kw):
        pub = self.inner.publisher(key, **kw)
        if key != self.fb_key:
            return pub
        spy = self

        class _P:
            def put(self, payload: bytes) -> None:
                m = decode(payload, expect=Feedback.TYPE_ID)
                spy.fb_seqs.append(m[FEEDBACK_I["seq"]])
                if m[FEEDBACK_I["flags"]] & FLAG_HELD:
                    spy.held_seqs.append(m[FEEDBACK_I["seq"]])
                pub.put(payload)
        return _P()

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def test_one_late_target_is_dropped_held_counted_and_the_run_completes(figure):
    cfg = with_loopback_ports(load_config(None, [
        f"run.dt_s={DT_S}", "sites.table.plant.substeps=10", "run.duration_s=3",
        "run.tail_s=0", "run.pace='realtime'"]))
    h = config_hash(cfg)
    eps = {n: e for n, e in cfg.network.endpoints.items() if n != "recorder"}
    run = "late1"
    zs = {n: open_node(n, eps) for n in ("master", "actuator", "table")}
    spy = _Spy(zs["actuator"], run)
    try:
        slaves = [
            SlaveRuntime("actuator", run, ServoLoop(cfg.sites["actuator"], DT_S), spy, h,
                         safety=cfg.safety, pace="realtime", log=lambda m: None, site_index=0),
            SlaveRuntime("table", run, ServoLoop(cfg.sites["table"], DT_S), zs["table"], h,
                         safety=cfg.safety, pace="realtime", log=lambda m: None, site_index=1),
        ]
        reasons: dict[str, str] = {}
        threads = [threading.Thread(
            target=lambda s=s: reasons.setdefault(s.node, s.serve_forever())) for s in slaves]
        for t in threads:
            t.start()
        ag, zg = prepare_ground(cfg)
        loop = MasterLoop(cfg, StepCore(cfg, ag, zg), zs["master"], run, h, pace="realtime")
        try:
            loop.handshake(("actuator", "table"), timeout_s=30)
            res = loop.run()
            late = loop.late_targets()
        finally:
            for t in threads:
                t.join(30)
            loop.close()
    finally:
        for z in zs.values():
            z.close()
    act = slaves[0]
    print(f"status {res.status}, {res.steps} steps, misses {res.misses}, late targets {late}, "
          f"actuator executed {act.steps}, dropped {act.dropped}, reason {reasons}")
    assert spy.chan.delayed == 1
    figure("one late target (realtime)", "run completed", res.status == "completed", "",
           worse="low")
    assert res.status == "completed", res.abort_reason  # no safing: the run went on
    assert res.steps == loop.core.n_steps == 300
    assert reasons["actuator"] == "end" and reasons["table"] == "end"
    # the late target: dropped, never executed (its answer says held), counted and shown
    assert LATE_SEQ in spy.held_seqs
    assert LATE_SEQ - 1 not in spy.held_seqs and LATE_SEQ + 1 not in spy.held_seqs  # canaries
    assert act.late == len(spy.held_seqs) >= 1 and late["actuator"] == act.late
    assert act.steps + act.late == res.steps  # every other target executed, in order
    assert spy.fb_seqs == list(range(1, res.steps + 1))  # one answer per target, in order
    assert res.misses[0] >= 1  # the master held that step's feedback (a counted miss)
    assert loop.rtt[0, LATE_SEQ] == -1  # its answer came after the deadline
