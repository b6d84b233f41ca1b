"""The issue's "Done when", end to end on a live emulated run: a real headless chromium drives
the console of a master started with ``--wait-for-operator`` (one-shot slave and recorder
nodes, real Zenoh on loopback): every node ready, Arm, Start, the charts update with the
recording's values, STOP ends the run ``aborted`` with the operator's name, every slave
``safe``, the recording readable. A second test hangs the master (SIGSTOP) first: STOP still
takes every slave safe, directly, long before any watchdog would."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rths_cli_helpers import PAPER, env
from test_console_browser import CHROMIUM, artefacts, browser, start_console

from recordings.streams import load_recording
from rths.orchestrate import free_ports

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason="Debian's chromium is missing (make test installs it)")
WHO = "Ann Operator"


class Lab:
    """A master waiting for the operator, one-shot site and recorder nodes, plain TCP on
    loopback (security is tested elsewhere), each a process with its log in ``tmp``."""

    def __init__(self, tmp: Path, run_id: str, pace: str, *sets: str) -> None:
        self.tmp, self.run_id = tmp, run_id
        ports = free_ports(4)
        eps = dict(zip(("master", "actuator", "table", "recorder"), ports, strict=True))
        self.cfg = tmp / "lab.toml"
        self.cfg.write_text((PAPER / "elcentro20_amd.toml").read_text() + "\n[network.endpoints]\n"
                            + "".join(f'{n} = "tcp/127.0.0.1:{p}"\n' for n, p in eps.items()))
        self.sets = [a for s in ("run.duration_s=30", *sets) for a in ("--set", s)]
        self.mcap = tmp / "live.mcap"
        self.summary = tmp / "summary.json"
        self.procs: dict[str, subprocess.Popen] = {}
        common = ["--run-id", run_id, "--insecure", *self.sets]
        for site in ("actuator", "table"):
            self._start(site, "node", site, str(self.cfg), "--once", *common)
        self._start("recorder", "node", "recorder", str(self.cfg), "--once", "--out",
                    str(self.mcap), *common)
        self._start("master", "master", str(self.cfg), "--pace", pace, "--summary",
                    str(self.summary), "--wait-for-operator", *common)

    def _start(self, name: str, *args: str) -> None:
        log = open(self.tmp / f"{name}.log", "w")
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "rths.cli", *args],
                                            env=env(), stdout=log, stderr=subprocess.STDOUT)

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.kill()
            p.wait(10)


def _ready(page, timeout_ms=60000) -> None:
    """Every node row alive with a matching config hash, the slaves waiting or armed."""
    page.wait_for_function(
        "[...document.querySelectorAll('#nodes tbody tr[data-node]')]"
        ".filter(r => r.dataset.ready === '1').length === 4", timeout=timeout_ms)


def _click_stop(page) -> None:
    page.click("#btn-stop")
    page.fill("#stop-reason", "hydraulic oil leak")
    page.click("#btn-stop-confirm")


def _node_state(page, node: str) -> str:
    return page.inner_text(f"#nodes tr[data-node='{node}'] td.state").split(" ")[0]


def test_console_arms_starts_and_stops_a_live_run_in_chromium(tmp_path):
    from playwright.sync_api import sync_playwright

    lab = Lab(tmp_path, "live1", "realtime")
    out = artefacts()
    console = None
    try:
        console, url = start_console(lab.cfg, "--run-id", "live1", "--insecure", *lab.sets)
        with sync_playwright() as pw:
            b = browser(pw)
            page = b.new_page(viewport={"width": 1500, "height": 1900}, bypass_csp=True)
            page.goto(url)
            _ready(page)
            assert page.inner_text("#phase").lower() == "waiting"
            assert not page.is_disabled("#btn-arm") and page.is_disabled("#btn-start")
            page.wait_for_function("document.getElementById('disk').textContent"
                                   ".includes('free disk at the recorder')", timeout=20000)
            assert str(lab.mcap) in page.inner_text("#disk")
            page.screenshot(path=str(out / "live-before.png"), full_page=True)
            page.fill("#who", WHO)
            page.click("#btn-arm")
            page.wait_for_function("document.getElementById('phase').textContent === 'armed'",
                                   timeout=20000)
            for s in ("actuator", "table"):
                assert _node_state(page, s) == "armed"
            page.click("#btn-start")
            page.wait_for_function("window.rthsConsole.rowsReceived > 300", timeout=60000)
            assert page.inner_text("#phase").lower() == "running"
            page.screenshot(path=str(out / "live-during.png"), full_page=True)
            t_click = time.monotonic()
            _click_stop(page)
            page.wait_for_function("document.getElementById('phase').textContent === 'aborted'",
                                   timeout=20000)
            page.wait_for_function(
                "['actuator', 'table'].every(n => document.querySelector("
                "`#nodes tr[data-node='${n}'] td.state`).textContent.startsWith('safe'))",
                timeout=20000)
            stop_s = time.monotonic() - t_click
            assert lab.procs["master"].wait(60) == 2, lab.log("master")
            page.wait_for_function("document.querySelectorAll('#figures img').length >= 3",
                                   timeout=120000)
            page.screenshot(path=str(out / "live-after.png"), full_page=True)
            summary_text = page.inner_text("#summary")
            cols = page.evaluate("window.rthsConsole.cols")
            b.close()
        for s in ("actuator", "table", "recorder"):  # each one-shot node ends (2: aborted)
            assert lab.procs[s].wait(60) in (0, 2), lab.log(s)
    finally:
        if console is not None:
            console.terminate()
            console.wait(10)
        lab.close()
    s = json.loads(lab.summary.read_text())
    assert s["status"] == "aborted"
    assert re.match(rf"operator stop by {WHO} at \S+ \(browser 127\.0\.0\.1\): hydraulic oil "
                    r"leak", s["abort_reason"]), s["abort_reason"]
    assert "operator stop" in summary_text and WHO in summary_text
    info = subprocess.run([sys.executable, "-m", "rths.cli", "info", str(lab.mcap), "--json"],
                          env=env(), capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    d = json.loads(info.stdout)
    assert d["status"] == "aborted" and WHO in d["abort_reason"]
    # the points the browser received are the recording's values at their steps
    r = load_recording(lab.mcap)
    st = r.streams["master/state"]
    seq = np.asarray(cols["seq"], dtype=np.int64)
    assert seq.size > 300 and np.all(np.diff(seq) == 10)
    np.testing.assert_array_equal(np.asarray(cols["story1.drift_m"]),
                                  st.columns["disp_m[0]"][np.searchsorted(st.seq, seq)])
    fb = r.streams["actuator/feedback"]
    meas = np.asarray([np.nan if v is None else v for v in cols["actuator.meas_m"]])
    ok = ~np.isnan(meas)  # a step whose feedback missed its deadline has no point
    assert ok.mean() > 0.5 and np.isin(seq[ok], fb.seq).all()
    np.testing.assert_array_equal(meas[ok], fb.columns["disp_m"][np.searchsorted(fb.seq,
                                                                                 seq[ok])])
    print(f"STOP to every slave safe in the page: {stop_s:.2f} s; screenshots {out}")


def test_stop_takes_every_slave_safe_when_the_master_hangs(tmp_path):
    """afap with a 120 s silence timeout: a hung master (SIGSTOP: its liveliness stays, as a
    hung process's would until Zenoh's lease runs out) leaves the slaves waiting for targets;
    the console's STOP reaches each supervisor directly and each ramps to safe at once."""
    from playwright.sync_api import sync_playwright

    lab = Lab(tmp_path, "hang1", "afap", "timing.afap_timeout_s=120")
    console = None
    try:
        console, url = start_console(lab.cfg, "--run-id", "hang1", "--insecure", *lab.sets)
        with sync_playwright() as pw:
            b = browser(pw)
            page = b.new_page(viewport={"width": 1500, "height": 1200}, bypass_csp=True)
            page.goto(url)
            _ready(page)
            page.fill("#who", WHO)
            page.click("#btn-arm")
            page.wait_for_function("document.getElementById('phase').textContent === 'armed'",
                                   timeout=20000)
            page.click("#btn-start")
            page.wait_for_function("window.rthsConsole.rowsReceived > 100", timeout=60000)
            os.kill(lab.procs["master"].pid, signal.SIGSTOP)  # the master hangs
            time.sleep(0.5)
            for s in ("actuator", "table"):
                assert _node_state(page, s) == "running"  # nobody else sent them safe
            t_click = time.monotonic()
            _click_stop(page)
            page.wait_for_function(
                "['actuator', 'table'].every(n => document.querySelector("
                "`#nodes tr[data-node='${n}'] td.state`).textContent.startsWith('safe'))",
                timeout=20000)
            stop_s = time.monotonic() - t_click
            reasons = {s: page.inner_text(f"#nodes tr[data-node='{s}'] td.state")
                       for s in ("actuator", "table")}
            b.close()
    finally:
        if console is not None:
            console.terminate()
            console.wait(10)
        lab.close()
    assert stop_s < 5.0, stop_s  # not the 120 s silence timeout nor Zenoh's 10 s lease
    for s, text in reasons.items():
        assert f"operator stop by {WHO}" in text, (s, text)
    for s in ("actuator", "table"):
        assert "operator stop" in lab.log(s), lab.log(s)
