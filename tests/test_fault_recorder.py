"""Recording is part of the test (``recording.required = true``, the default): a recorder
SIGKILLed mid-run, or a disk that fills up mid-run (a 512 KiB tmpfs; 200 KiB no longer holds the
start of a self-contained recording, its attachments), aborts the test (``aborted``, exit code
2, the reason names the recorder) and leaves an MCAP that ``rths recover`` turns into a readable
file holding every state from step 1 up to the fault. Real ``run_distributed`` runs (four OS
processes over Zenoh on loopback, afap)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from protocol.codec import decode
from recordings.mcap_io import read_messages
from recordings.recover import recover
from rths.config import load_config
from rths.orchestrate import run_distributed


def state_seqs(mcap: Path, tmp: Path) -> list[int]:
    """The State seqs of a recording whose writer did not finish it, via ``recover``."""
    out = tmp / "recovered.mcap"
    recover(mcap, out)
    return [decode(m.payload)[2] for m in read_messages(out) if m.msg_type == "State"]


def node_pid(role: str, tag: str) -> int | None:
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if f"rths.cli node {role} " in cmd and tag in cmd:
            return int(d.name)
    return None


def cfg_for(tmp: Path, name: str):
    return load_config(None, ["run.duration_s=20", f"run.out_dir='{tmp}'", f"run.name='{name}'"])


def test_killed_recorder_aborts_the_test(tmp_path):
    result: dict = {}
    th = threading.Thread(target=lambda: result.update(out=run_distributed(
        cfg_for(tmp_path, "reckill"), pace="afap", quiet=True)))
    th.start()
    try:
        t_end = time.monotonic() + 60
        pid = None
        while time.monotonic() < t_end and th.is_alive():
            logs = list(tmp_path.glob("*/logs/master.log"))
            if logs and "handshake ok" in logs[0].read_text():
                pid = node_pid("recorder", str(tmp_path))
                break
            time.sleep(0.05)
        assert pid is not None, "the run did not start"
        time.sleep(1.0)  # under way
        t_kill = time.time_ns()
        os.kill(pid, signal.SIGKILL)
    finally:
        th.join(120)
    code, s = result["out"]
    assert code == 2 and s["status"] == "aborted", s["abort_reason"]
    assert s["abort_reason"].startswith("recorder died (liveliness lost"), s["abort_reason"]
    assert s["exit_codes"]["recorder"] == -signal.SIGKILL
    detect_ms = (s["dead_nodes_t_ns"]["recorder"] - t_kill) * 1e-6
    seqs = state_seqs(Path(s["recording"]["path"]), tmp_path)
    print(f"recorder SIGKILLed: noticed in {detect_ms:.1f} ms, test aborted at step "
          f"{s['steps']}; recovered {len(seqs)} states (1..{max(seqs)})")
    assert 0 < detect_ms < 100
    assert seqs == list(range(1, len(seqs) + 1)) and 0 < len(seqs) <= s["steps"]


@pytest.fixture
def tiny_disk(tmp_path):
    """A 512 KiB tmpfs (root only), unmounted afterwards."""
    d = tmp_path / "tiny"
    d.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def test_full_disk_aborts_the_test(tmp_path, tiny_disk):
    mcap = tiny_disk / "r.mcap"
    code, s = run_distributed(cfg_for(tmp_path, "full"), pace="afap", out=mcap, quiet=True)
    assert code == 2 and s["status"] == "aborted", s["abort_reason"]
    assert s["abort_reason"].startswith("recorder died (liveliness lost"), s["abort_reason"]
    assert "No space left on device" in s["abort_reason"]
    assert s["exit_codes"]["recorder"] == 1
    assert s["exit_codes"]["actuator"] == s["exit_codes"]["table"] == 2  # told to abort
    seqs = state_seqs(mcap, tmp_path)
    print(f"disk full after {mcap.stat().st_size} B: test aborted at step {s['steps']} of "
          f"10000; recovered {len(seqs)} states (1..{max(seqs)}); {s['recording']}")
    assert seqs == list(range(1, len(seqs) + 1)) and 0 < len(seqs) <= s["steps"] < 10000
