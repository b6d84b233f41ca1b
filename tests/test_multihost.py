"""Two labs and an office on separate "machines", joined by a Zenoh router.

Four network namespaces on a bridge (in the router's namespace): the router, the office
(master + recorder daemon), lab A (actuator daemon) and lab B (table daemon). Every node runs
in client mode; each lab reaches the router through ``tests/tools/delay_proxy.py`` in its own
namespace, which adds 0.25 ms +- 0.05 ms one way (this kernel has no netem). Two tests against
the same daemons: an afap run whose states are bit-identical to a loopback ``rths run``, and
a 10 s realtime run whose latency report shows the injected delay, both at a 4 ms step (see
``DT_S``). Needs root and iproute2.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from harness import (
    RTHS,
    NodeProcs,
    needs_netns,
    rerun_while_stalled,
    stalled,
    states,
    wait_for_file,
)

from rths.verdict import EXIT_INVALID

pytestmark = needs_netns

PROXY = str(Path(__file__).parent / "tools" / "delay_proxy.py")
# one way per lab link (a campus link)
DELAY_MS, JITTER_MS = 0.25, 0.05
# the step: 4 ms, the budget 3.4 ms. Through the router and the proxies the round trip is
# p50 1.8-2.0 ms here (1.73 ms in a run at 2 ms with the proxy's old overshoot): at the paper's
# 2 ms its 1.7 ms budget was missed by 89 % of the steps in a run that completed (invalid),
# and a CI run's three attempts all aborted on 250 consecutive misses. Such a path needs a
# longer step, as docs/architecture.md ("Routers") says; the afap identity holds at any step
DT_S = 0.004
STEPS = round(10 / DT_S)
BASE = ["--set", "run.duration_s=10", "--set", f"run.dt_s={DT_S}"]  # default safety settings


@pytest.fixture
def four_hosts(netns_hosts):
    """The router's namespace holds the bridge; the office and both labs hang on it."""
    hosts = netns_hosts("mh", "router", "office", "laba", "labb", net=203)
    return hosts.ns, hosts.ip


def client(connect: str) -> list[str]:
    return ["--set", 'network.mode="client"', "--set", f'network.connect=["{connect}"]']


# what start_labs starts besides the master: terminated by name at a test's end
LAB_PROCS = ("actuator", "table", "recorder", "router", "proxy-actuator", "proxy-table")


def start_labs(p: NodeProcs, ns: dict, ip: dict, out_dir: Path, proxy: list[str],
               node: list[str], site_extra: list[str] = ()) -> str:
    """The router, each lab's delay proxy (``proxy``: its delay options) and site daemon, and
    the office's recorder daemon (writing to ``out_dir``), all client mode with ``node``'s
    options (``site_extra``: the sites' only); returns the router's endpoint."""
    router = f"tcp/{ip['router']}:7447"
    p.start("router", [*RTHS, "router", "--listen", router, "--insecure"], netns=ns["router"])
    for lab, site in (("laba", "actuator"), ("labb", "table")):
        p.start(f"proxy-{site}", [sys.executable, PROXY, "--listen", "127.0.0.1:7447",
                                  "--to", f"{ip['router']}:7447", *proxy], netns=ns[lab])
        p.start(site, [*RTHS, "node", site, *node, *client("tcp/127.0.0.1:7447"),
                       "--insecure", *site_extra], netns=ns[lab])
    p.start("recorder", [*RTHS, "node", "recorder", *node, *client(router), "--insecure",
                         "--out-dir", str(out_dir)], netns=ns["office"])
    return router


def test_two_labs_through_a_router_with_delay(four_hosts, tmp_path):
    ns, ip = four_hosts
    # the reference: the same test on loopback, peer mode, one machine
    ref = subprocess.run([*RTHS, "run", *BASE, "--pace", "afap", "--out",
                          str(tmp_path / "ref.mcap"), "--summary", str(tmp_path / "ref.json"),
                          "--set", f"run.out_dir='{tmp_path}'", "--quiet", "--no-report"],
                         capture_output=True, text=True, timeout=120)
    assert ref.returncode == 0, ref.stderr[-3000:]
    p = NodeProcs(tmp_path)
    try:
        router = start_labs(p, ns, ip, tmp_path / "rec",
                            ["--delay-ms", str(DELAY_MS), "--jitter-ms", str(JITTER_MS)], BASE)
        summaries = {}

        def master_run(run: str, pace: str, ok) -> tuple[int, dict]:
            """The master of ``run``; ``ok(code, summary)`` before the recorder's stats."""
            p.start(run, [*RTHS, "node", "master", *BASE, *client(router), "--insecure",
                          "--run-id", run,
                          "--pace", pace, "--summary", str(tmp_path / f"{run}.json")],
                    netns=ns["office"])
            code = p.wait(run, 90)
            path = tmp_path / f"{run}.json"  # a master that died wrote none: its log says why
            sm = json.loads(path.read_text()) if path.exists() else {}
            assert ok(code, sm), p.log(run)
            wait_for_file(tmp_path / "rec" / f"{run}.stats.json")
            return code, sm

        # afap valid (0)
        _, summaries["mh-afap"] = master_run("mh-afap", "afap", lambda code, sm: code == 0)

        def realtime(i: int) -> tuple[int, dict]:
            # across the namespaces it may be judged invalid (4), or be stopped by the
            # stalls (2, rerun)
            return master_run("mh-rt" if i == 1 else f"mh-rt{i}", "realtime", lambda code, sm:
                              code in (0, EXIT_INVALID) or (code == 2 and stalled(code, sm)))

        # the realtime run behind this VM's stalls (a clean clone's: 250 consecutive misses,
        # 75 % missed) is rerun, under the same daemons, as a lab reruns an invalid test; a
        # completed one is judged as it is
        _, summaries["mh-rt"] = rerun_while_stalled(
            realtime, judge=lambda code, sm: stalled(code, sm) if code == 2 else None)
        for name in LAB_PROCS:
            assert p.terminate(name, 15) == 0, p.log(name)
    finally:
        p.close()
    # afap across the "labs": bit-identical to loopback
    ref_states = states(tmp_path / "ref.mcap")
    assert len(ref_states) == STEPS
    assert states(tmp_path / "rec" / "mh-afap.mcap") == ref_states
    # realtime: completes, and the one-way estimates carry the proxies' delay
    s = summaries["mh-rt"]
    assert s["status"] == "completed" and s["steps"] == STEPS, s.get("abort_reason")
    direct = json.loads((tmp_path / "ref.json").read_text())["latency"]["per_slave"]
    report = {"loopback_afap": {k: {m: round(direct[k][m], 3) for m in (
        "rtt_p50_ms", "one_way_up_p50_ms")} for k in direct}}
    for site in ("actuator", "table"):
        per = s["latency"]["per_slave"][site]
        report[site] = {k: round(per[k], 3) for k in ("rtt_p50_ms", "rtt_p99_ms",
                                                      "one_way_up_p50_ms",
                                                      "one_way_down_p50_ms")}
        base = direct[site]
        assert per["one_way_up_p50_ms"] > base["one_way_up_p50_ms"] + 0.8 * DELAY_MS, per
        assert per["one_way_down_p50_ms"] > base["one_way_down_p50_ms"] + 0.8 * DELAY_MS, per
        assert per["rtt_p50_ms"] > base["rtt_p50_ms"] + 2 * 0.8 * DELAY_MS, per
    print("multihost latency", json.dumps(report))
    print(p.log("proxy-actuator").strip().splitlines()[-1])
