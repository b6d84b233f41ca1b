"""``rths run`` returns promptly when its master is gone: SIGKILLed mid-test (the slaves go safe
on its lost liveliness and, one-test nodes, end), or the user's Ctrl-C during the handshake
(the summary says ``interrupted by the user``, no KeyboardInterrupt traceback). Real
processes, real Zenoh on loopback (the default secure ``rths run``)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_fault_recorder import node_pid

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


def _start(tmp_path: Path, summary: Path, pace: str = "realtime",
           duration_s: float = 60) -> subprocess.Popen:
    """A default (secure) ``rths run`` of ``duration_s`` of record in ``tmp_path``, its stderr
    piped."""
    return subprocess.Popen([sys.executable, "-m", "rths.cli", "run", "--quiet", "--no-report",
                             "--set", f"run.out_dir='{tmp_path}'",
                             "--set", f"run.duration_s={duration_s:g}",
                             "--pace", pace, "--summary", str(summary)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for(cond, timeout_s: float, what: str):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if (v := cond()):
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _master_log(tmp_path: Path) -> str:
    logs = list(tmp_path.glob("*/logs/master.log"))
    return logs[0].read_text() if logs else ""


def test_rths_run_returns_soon_after_its_master_is_killed(tmp_path, figure):
    summary = tmp_path / "s.json"
    p = _start(tmp_path, summary)
    try:
        _wait_for(lambda: "handshake ok" in _master_log(tmp_path), 90, "the handshake")
        time.sleep(1.0)  # under way
        pid = node_pid("master", str(tmp_path))
        assert pid is not None
        t0 = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        _, err = p.communicate(timeout=60)
        wall = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    logs = next(tmp_path.glob("*/logs"))
    print(f"rths run returned {wall:.2f} s after its master was SIGKILLed (loaded machine)")
    figure("master SIGKILLed under rths run", "rths run returned after", wall * 1e3, "ms")
    assert p.returncode == 2, err
    for site in ("actuator", "table"):  # safe on the lost master, then ended on their own
        log = (logs / f"{site}.log").read_text()
        assert "-> safe: master lost" in log, log
        assert "SIGTERM" not in log, log
    rec_log = (logs / "recorder.log").read_text()  # it closed its file on the master's end
    assert "master gone" in rec_log and "SIGTERM" not in rec_log, rec_log
    s = json.loads(summary.read_text())
    assert s["status"] == "aborted"
    assert s["abort_reason"].startswith("master killed by SIGKILL without a summary"), s
    assert wall < 10, wall  # was ~30 s (the node timeout); the slaves were safe in ~20 ms


def test_ctrl_c_during_the_handshake_is_an_interruption_not_a_traceback(tmp_path, figure):
    """The recorder is held (SIGSTOP) as soon as it starts, so the master waits in its
    handshake; a SIGINT to ``rths run`` then ends the test at once, said as the user's."""
    summary = tmp_path / "s.json"
    p = _start(tmp_path, summary)
    rec = None
    try:
        rec = _wait_for(lambda: node_pid("recorder", str(tmp_path)), 60, "the recorder")
        os.kill(rec, signal.SIGSTOP)
        _wait_for(lambda: "waiting for actuator" in _master_log(tmp_path), 60,
                  "the master's handshake")
        time.sleep(0.5)
        assert "handshake ok" not in _master_log(tmp_path)  # still in the handshake
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        os.kill(rec, signal.SIGCONT)
        _, err = p.communicate(timeout=60)
        wall = time.monotonic() - t0
    finally:
        if rec is not None:
            try:
                os.kill(rec, signal.SIGCONT)
            except ProcessLookupError:
                pass
        if p.poll() is None:
            p.kill()
    print(f"rths run returned {wall:.2f} s after a Ctrl-C in the handshake (loaded machine)")
    figure("Ctrl-C during the handshake", "rths run returned after", wall * 1e3, "ms")
    assert p.returncode == 2, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    master_log = _master_log(tmp_path)
    assert "Traceback" not in master_log, master_log
    s = json.loads(summary.read_text())
    assert s["status"] == "aborted" and s["steps"] == 0
    assert s["abort_reason"] == "interrupted by the user (Ctrl-C, SIGINT)", s["abort_reason"]
    assert "interrupted by the user" in err  # the printed table
    assert wall < 10, wall
