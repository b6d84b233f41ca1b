"""A second master started with the same config and run id beside a running test (real
processes, real Zenoh, the run's own TLS certificates): it is refused before it declares
anything (no hello, no liveliness token, no publisher), its summary names the running master,
and the first test goes on to ``completed`` with a confirmed recording holding one test only
(one arm, one start; every message the first master sent, nothing else)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from test_fault_recorder import node_pid
from test_fault_run_ends import _master_log, _start, _wait_for

from recordings.mcap_reader import read_messages
from rths.orchestrate import free_ports

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


def test_a_second_master_of_the_same_run_is_refused_and_changes_nothing(tmp_path):
    summary = tmp_path / "s.json"
    # 60 s of record, afap: the first test must outlast the second master's start and refusal
    # (1.6 s once; 30 s of record, about 8 s of test over the low-latency transport, ended
    # first in a clean clone's loaded parallel phase)
    p = _start(tmp_path, summary, pace="afap", duration_s=60)
    try:
        _wait_for(lambda: "handshake ok" in _master_log(tmp_path), 240, "the first test")
        log = next(tmp_path.glob("*/logs/master.log"))
        run_dir = log.parent.parent
        first_pid = node_pid("master", str(tmp_path))
        (port,) = free_ports(1)
        s2 = tmp_path / "second.json"
        t0 = time.monotonic()
        q = subprocess.run([sys.executable, "-m", "rths.cli", "node", "master",
                            str(run_dir / "config.json"), "--run-id", run_dir.name, "--once",
                            "--summary", str(s2), "--endpoint", f"master=tcp/127.0.0.1:{port}"],
                           capture_output=True, text=True, timeout=60)
        refused_after = time.monotonic() - t0
        assert p.poll() is None, "the first test ended while the second master was refused"
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    print(f"second master refused after {refused_after:.2f} s (loaded machine)")
    assert q.returncode == 2, q.stderr
    second = json.loads(s2.read_text())
    assert second["status"] == "aborted" and second["steps"] == 0
    assert second["abort_reason"].startswith(
        f"refused: another master of run {run_dir.name!r} is running (pid {first_pid} "), second
    assert "died" not in second["abort_reason"]
    assert second["refused"]["other_master"]["pid"] == first_pid
    _first_test_untouched(p, err, summary)


def _first_test_untouched(p, err: str, summary) -> None:
    """The first test completed, its recording confirmed with one test only: every message in
    the file is one its master sent (the receipt's counts), one start, then the end."""
    assert p.returncode == 0, err
    s = json.loads(summary.read_text())
    assert s["status"] == "completed", s["abort_reason"]
    assert s["dead_nodes"] == [] and s["recording"]["confirmed"] and s["recording"]["lost"] == 0
    msgs = list(read_messages(s["recording"]["path"]))
    assert len(msgs) == sum(s["recording"]["sent"].values()) == s["recording"]["messages"]
    from protocol.codec import decode
    controls = [decode(m.payload)[4] for m in msgs if m.msg_type == "Control"
                and m.topic.endswith("/master/state")]
    assert controls.count("start") == 1 and controls[-1] == "end", controls


def test_a_second_master_that_missed_the_first_is_refused_before_its_arm(tmp_path, monkeypatch):
    """A loaded machine can keep the second master's first look from finding the running one
    (its session still opening its links: 11.7 s to its refusal once in a clean clone). It
    looks again once the nodes answered its handshake, and is refused there, before any arm.
    Here its first look is made to miss; the second is the real query. The first test
    completes, its recording holding one test only."""
    from rths import nodes
    from rths_core.config import load_config

    real, calls = nodes.other_master, []

    def first_look_misses(t, run_id, *args, **kw):
        calls.append(run_id)
        return None if len(calls) == 1 else real(t, run_id, *args, **kw)

    monkeypatch.setattr(nodes, "other_master", first_look_misses)
    summary = tmp_path / "s.json"
    p = _start(tmp_path, summary, pace="afap", duration_s=60)
    try:
        _wait_for(lambda: "handshake ok" in _master_log(tmp_path), 240, "the first test")
        run_dir = next(tmp_path.glob("*/logs/master.log")).parent.parent
        first_pid = node_pid("master", str(tmp_path))
        (port,) = free_ports(1)
        cfg = load_config(str(run_dir / "config.json"), [])
        eps = {**cfg.network.endpoints, "master": f"tcp/127.0.0.1:{port}"}
        cfg = cfg.model_copy(update={"network": cfg.network.model_copy(
            update={"endpoints": eps})})
        code, second = nodes.run_master_test(cfg, run_dir.name, tmp_path / "second.json")
        assert p.poll() is None, "the first test ended while the second master was refused"
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert calls == [run_dir.name, run_dir.name]  # the missed look, then the one that found it
    assert code == 2 and second["status"] == "aborted" and second["steps"] == 0, second
    assert second["abort_reason"].startswith(
        f"refused: another master of run {run_dir.name!r} is running (pid {first_pid} "), second
    assert second["refused"]["other_master"]["pid"] == first_pid
    _first_test_untouched(p, err, summary)
