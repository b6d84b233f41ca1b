"""The operator's STOP in the delay-tolerant coupling (issue 17: every safety property it has
on a LAN): four real processes over Zenoh on loopback, realtime, ``link.coupling =
"delay_tolerant"``; a STOP put on ``rths/<run>/console/stop`` (as ``rths console`` does)
while the slaves run on their own clocks takes every slave safe on that STOP (not on its
watchdog nor on the master's abort), and the run ends aborted with the operator's name."""

from __future__ import annotations

import time

import pytest
from harness import Nodes, rerun_while_stalled

from protocol import keys
from protocol.codec import encode_model
from protocol.messages import Operator
from rths.orchestrate import Observer, with_loopback_ports
from rths_core.config import load_config

pytestmark = pytest.mark.timing  # realtime

WHO = "Ann Operator"


def _stop_run(tmp, i: int) -> tuple[int, dict, dict]:
    """One realtime delay-tolerant run STOPped past the warm-up: (the master's exit code, its
    summary, per site the ms from the put to its slave's safing; empty if the run ended by
    itself before it got there)."""
    out = tmp / f"a{i}"
    out.mkdir()
    sets = [f"run.out_dir='{out}'", "run.duration_s=20", 'link.coupling="delay_tolerant"',
            "link.default.forward_ms=0.5", "link.default.playout_ms=4"]
    cfg = with_loopback_ports(load_config(None, sets))
    n = Nodes(out, cfg, "dtstop", pace="realtime")
    obs = None
    stop_ms = {}
    try:
        n.wait_step(1)
        obs = Observer(list(cfg.network.endpoints.values()), n.run)
        watch = obs.watch
        try:  # past the slaves' warm-up (250 steps): on their own clocks
            n.p.wait_step(1500)
        except RuntimeError:  # it ended first: the caller reruns it if the stalls stopped it
            return n.wait_master(), n.summary(), stop_ms
        # the canary: both run, on the delay-tolerant serve (their Status has the link's lag)
        assert watch.wait_for(lambda st: all(
            s in st and st[s].state == "running" and st[s].executed > 500
            for s in ("actuator", "table")), 10), watch.latest
        pub = obs.z.publisher(keys.operator(n.run, "stop"), block=True)
        t_stop = time.time_ns()
        for _ in range(20):  # the console repeats a STOP until the slaves acknowledge
            pub.put(encode_model(Operator(seq=1, t_ns=time.time_ns(), command="stop",
                                          who=WHO, where="test", reason="oil leak")))
            if watch.wait_for(lambda st: all(st[s].state in ("safing", "safe")
                                             for s in ("actuator", "table")), 0.05):
                break
        assert n.wait_master() == 2, n.log("master")
        for site in ("actuator", "table"):
            t_safing, st = watch.first(site, "safing")
            assert f"operator stop by {WHO}" in st.reason, (site, st.reason)
            stop_ms[site] = (st.t_ns - t_stop) * 1e-6
        return 2, n.summary(), stop_ms
    finally:
        if obs is not None:
            obs.close()
        n.close()


def test_operator_stop_takes_every_delay_tolerant_slave_safe(tmp_path):
    # a run this machine's stalls stopped before the STOP (a miss streak; a watchdog on stale
    # targets behind the master's own stall: tests/harness.py stalled) is rerun
    code, s, stop_ms = rerun_while_stalled(lambda i: _stop_run(tmp_path, i))
    assert stop_ms, f"the run did not get to the STOP: {s.get('abort_reason')}"
    for site, ms in stop_ms.items():
        print(f"delay-tolerant STOP: {site} safing {ms:.1f} ms after the put")
        assert ms < 500, ms  # the STOP itself, not the 500 ms watchdog
    assert s["status"] == "aborted", s.get("abort_reason")
    assert WHO in s["abort_reason"], s["abort_reason"]
    assert s["link"]["coupling"] == "delay_tolerant"
    assert s["steps"] < 10_000  # stopped well before its end
