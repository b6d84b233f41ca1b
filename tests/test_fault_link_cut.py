"""A cut link between the master's machine and the slaves' (Linux network namespaces joined by
a veth pair; ``ip link set ... down`` for 1 s, then up), realtime:

* both slaves go safing by their watchdog within ``watchdog_steps`` dt + one step of the cut;
* after the link heals, none of the targets that were queued during the cut is executed (the
  supervisors drop and count them: no feedback for any target sent after the cut);
* the master aborts with a true reason (its slaves' deadline misses).

Namespace A (10.202.<n>.1) runs the master and the recorder, namespace B (10.202.<n>.2) the two
slaves and an observer process (tests/netns_probe.py) that records their Status, the targets
and the feedback as the slaves see them. Needs root and iproute2. The nodes run at nice -10, as
a lab runs its realtime nodes (``timing.nice``): the watchdog's bound is one step of the
slave's own scheduling. CI once saw the safing 53.2 ms after the last target (50 + 2 allowed)
and a clean clone 54.3 ms: the supervisor thread's wake-up of the serve loop at the bound had
a tail of 1 to 4 ms. The lockstep loop is now woken 1 ms ahead and polls up to the bound
itself (``rths_slave.supervisor.WATCHDOG_EARLY_NS``): 50.1 to 50.7 ms in 6 runs at rest; a
clean clone then saw 53.8 ms (3.6 ms past the bound, the wake-up itself late), and the wake-up
now comes 5 ms ahead.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from harness import REALTIME_SETS, Nodes, needs_netns

from rths_core.config import load_config

pytestmark = [pytest.mark.fault, pytest.mark.timing, needs_netns]

SLAVES = ("actuator", "table")
CUT_S = 1.0


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, text=True)


def test_cut_link_sends_the_slaves_safe_and_nothing_stale_runs(netns_hosts, tmp_path, figure):
    hosts = netns_hosts("lc", "a", "b", net=202)
    (ns_a, ip_a), (ns_b, ip_b, dev_b) = ((hosts.ns["a"], hosts.ip["a"]),
                                         (hosts.ns["b"], hosts.ip["b"], hosts.dev["b"]))
    eps = {"master": f"tcp/{ip_a}:7447", "recorder": f"tcp/{ip_a}:7450",
           "actuator": f"tcp/{ip_b}:7448", "table": f"tcp/{ip_b}:7449"}
    ep_set = "{" + ", ".join(f'{k}="{v}"' for k, v in eps.items()) + "}"
    cfg = load_config(None, ["run.duration_s=60", f"network.endpoints={ep_set}",
                             f"run.out_dir='{tmp_path}'", *REALTIME_SETS,
                             "timing.max_consecutive_misses=50", "timing.nice=-10"])
    probe_out = tmp_path / "probe.json"
    n = Nodes(tmp_path, cfg, "linkcut", pace="realtime",
              netns={"recorder": ns_a, "master": ns_a, "actuator": ns_b, "table": ns_b})
    try:
        n.wait_step(1)  # the nodes listen: the probe connects at once
        probe = n.p.start("probe", [sys.executable,
                                    str(Path(__file__).with_name("netns_probe.py")),
                                    f"tcp/{ip_b}:7451", n.run, str(probe_out), *eps.values()],
                          netns=ns_b, progress=True)
        assert probe.stdout.readline().strip() == "probe ready", n.log("probe")
        n.wait_step(500)
        t_cut = time.time_ns()  # the link goes down between t_cut and t_cut_done
        sh("ip", "-n", ns_b, "link", "set", dev_b, "down")
        t_cut_done = time.time_ns()
        time.sleep(CUT_S)
        t_heal = time.time_ns()
        sh("ip", "-n", ns_b, "link", "set", dev_b, "up")
        code = n.wait_master(60)
        time.sleep(2.0)  # whatever was queued in the link arrives at the slaves now
        s = n.summary()
        n.p.terminate("probe", 30, signal.SIGTERM)  # it writes what it saw, then exits
    finally:
        n.close()
    d = json.loads(probe_out.read_text())
    targets = {int(k): v for k, v in d["targets"].items()}
    dt_ms = cfg.run.dt_s * 1e3
    wd_ms = cfg.safety.watchdog_steps * dt_ms
    print(f"link cut {CUT_S:.1f} s at step >= 500; master: {s['status']} "
          f"{s['abort_reason']!r}, acks {s['abort_acks']}")
    sent_in_cut = [k for k, t in targets.items() if t_cut_done <= t <= t_heal]
    for x in SLAVES:
        hist = [st for st in d["status"] if st["node"] == x]
        safing = next(st for st in hist if st["state"] == "safing")
        fb = {int(k): v for k, v in d["feedback"][x].items()}
        # the last target the slave got came before the cut (and the next, dt later, did not):
        # safing - cut <= safing - last receive, which is what the watchdog bounds
        ms_last = (safing["t_ns"] - fb[max(fb)]) * 1e-6
        ms = (safing["t_ns"] - t_cut) * 1e-6
        # executed although stale: a target sent while the link was down, or one that reached
        # the slave after the link came back (the backlog)
        stale_run = [k for k, t_rx in fb.items()
                     if t_rx >= t_heal or t_cut_done <= targets.get(k, 0) <= t_heal]
        last = hist[-1]
        print(f"{x}: safing {ms:.1f} ms after the cut command (it took "
              f"{(t_cut_done - t_cut) * 1e-6:.1f} ms), {ms_last:.1f} ms after its last target "
              f"(watchdog {wd_ms:.0f} ms + one step {dt_ms:.0f} ms), {safing['reason']!r}; "
              f"after the heal: {last['state']} {last['reason']!r}, executed "
              f"{last['executed']}, dropped {last['dropped']}; targets sent in the cut "
              f"{len(sent_in_cut)}, of them executed {len(stale_run)}")
        figure("link master-slaves cut 1 s (realtime)", f"{x} safing after its last target",
               ms_last)
        figure("link master-slaves cut 1 s (realtime)", f"{x} stale targets executed",
               len(stale_run), "targets")
        # within a step of the bound; beyond it only by what the slave measured the OS not
        # running it (its timed waits' oversleep, which a late watchdog states in its reason)
        over = re.search(r"overslept by up to ([0-9.]+) ms", safing["reason"])
        assert 0 < ms_last <= wd_ms + dt_ms + (float(over.group(1)) if over else 0), (
            x, ms_last, safing["reason"])
        assert "watchdog" in safing["reason"]
        assert stale_run == []  # zero stale targets executed
        assert last["state"] == "safe"
        # nothing executed that the probe did not see (seqs before the last one answered are
        # executed or late: dropped and held)
        assert last["executed"] + last["late"] == max(fb)
        assert len(fb) <= last["executed"] + last["late"]
    assert code == 2 and s["status"] == "aborted"
    assert "consecutive deadline misses" in s["abort_reason"], s["abort_reason"]
    assert t_heal > t_cut
