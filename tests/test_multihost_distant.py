"""Issue 17 across four network namespaces (tests/test_multihost.py's "machines": a router,
the office with the master and the recorder, two labs each behind tests/tools/delay_proxy.py):
the delay-tolerant coupling at 5, 10, 25 and 50 ms one way per lab link, +-20 % jitter, 0.1 %
loss, in real time, against the same test on loopback in lockstep (afap); the same 25 ms link
uncompensated (the canary); a 1 s cut at 25 ms. Needs root and iproute2."""

import json
import subprocess

import pytest
from harness import (
    RTHS,
    NodeProcs,
    needs_netns,
    rerun_while_stalled,
    stalled,
    wait_for_file,
)
from test_multihost import LAB_PROCS, client, four_hosts, start_labs  # noqa: F401  (fixture)

from rths.verdict import EXIT_INVALID

pytestmark = [needs_netns, pytest.mark.timing]

FRAC, LOSS = 0.2, 0.001
BASE = ["--set", "run.duration_s=15"]  # the lead-in and the strong motion of El Centro


def link(delay_ms: float, compensation: str = "stiffness") -> list[str]:
    """The link's sizing: the fastest one way (delay - 20 %), the playout: the jitter's span,
    a tick and a margin; beyond 30 ms the stiffness estimate forgets faster (lambda 0.97:
    docs/distributed.md, "Sizing")."""
    return ["--set", 'link.coupling="delay_tolerant"',
            "--set", f"link.stiffness_forgetting={0.97 if delay_ms > 30 else 0.99}",
            "--set", f"link.default.forward_ms={delay_ms * (1 - FRAC):g}",
            "--set", f"link.default.playout_ms={2 * FRAC * delay_ms + 4:g}",
            "--set", f'link.compensation="{compensation}"',
            "--set", f"link.extrapolate={'true' if compensation != 'none' else 'false'}"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The same test on loopback, afap, with the delay-tolerant config: afap has no clock to
    run that coupling on, so it is lockstep (and says so): the reference of every delay."""
    tmp = tmp_path_factory.mktemp("ref")
    ref = subprocess.run([*RTHS, "run", *BASE, *link(25.0), "--pace", "afap", "--out",
                          str(tmp / "ref.mcap"), "--summary", str(tmp / "ref.json"),
                          "--set", f"run.out_dir='{tmp}'", "--quiet", "--no-report",
                          "--insecure"], capture_output=True, text=True, timeout=180)
    assert ref.returncode == 0, ref.stderr[-3000:]
    r = json.loads((tmp / "ref.json").read_text())
    assert r["link"]["coupling"] == "lockstep" and r["link"]["configured"] == "delay_tolerant"
    assert "realtime" in r["link"]["why"], r["link"]
    return r


# (delay one way, compensation, peak drift bound against the reference): the 5 % at
# every delay (50 ms with lambda 0.97: +2.4 and +2.7 % measured here; with 0.99 it had been
# -9.3 and +3.5 %; with 0.1 % loss 5 of 13 runs missed it, -9.0 to -18.8 %, a retransmission
# in the strong motion: docs/distributed.md, a bound still to meet there, kept as it is).
# 10 and 50 ms run in `make distant` (make test's time), 5, 25, its canary and the cut in
# make test.
CASES = [(5.0, "stiffness", 0.05),
         pytest.param(10.0, "stiffness", 0.05, marks=pytest.mark.distant),
         (25.0, "stiffness", 0.05), (25.0, "none", None),
         pytest.param(50.0, "stiffness", 0.05, marks=pytest.mark.distant)]


def _delay_tolerant_run(ns: dict, ip: dict, tmp, delay_ms: float,
                        compensation: str) -> tuple[int, dict, str]:
    """One realtime run across the four hosts: (exit code, its summary, the actuator proxy's
    last line)."""
    link_sets = link(delay_ms, compensation)
    tmp.mkdir()
    p = NodeProcs(tmp)
    try:
        router = start_labs(p, ns, ip, tmp / "rec",
                            ["--delay-ms", str(delay_ms), "--jitter-frac", str(FRAC), "--loss",
                             str(LOSS), "--seed", "1"], [*BASE, *link_sets])
        p.start("dt", [*RTHS, "node", "master", *BASE, *link_sets, *client(router),
                       "--insecure", "--run-id", "dt", "--pace", "realtime", "--summary",
                       str(tmp / "dt.json")], netns=ns["office"])
        # completed: valid (0) or judged invalid on this shared VM's timing (4: the verdict);
        # aborted (2) only by its stalls (the caller reruns it), else this fails
        code = p.wait("dt", 240)
        path = tmp / "dt.json"  # a master that died wrote none: its log says why
        s = json.loads(path.read_text()) if path.exists() else {}
        assert code in (0, EXIT_INVALID) or (code == 2 and stalled(code, s)), p.log("dt")
        wait_for_file(tmp / "rec" / "dt.stats.json")
        for name in LAB_PROCS:
            p.terminate(name, 15)
        proxy = p.log("proxy-actuator").strip().splitlines()[-1]
    finally:
        p.close()
    return code, s, proxy


@pytest.mark.parametrize("delay_ms, compensation, drift_bound", CASES)
def test_delay_tolerant_coupling_across_slow_links(four_hosts, reference, tmp_path,  # noqa: F811
                                                   delay_ms, compensation, drift_bound):
    ns, ip = four_hosts
    DELAY_MS = delay_ms
    r = reference
    # a run this machine's stalls made invalid (the verdict's timing criteria, its slaves
    # skipping seqs behind them: CI once skipped 1780 of 7500) or stopped (a site at its
    # limits behind its skips) is not the coupling's result: rerun, as a lab reruns an
    # invalid test (a clean clone's stall phase made two attempts in a row invalid, 12 % and
    # 23 % skipped); the claim is made of the last run
    def attempt(i: int) -> tuple[int, dict, str]:
        return _delay_tolerant_run(ns, ip, tmp_path / f"a{i}", delay_ms, compensation)

    # the canary (no compensation) is judged on its one run: it is meant to go off
    code, s, proxy = attempt(1) if compensation == "none" else rerun_while_stalled(attempt)
    report = {"ref_peak_drift_mm": r["peak_drift_m"] * 1e3,
              "peak_drift_mm": s["peak_drift_m"] * 1e3,
              "drift_vs_ref": s["peak_drift_m"] / r["peak_drift_m"] - 1,
              "J2": s["tracking"]["actuator"]["J2"], "ref_J2": r["tracking"]["actuator"]["J2"],
              "late_targets": s.get("late_targets"),
              "link": s["link"]["sites"]}
    print(f"multihost delay-tolerant {delay_ms:g} ms {compensation}", json.dumps(report))
    print(proxy)
    if compensation == "none":  # the canary: the same link uncompensated goes far off or stops
        assert (s["status"] == "aborted"
                or abs(s["peak_drift_m"] / r["peak_drift_m"] - 1) > 0.2), report
        return
    assert s["status"] == "completed" and s["steps"] == r["steps"], s.get("abort_reason")
    for site, fig in s["link"]["sites"].items():
        # the feedback really was a round trip through the proxies old
        assert fig["age_p50_ms"] >= DELAY_MS * (1 - FRAC) - 2, (site, fig)
        assert fig["steps_over_sizing"] == 0
    assert s["recording"]["confirmed"] and s["recording"]["lost"] == 0, s["recording"]
    assert s["link"]["sizing"] == [], s["link"]["sizing"]  # sized to the link: no hint
    assert s["peak_drift_m"] == pytest.approx(r["peak_drift_m"], rel=drift_bound)
    assert s["tracking"]["actuator"]["J2"] < 2 * r["tracking"]["actuator"]["J2"]


def test_a_1_s_cut_at_25_ms_takes_every_slave_safe(four_hosts, tmp_path):  # noqa: F811
    """Issue 17: a link cut of 1 s at 25 ms (both lab links, SIGUSR1 to their proxies): the
    master aborts naming the site and why; every slave, which the abort cannot reach, goes
    safe on its own watchdog within watchdog_steps dt of the cut; none executes a stale
    target (the ones held by the cut arrive after their execution time)."""
    import signal
    import time

    ns, ip = four_hosts
    lk = link(25.0)
    p = NodeProcs(tmp_path)
    try:
        router = start_labs(p, ns, ip, tmp_path / "rec",
                            ["--delay-ms", "25", "--jitter-frac", str(FRAC), "--loss", str(LOSS),
                             "--cut-s", "1.0"], [*BASE, *lk], ["--log-format", "json"])
        p.start("cut", [*RTHS, "node", "master", *BASE, *lk, *client(router), "--insecure",
                        "--run-id", "cut", "--pace", "realtime", "--progress", "jsonl",
                        "--summary", str(tmp_path / "cut.json")], netns=ns["office"],
                progress=True)
        p.wait_step(4000, "cut")  # 8 s in: running, in the strong motion
        t_cut = time.time_ns()
        for site in ("actuator", "table"):
            p[f"proxy-{site}"].send_signal(signal.SIGUSR1)
        assert p.wait_end("cut", 60) == 2, p.log("cut")
        for site in ("actuator", "table"):  # each reports safe (its Status, after the cut)
            t_end = time.monotonic() + 10
            while "-> safe:" not in p.log(site) and time.monotonic() < t_end:
                time.sleep(0.1)
        logs = {site: p.log(site) for site in ("actuator", "table")}
        for name in LAB_PROCS:
            p.terminate(name, 15)
    finally:
        p.close()
    s = json.loads((tmp_path / "cut.json").read_text())
    print("multihost cut 25 ms", s["abort_reason"], json.dumps(s.get("late_targets")))
    assert s["status"] == "aborted"
    assert s["abort_reason"].split(":")[0].split(" ")[0] in ("actuator", "table")
    assert "feedback" in s["abort_reason"] or "watchdog" in s["abort_reason"]
    bound_ns = 250 * 2_000_000  # safety.watchdog_steps x dt
    for site, text in logs.items():
        safing = [json.loads(x) for x in text.splitlines()
                  if x.startswith("{") and "running -> safing" in x]
        assert safing, (site, text[-2000:])
        ev = safing[0]
        assert "safing: watchdog: no" in ev["msg"], ev  # its own watchdog, not an abort
        print(f"multihost cut: {site} safing {(ev['t_ns'] - t_cut) * 1e-6:.0f} ms after the cut")
        # its last target in time ran at most its playout after the cut
        assert ev["t_ns"] - t_cut <= bound_ns + 100_000_000, (site, ev["t_ns"] - t_cut)
    # what the cut held came after its execution time: dropped as stale, never executed (a
    # slave executes a target only from its playout buffer, which refuses those)
    assert all(v > 0 for v in s["late_targets"].values()), s["late_targets"]
