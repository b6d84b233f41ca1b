"""The console page in a real headless browser (Debian's chromium driven by Playwright), on a
recording played back over real Zenoh on loopback: the page shows the run, its charts fill
with the decimated points, the values the browser received equal the recording at their
steps, and after the end it shows the summary, the report's figures and the recording link.
Screenshots are saved as test artefacts ($RTHS_ARTEFACTS, default runs/test-artefacts/)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rths_cli_helpers import ROOT, env

from recordings.mcap_reader import read_metadata
from recordings.streams import load_recording
from rths.orchestrate import free_ports

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]
pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason="Debian's chromium is missing (make test installs it)")


def artefacts() -> Path:
    d = Path(os.environ.get("RTHS_ARTEFACTS", ROOT / "runs" / "test-artefacts")) / "console"
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("console-browser"), "run", "elcentro20_amd",
                  "run.duration_s=8")


def start_console(source: Path, *args: str) -> tuple[subprocess.Popen, str]:
    """``rths console SOURCE ARGS`` as a process (its stderr in ``console.log`` beside
    SOURCE); returns it and the page's URL."""
    (http_port,) = free_ports(1)
    log = open(Path(source).parent / "console.log", "w")
    p = subprocess.Popen([sys.executable, "-m", "rths.cli", "console", str(source), *args,
                          "--bind", f"127.0.0.1:{http_port}"], env=env(),
                         stdout=subprocess.PIPE, stderr=log, text=True)
    line = p.stdout.readline()
    m = re.search(r"at (http://\S+)", line)
    assert m, (line, (Path(source).parent / "console.log").read_text())
    return p, m.group(1)


def browser(pw):
    return pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)


def test_console_page_in_chromium_on_a_played_back_recording(rec):
    from playwright.sync_api import sync_playwright

    run_id = read_metadata(rec)["run"]["run_id"]
    (zport,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{zport}"
    console, url = start_console(rec, "--connect", ep)
    play = None
    out = artefacts()
    try:
        with sync_playwright() as pw:
            b = browser(pw)
            # the page forbids eval (CSP); Playwright evaluates its wait predicates by eval
            page = b.new_page(viewport={"width": 1500, "height": 1900}, bypass_csp=True)
            page.goto(url)
            page.wait_for_function(
                f"document.getElementById('run-id').textContent === {run_id!r}", timeout=20000)
            assert page.inner_text("#source") == "playback"
            assert page.is_disabled("#btn-stop")  # a playback is read-only
            page.wait_for_function("document.querySelectorAll('#chart-ground canvas').length",
                                   timeout=20000)
            page.screenshot(path=str(out / "playback-before.png"), full_page=True)
            play = subprocess.Popen([sys.executable, "-m", "rths.cli", "play", str(rec),
                                     "--listen", ep, "--wait-s", "30"], env=env(),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            page.wait_for_function("window.rthsConsole.rowsReceived > 250", timeout=60000)
            assert page.inner_text("#phase").lower() == "running"
            page.screenshot(path=str(out / "playback-during.png"), full_page=True)
            page.wait_for_function(
                "document.getElementById('phase').textContent === 'completed'", timeout=60000)
            assert play.wait(30) == 0, play.stderr.read()
            page.wait_for_function("document.querySelectorAll('#figures img').length >= 3 && "
                                   "[...document.querySelectorAll('#figures img')]"
                                   ".every(i => i.complete && i.naturalWidth > 0)",
                                   timeout=120000)
            page.screenshot(path=str(out / "playback-after.png"), full_page=True)
            cols = page.evaluate("window.rthsConsole.cols")
            n_canvas = page.evaluate("document.querySelectorAll('#site-charts canvas, "
                                     "#story-charts canvas').length")
            summary = page.inner_text("#summary")
            href = page.get_attribute("#recording-href", "href")
            b.close()
    finally:
        console.terminate()
        console.wait(10)
        if play is not None:
            play.kill()
    r = load_recording(rec)
    st = r.streams["master/state"]
    n = st.seq.size
    assert len(cols["seq"]) == n // 10  # every 10th step of 500 Hz: 50 Hz in the browser
    assert n_canvas >= 12  # strip charts (uPlot) and the hysteresis loop are drawn
    seq = np.asarray(cols["seq"], dtype=np.int64)
    i = np.searchsorted(st.seq, seq)
    np.testing.assert_array_equal(np.asarray(cols["story1.drift_m"]), st.columns["disp_m[0]"][i])
    fb = r.streams["actuator/feedback"]
    np.testing.assert_array_equal(np.asarray(cols["actuator.meas_m"]),
                                  fb.columns["disp_m"][np.searchsorted(fb.seq, seq)])
    amd = r.streams["table/feedback"]
    np.testing.assert_array_equal(np.asarray(cols["table.amd_stroke_m"]),
                                  amd.columns["amd_stroke_m"][np.searchsorted(amd.seq, seq)])
    assert "completed" in summary and "peak story drift" in summary
    assert href == "/recording"
    for name in ("before", "during", "after"):
        assert (out / f"playback-{name}.png").stat().st_size > 20_000
    print(f"screenshots: {out}")
