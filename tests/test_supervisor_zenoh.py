"""The supervisor with real processes over real Zenoh on loopback (explicit endpoints, multicast
scouting off): a SIGKILLed master sends the slaves safe by its lost liveliness (afap and
realtime); a slave stopped (SIGSTOP) and continued executes none of its backlog. The test
watches the slaves' Status and the hot streams from its own Zenoh session."""

from __future__ import annotations

import signal
import time

import pytest
from harness import Nodes

from protocol import keys
from protocol.codec import FEEDBACK_I, decode
from protocol.messages import FLAG_HELD, Feedback, Targets
from rths.orchestrate import with_loopback_ports
from rths_core.config import load_config

SLAVES = ("actuator", "table")

# a row of the fault matrix (make faults); timing: its figures repeated at rest and under load
pytestmark = [pytest.mark.fault, pytest.mark.timing]


def start(tmp_path, name: str, *sets: str, pace: str = "realtime") -> Nodes:
    """The four nodes, with the test's own session (every node connects to it at its start,
    so it sees every message from step 1)."""
    cfg = with_loopback_ports(load_config(None, [
        "run.duration_s=60", f"run.out_dir='{tmp_path}'", f"run.name='{name}'",
        f"run.pace='{pace}'", "timing.max_consecutive_misses=1000000", *sets]))
    return Nodes(tmp_path, cfg, name, pace=pace, observer=True)


LIVELINESS_BOUND_MS = 500  # Zenoh notices a killed peer's closed TCP link at once (measured ms)


@pytest.mark.parametrize("pace", ["afap", "realtime"])
def test_killed_master_sends_the_slaves_safe_within_the_liveliness_bound(tmp_path, pace,
                                                                       figure):
    # afap's own bound is timing.afap_timeout_s (5 s by default, up to 3,600 s): the
    # master's liveliness must be what sends the slaves safe, in both paces
    n = start(tmp_path, "mkill" + pace[0], pace=pace)
    try:
        assert n.watch.wait_for(lambda s: all(x in s for x in SLAVES), 30)
        n.wait_step(500)
        assert all(n.watch.latest[x].state == "running" for x in SLAVES)  # canary
        t_kill = time.time_ns()
        n.p["master"].send_signal(signal.SIGKILL)
        assert n.watch.wait_for(
            lambda s: all(s[x].state == "safe" for x in SLAVES), 30), n.watch.latest
        dt_ms = n.cfg.run.dt_s * 1e3
        wd_ms = n.cfg.safety.watchdog_steps * dt_ms
        for x in SLAVES:
            t, st = n.watch.first(x, "safing")
            assert st.t_ns > t_kill  # running until the kill
            ms = (st.t_ns - t_kill) * 1e-6  # the slave's own time of going safing
            print(f"{pace} {x}: safing {ms:.1f} ms after the master's SIGKILL ({st.reason!r}; "
                  f"bound {LIVELINESS_BOUND_MS} ms; afap_timeout_s was "
                  f"{n.cfg.timing.afap_timeout_s * 1e3:.0f} ms, watchdog {wd_ms:.0f} ms)")
            figure(f"master SIGKILLed ({pace})", f"{x} safing after", ms)
            assert ms <= LIVELINESS_BOUND_MS, (x, ms)
            if pace == "afap":
                assert "master lost" in st.reason, st.reason
            else:  # whichever is first: the lost liveliness or the watchdog (100 ms)
                assert "master lost" in st.reason or "watchdog" in st.reason, st.reason
                assert ms <= wd_ms + dt_ms, (x, ms)
        # the recorder closes a readable file once the master is gone
        assert n.p["recorder"].wait(30) == 0
        assert "master gone" in n.log("recorder")
        from recordings.mcap_reader import read_messages
        assert sum(1 for m in read_messages(tmp_path / "r.mcap") if m.msg_type == "State") > 400
    finally:
        n.close()


def test_stopped_slave_executes_none_of_its_backlog(tmp_path, figure):
    # the watchdog bound is what this test is about: explicit, half the default
    n = start(tmp_path, "sstop", "safety.watchdog_steps=25")
    sent: dict[int, int] = {}
    answered: dict[int, int] = {}
    held: set[int] = set()
    tgt = n.obs.z.subscribe(keys.targets(n.run), capacity=100_000)
    fb = n.obs.z.subscribe(keys.feedback(n.run, "actuator"), capacity=100_000)
    try:
        n.wait_step(500)
        # this test's own session sees both supervisors before the fault (the master stops the
        # run as soon as the actuator goes safe, and the nodes then leave)
        assert n.watch.wait_for(lambda s: all(x in s for x in SLAVES), 30), n.watch.latest
        act = n.p["actuator"]
        act.send_signal(signal.SIGSTOP)
        time.sleep(0.5)
        act.send_signal(signal.SIGCONT)
        assert n.watch.wait_for(
            lambda s: "actuator" in s and s["actuator"].state == "safe", 30), n.watch.latest
        time.sleep(0.3)
        while (rx := tgt.try_recv()) is not None:
            m = decode(rx.payload, expect=Targets.TYPE_ID)
            sent[m[2]] = m[3]
        while (rx := fb.try_recv()) is not None:
            m = decode(rx.payload, expect=Feedback.TYPE_ID)
            if m[FEEDBACK_I["flags"]] & FLAG_HELD:  # a late target: answered as held
                held.add(m[FEEDBACK_I["seq"]])
            else:
                answered[m[FEEDBACK_I["seq"]]] = m[FEEDBACK_I["t_rx_ns"]]
        st = n.watch.latest["actuator"]
        lags = [answered[k] - sent[k] for k in answered if k in sent]
        floor = min(lags)
        # the supervisor's rule: lag over the running minimum since the arm (targets in seq
        # order; the late ones it dropped are never the minimum)
        late, run_min = [], 1 << 62
        for k in sorted(k for k in answered if k in sent):
            run_min = min(run_min, answered[k] - sent[k])
            if answered[k] - sent[k] - run_min > n.cfg.safety.fresh_steps * n.cfg.run.dt_s * 1e9:
                late.append(k)
        after = max(answered)
        print(f"actuator: {st.executed} executed, {st.dropped} dropped after a 0.5 s SIGSTOP "
              f"({len(sent)} targets sent, {len(answered)} answered); max lag "
              f"{(max(lags) - floor) * 1e-6:.2f} ms; stale executed: {len(late)}; reason "
              f"{st.reason!r}; late held {st.late}")
        figure("slave SIGSTOPped 0.5 s (realtime)", "stale targets executed", len(late),
               "targets")
        figure("slave SIGSTOPped 0.5 s (realtime)", "backlog dropped", st.dropped, "targets",
               worse="low")
        assert late == []  # zero stale targets executed
        assert st.dropped >= 50  # the backlog (0.5 s at 500 Hz ~ 250 targets) was counted
        # targets run in seq order from 1, so the last answered seq is the count executed plus
        # the late ones held before it (this test's session may join after the first feedbacks)
        assert st.executed + len([k for k in held if k < after]) == after
        assert after < max(sent) - 50
        assert len(answered) <= st.executed and len(held) <= st.late
        assert not held & set(answered)
        # late targets are held, not a reason to stop: what sends it safe is its watchdog
        # (no valid target for 25 dt while stopped); the backlog is counted as late
        assert "watchdog" in st.reason, st.reason
    finally:
        tgt.close()
        fb.close()
        n.close()
