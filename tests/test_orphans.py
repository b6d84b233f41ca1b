"""``rths run`` never leaves a child behind: a failed start is reported at once (exit 1, a clear
message, no traceback) before any node starts, and a killed ``rths run`` takes its nodes with
it (PR_SET_PDEATHSIG). Children are found by scanning /proc (no psutil)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


def nodes_of(tag: str) -> list[int]:
    """pids of live processes whose command line mentions ``tag`` (our run's config path)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if tag in cmd and "rths.cli node" in cmd and state != "Z":
            out.append(int(d.name))
    return out


def rths_run(tmp_path, *args: str, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rths.cli", "run", "--quiet", "--no-report",
                           "--set", f"run.out_dir='{tmp_path}'", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(("args", "message"), [
    (["--set", "ground_motion.record='no_such_record'"], "no_such_record"),
    (["--set", "run.dt_s=1e-6"], "run.dt_s too small"),
    # too long a step for the emulated AMD's stopper contact: what to change, no traceback
    (["--set", "run.dt_s=0.2"], "run.dt_s = 0.2 s is too long for the emulated AMD of site "
                                "'table'"),
    (["--set", "structure.mass_kg=inf"], "finite number"),
    (["--out", "/proc/rths.mcap"], "/proc/rths.mcap"),
    (["--summary", "/proc/summary.json"], "/proc/summary.json"),
])
def test_failed_start_is_reported_at_once_and_leaves_no_child(tmp_path, args, message):
    t0 = time.monotonic()
    r = rths_run(tmp_path, *args)
    wall = time.monotonic() - t0
    assert r.returncode == 1, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert wall < 15  # not after a 30 s handshake timeout or the whole test
    assert not list(tmp_path.glob("*/logs/*.log"))  # no node was started
    assert nodes_of(str(tmp_path)) == []


def test_killed_rths_run_takes_its_nodes_with_it(tmp_path):
    p = subprocess.Popen([sys.executable, "-m", "rths.cli", "run", "--quiet", "--no-report",
                          "--set", f"run.out_dir='{tmp_path}'", "--set", "run.duration_s=60",
                          "--pace", "realtime"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 60
        while len(nodes_of(str(tmp_path))) < 4 and time.monotonic() < t_end:
            time.sleep(0.2)
        time.sleep(2.0)  # under way
        assert len(nodes_of(str(tmp_path))) == 4
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        t_end = time.monotonic() + 30
        while nodes_of(str(tmp_path)) and time.monotonic() < t_end:
            time.sleep(0.2)
        left = nodes_of(str(tmp_path))
        assert left == [], left
    finally:
        for pid in nodes_of(str(tmp_path)):
            os.kill(pid, signal.SIGKILL)


def _sigint_ignored() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("inherited", ["default", "ignored"])
def test_ctrl_c_is_recorded_as_ctrl_c(tmp_path, inherited):
    """Ctrl-C reaches ``rths run`` only (its nodes are in their own process group): the master
    is told SIGINT, and the summary says the user interrupted the test (not SIGTERM). Also
    when ``rths run`` was started with SIGINT ignored, as a shell without job control starts
    a background command (a script's ``rths run ... &``, a CI step): before, Python then
    installed no handler, and the 60 s test ran to its end through the SIGINT."""
    summary = tmp_path / "s.json"
    p = subprocess.Popen([sys.executable, "-m", "rths.cli", "run", "--quiet", "--no-report",
                          "--set", f"run.out_dir='{tmp_path}'", "--set", "run.duration_s=60",
                          "--pace", "realtime", "--summary", str(summary)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_sigint_ignored if inherited == "ignored" else None)
    try:
        t_end = time.monotonic() + 60
        while len(nodes_of(str(tmp_path))) < 4 and time.monotonic() < t_end:
            time.sleep(0.2)
        log = next(tmp_path.glob("*/logs/master.log"))
        while "handshake ok" not in log.read_text() and time.monotonic() < t_end:
            time.sleep(0.2)  # the test is under way (canary: the master's own log)
        assert "handshake ok" in log.read_text()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 2, err
    import json
    s = json.loads(summary.read_text())
    assert s["status"] == "aborted"
    assert s["abort_reason"] == "interrupted by the user (Ctrl-C, SIGINT)", s["abort_reason"]
