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
import sys
import time
from pathlib import Path

import pytest
from harness import BackgroundRun

from protocol.codec import decode
from recordings.mcap_reader import read_messages
from recordings.recover import recover
from rths.orchestrate import run_distributed
from rths_core.config import load_config

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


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


@pytest.mark.timing
def test_killed_recorder_aborts_the_test(tmp_path, figure):
    run = BackgroundRun(cfg_for(tmp_path, "reckill"), pace="afap", quiet=True)
    try:
        run.wait_log("handshake ok")
        pid = node_pid("recorder", str(tmp_path))
        assert pid is not None, "no recorder process"
        time.sleep(1.0)  # under way
        t_kill = time.time_ns()
        os.kill(pid, signal.SIGKILL)
    finally:
        run.join(120)
    code, s = run.result()
    assert code == 2 and s["status"] == "aborted", s["abort_reason"]
    assert s["abort_reason"].startswith("recorder died (liveliness lost"), s["abort_reason"]
    assert s["exit_codes"]["recorder"] == -signal.SIGKILL
    detect_ms = (s["dead_nodes_t_ns"]["recorder"] - t_kill) * 1e-6
    seqs = state_seqs(Path(s["recording"]["path"]), tmp_path)
    print(f"recorder SIGKILLed: noticed in {detect_ms:.1f} ms, test aborted at step "
          f"{s['steps']}; recovered {len(seqs)} states (1..{max(seqs)})")
    figure("recorder SIGKILLed (afap)", "master noticed after", detect_ms)
    figure("recorder SIGKILLed (afap)", "states recovered", len(seqs), "states", worse="low")
    assert 0 < detect_ms < 100
    assert seqs == list(range(1, len(seqs) + 1)) and 0 < len(seqs) <= s["steps"]


def _tmpfs(d: Path, size: str):
    """A tmpfs of ``size`` (mount's syntax) mounted on the new folder ``d`` (root only),
    unmounted afterwards; skips where it cannot be mounted."""
    d.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


@pytest.fixture
def tiny_disk(tmp_path):
    """A 512 KiB tmpfs."""
    yield from _tmpfs(tmp_path / "tiny", "512k")


def test_full_disk_aborts_the_test(tmp_path, tiny_disk, figure):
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
    figure("disk full mid-test (512 KiB)", "states recovered", len(seqs), "states",
           worse="low")
    assert seqs == list(range(1, len(seqs) + 1)) and 0 < len(seqs) <= s["steps"] < 10000


# -- the recorder's receipt: a completed test is a complete, true record ---------------------

def _start_run(tmp: Path, name: str, *sets: str, run_id: str | None = None,
               insecure: bool = False) -> BackgroundRun:
    """run_distributed (afap, 1000 steps) in a thread."""
    cfg = load_config(None, ["run.duration_s=2", f"run.out_dir='{tmp}'", f"run.name='{name}'",
                             *sets])
    return BackgroundRun(cfg, pace="afap", quiet=True, run_id=run_id, insecure=insecure)


class _HeldRecorder:
    """The recorder of ``run`` SIGSTOPped ``after_s`` after the handshake (``with``: yields
    this; ``kill(sig)`` sends it a signal instead of the SIGCONT it gets on leaving); leaving
    also waits for the run to end."""

    def __init__(self, run: BackgroundRun, tmp: Path, after_s: float = 0.0) -> None:
        self.run, self.tmp, self.after_s = run, tmp, after_s
        self.pid: int | None = None

    def __enter__(self) -> _HeldRecorder:
        self.run.wait_log("handshake ok")
        self.pid = node_pid("recorder", str(self.tmp))
        assert self.pid is not None, "no recorder process"
        time.sleep(self.after_s)
        os.kill(self.pid, signal.SIGSTOP)
        return self

    def kill(self, sig: int) -> None:
        assert self.pid is not None
        os.kill(self.pid, sig)
        self.pid = None

    def __exit__(self, *exc) -> None:
        try:
            if self.pid is not None:
                self.kill(signal.SIGCONT)
        finally:
            self.run.join(120)


def _state_seqs(mcap: Path) -> list[int]:
    return sorted(m.sequence for m in read_messages(mcap) if m.msg_type == "State")


@pytest.mark.timing
def test_recorder_held_near_the_end_loses_nothing(tmp_path, figure):
    """The recorder stopped (SIGSTOP) for 1 s from just after the start of a 2 s afap run: the
    master finishes meanwhile (or is held by the back-pressure), waits for the receipt, and the
    test completes with every step in the file and nothing lost (sent == written)."""
    run = _start_run(tmp_path, "hold")
    with _HeldRecorder(run, tmp_path, after_s=0.2):
        time.sleep(1.0)
    code, s = run.result()
    r = s["recording"]
    print(f"recorder held 1 s: master waited {r['confirm_wait_s']:.2f} s for the receipt; "
          f"{r['messages']} messages written, lost {r['lost']}")
    assert code == 0 and s["status"] == "completed", s["abort_reason"]
    figure("recorder held 1 s near the end", "master waited for the receipt",
           r["confirm_wait_s"] * 1e3)
    figure("recorder held 1 s near the end", "messages lost", r["lost"], "messages")
    assert r["confirmed"] and r["lost"] == 0 and r["missing"] == {}
    assert r["sent"] == r["written"] and r["sent"]["master/state"] == s["steps"] + 2
    assert _state_seqs(Path(r["path"])) == list(range(1, s["steps"] + 1))
    from recordings.info import run_info
    d = run_info(r["path"])
    assert d["status"] == "completed" and d["receipt"]["missing"] == {}


def test_recorder_that_cannot_confirm_makes_the_test_incomplete(tmp_path, figure):
    """The recorder held from the start and SIGKILLed while the master waits for its receipt
    (after the end: not a dead node of the test): no confirmation, so the status is
    ``incomplete``, the exit code 2, and the summary says what is not known: every message
    sent is unconfirmed, the file's counts unknown (never ``messages 0`` beside ``lost`` = all
    sent, as it said before: a killed recorder leaves most of its file, for ``rths recover``)."""
    run = _start_run(tmp_path, "noconfirm", "recording.confirm_timeout_s=5")
    with _HeldRecorder(run, tmp_path, after_s=0.1) as rec:
        run.wait_log("waiting for the recorder")
        rec.kill(signal.SIGKILL)
    code, s = run.result()
    r = s["recording"]
    print(f"recorder killed before its receipt: {s['status']}: {s['abort_reason']}")
    assert code == 2 and s["status"] == "incomplete", s
    assert s["abort_reason"].startswith("recording incomplete: ")
    assert not r["confirmed"] and r["unconfirmed"] == r["sent"] and r["missing"] == {}
    assert r["unconfirmed"]["master/state"] >= s["steps"]  # every state, the end included
    assert r["messages"] is None and r["lost"] is None and r["written"] is None
    assert "what its file holds is unknown here" in r["error"], r["error"]
    assert "unconfirmed" in s["abort_reason"], s["abort_reason"]
    figure("recorder SIGKILLed before its receipt", "messages reported unconfirmed",
           sum(r["unconfirmed"].values()), "messages", worse="low")


def test_forged_end_on_the_state_key_closes_nothing(tmp_path, figure):
    """A foreign session publishes ``end`` on rths/<run>/master/state mid-run: the recording
    goes on and ends completed with every step; the canary: the forged end is in the file.
    The run is ``--insecure`` so that a foreign session can get in at all (by default the run's
    mutual TLS and access control keep it out): the recorder itself must not trust an end."""
    import json

    from protocol import keys
    from protocol.codec import encode_control
    from protocol.zenoh_transport import ZenohTransport

    run_id = "forge-1"
    run = _start_run(tmp_path, "forge", "run.duration_s=4", run_id=run_id, insecure=True)
    try:
        run.wait_log("handshake ok")
        cfg = json.loads(next(tmp_path.glob("*/config.json")).read_text())
        eps = cfg["network"]["endpoints"]
        with ZenohTransport([], [eps["recorder"], eps["master"]]) as z:
            pub = z.publisher(keys.state(run_id), block=True)
            # put once a subscriber's declaration reached this session (was: after a fixed
            # 0.3 s, which under the low-latency transport lost the put 1 time in 10 here:
            # the peers' links were still being set up)
            t_end = time.monotonic() + 10.0
            while not pub.matching() and time.monotonic() < t_end:
                time.sleep(0.01)
            assert pub.matching(), "no subscriber of the state key reached the forger"
            pub.put(encode_control(1, time.time_ns(), "end", "forged"))
            time.sleep(0.2)
    finally:
        run.join(120)
    code, s = run.result()
    r = s["recording"]
    assert code == 0 and s["status"] == "completed", s["abort_reason"]
    mcap = Path(r["path"])
    forged = [m for m in read_messages(mcap) if m.msg_type == "Control"
              and decode(m.payload)[5] == "forged"]
    assert len(forged) == 1  # the canary: it got through, and closed nothing
    figure("forged end on the state key", "states missing from the file",
           s["steps"] - len(_state_seqs(mcap)), "states")
    assert _state_seqs(mcap) == list(range(1, s["steps"] + 1)) and s["steps"] == 2000
    from recordings.info import run_info
    assert run_info(mcap)["status"] == "completed"


def test_two_runs_with_the_same_out_exactly_one_records(tmp_path, figure):
    """Two ``rths run --out same.mcap`` 0.5 s apart: exactly one records (whichever claims
    the file first: each spends seconds importing before it gets there), its file complete;
    the other fails with a clear error and starts no node."""
    from rths_cli_helpers import env

    out = tmp_path / "same.mcap"
    cmd = [sys.executable, "-m", "rths.cli", "run", "--no-report", "--quiet",
           "--set", "run.duration_s=4", "--set", f"run.out_dir='{tmp_path}'", "--out", str(out)]
    a = subprocess.Popen(cmd, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    time.sleep(0.5)
    t0 = time.monotonic()
    b = subprocess.run(cmd, env=env(), capture_output=True, text=True, timeout=120)
    b_s = time.monotonic() - t0
    a_out, a_err = a.communicate(timeout=120)
    codes = sorted([a.returncode, b.returncode])
    assert codes[0] == 0 and codes[1] != 0, (a_err, b.stderr)  # exactly one succeeded
    refused = b.stderr if b.returncode else a_err
    assert "same.mcap: exists; refusing to overwrite" in refused, refused
    print(f"{'second' if b.returncode else 'first'} run refused: "
          f"{refused.strip().splitlines()[-1]} (the second took {b_s:.2f} s)")
    if b.returncode:
        figure("two rths run --out same.mcap", "second refused after", b_s * 1e3)
    from recordings.info import run_info
    d = run_info(out)
    assert d["status"] == "completed" and d["steps"] == 2000
    assert _state_seqs(out) == list(range(1, 2001))


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs."""
    yield from _tmpfs(tmp_path / "small", "2m")


def test_disk_full_at_the_end_is_not_completed(tmp_path, small_disk, figure):
    """The recorder held while the master ends; the disk fills up meanwhile: the recorder
    cannot write the rest and the footer, says so in its receipt, and the test that the master
    finished is ``incomplete`` (exit 2) with the disk's error and what is missing."""
    mcap = small_disk / "r.mcap"
    cfg = load_config(None, ["run.duration_s=2", f"run.out_dir='{tmp_path}'",
                             "run.name='fullend'"])
    run = BackgroundRun(cfg, pace="afap", out=mcap, quiet=True)
    with _HeldRecorder(run, tmp_path):
        run.wait_log("waiting for the recorder")
        with open(small_disk / "filler", "wb") as f:  # fill the disk up
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError:
                pass
    code, s = run.result()
    print(f"disk full at the end: {s['status']}: {s['abort_reason']}")
    assert code == 2 and s["status"] == "incomplete", s
    assert "No space left on device" in s["abort_reason"]
    assert not s["recording"]["confirmed"] and s["recording"]["lost"] > 0
    figure("disk full at the end (receipt)", "messages reported missing",
           s["recording"]["lost"], "messages", worse="low")
