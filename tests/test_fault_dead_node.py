"""A SIGKILLed slave is noticed by the master from Zenoh liveliness within 100 ms in both
paces, the test stops with a true message ("table died (liveliness lost ...)"), and the abort
reaches the surviving slave (afap: well within 1 s, not after ``afap_timeout_s``). Real
processes, real Zenoh on loopback; the test watches the slaves' Status from its own session."""

from __future__ import annotations

import signal
import time

import pytest
from harness import REALTIME_SETS, Nodes

from rths.orchestrate import Observer, with_loopback_ports
from rths_core.config import load_config

# a row of the fault matrix (make faults); timing: its figures repeated at rest and under load
pytestmark = [pytest.mark.fault, pytest.mark.timing]


@pytest.mark.parametrize("pace", ["afap", "realtime"])
def test_killed_slave_is_noticed_by_liveliness(tmp_path, pace, figure):
    # 60 s of record: the kill ends the run at step 300 or so; the rest only keeps an afap
    # run (about 2,400 steps/s here) going while a loaded machine's observer connects
    sets = [f"run.out_dir='{tmp_path}'", "run.duration_s=60",
            # only the liveliness may stop this run (not misses, not the afap timeout)
            "timing.max_consecutive_misses=1000000", "timing.afap_timeout_s=20",
            *(REALTIME_SETS if pace == "realtime" else ())]
    cfg = with_loopback_ports(load_config(None, sets))
    n = Nodes(tmp_path, cfg, f"dead-{pace}", pace=pace)
    obs = None
    try:
        n.wait_step(1)  # the nodes listen: the observer connects at once
        obs = Observer(list(cfg.network.endpoints.values()), n.run)
        watch = obs.watch
        assert watch.wait_for(lambda st: "actuator" in st and "table" in st, 20)
        n.wait_step(300)
        t_kill = time.time_ns()
        n.p["table"].send_signal(signal.SIGKILL)
        assert n.wait_master() == 2, n.log("master")
        s = n.summary()
        assert s["status"] == "aborted"
        assert s["abort_reason"].startswith("table died (liveliness lost"), s["abort_reason"]
        assert s["dead_nodes"] == ["table"]
        detect_ms = (s["dead_nodes_t_ns"]["table"] - t_kill) * 1e-6
        assert watch.wait_for(lambda st: st.get("actuator") is not None
                              and st["actuator"].state == "safe", 10), watch.latest
        t_safing, st = watch.first("actuator", "safing")
        assert st.reason.startswith("abort: table died"), st.reason
        abort_ms = (st.t_ns - t_kill) * 1e-6
        print(f"{pace}: table SIGKILLed at step >= 300: master noticed in {detect_ms:.1f} ms, "
              f"actuator safing on the abort {abort_ms:.1f} ms after the kill, at step "
              f"{s['steps']}; reason {s['abort_reason']!r}")
        figure(f"slave SIGKILLed ({pace})", "master noticed after", detect_ms)
        figure(f"slave SIGKILLed ({pace})", "other slave safing after", abort_ms)
        assert 0 < detect_ms < 100
        assert abort_ms < 1000
    finally:
        if obs is not None:
            obs.close()
        n.close()
