"""The operator's STOP in the delay-tolerant coupling (issue 17: every safety property it has
on a LAN): four real processes over Zenoh on loopback, realtime, ``link.coupling =
"delay_tolerant"``; a STOP put on ``rths/<run>/console/stop`` (as ``rths console`` does)
while the slaves run on their own clocks takes every slave safe on that STOP (not on its
watchdog nor on the master's abort), and the run ends aborted with the operator's name."""

from __future__ import annotations

import time

import pytest
from harness import Nodes

from protocol import keys
from protocol.codec import encode_model
from protocol.messages import Operator
from rths.orchestrate import Observer, with_loopback_ports
from rths_core.config import load_config

pytestmark = pytest.mark.timing  # realtime

WHO = "Ann Operator"


def test_operator_stop_takes_every_delay_tolerant_slave_safe(tmp_path):
    sets = [f"run.out_dir='{tmp_path}'", "run.duration_s=20", 'link.coupling="delay_tolerant"',
            "link.default.forward_ms=0.5", "link.default.playout_ms=4"]
    cfg = with_loopback_ports(load_config(None, sets))
    n = Nodes(tmp_path, cfg, "dtstop", pace="realtime")
    obs = None
    try:
        n.wait_step(1)
        obs = Observer(list(cfg.network.endpoints.values()), n.run)
        watch = obs.watch
        n.wait_step(1500)  # past the slaves' warm-up (250 steps): on their own clocks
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
        s = n.summary()
        for site in ("actuator", "table"):
            t_safing, st = watch.first(site, "safing")
            assert f"operator stop by {WHO}" in st.reason, (site, st.reason)
            stop_ms = (st.t_ns - t_stop) * 1e-6
            print(f"delay-tolerant STOP: {site} safing {stop_ms:.1f} ms after the put")
            assert stop_ms < 500, stop_ms  # the STOP itself, not the 500 ms watchdog
    finally:
        if obs is not None:
            obs.close()
        n.close()
    assert s["status"] == "aborted", s.get("abort_reason")
    assert WHO in s["abort_reason"], s["abort_reason"]
    assert s["link"]["coupling"] == "delay_tolerant"
    assert s["steps"] < 10_000  # stopped well before its end
