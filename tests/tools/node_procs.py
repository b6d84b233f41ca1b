"""Start ``rths`` node processes for a test (real processes, logs in files) and read back
what they recorded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from protocol.codec import decode, to_dict
from recordings.mcap_io import read_messages

RTHS = [sys.executable, "-m", "rths.cli"]


class Procs:
    """Named child processes, each logging to ``<log_dir>/<name>.log``; ``close()`` kills what
    is left (a test that failed half-way leaves nothing behind)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.procs: dict[str, subprocess.Popen] = {}
        self._files: list = []

    def start(self, name: str, args: list[str], netns: str | None = None) -> subprocess.Popen:
        f = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115
        self._files.append(f)
        cmd = [*(["ip", "netns", "exec", netns] if netns else []), *args]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text()

    def wait(self, name: str, timeout_s: float) -> int:
        try:
            return self.procs[name].wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{name} still running after {timeout_s} s:\n"
                                 f"{self.log(name)[-3000:]}") from None

    def terminate(self, name: str, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int:
        self.procs[name].send_signal(sig)
        return self.wait(name, timeout_s)

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(5)
        for f in self._files:
            f.close()


def states(path: Path) -> list[tuple]:
    """The physics of every State in a recording (times and round trips left out)."""
    out = []
    for m in read_messages(path):
        if m.msg_type == "State":
            d = to_dict(decode(m.payload))
            out.append((d["seq"], d["disp_m"], d["vel_mps"], d["accel_mps2"], d["force_meas_n"],
                        d["force_corr_n"], d["control_n"]))
    return out


def wait_for_file(path: Path, timeout_s: float = 10.0) -> Path:
    """``path`` once it exists (a recorder writes its statistics after closing the MCAP)."""
    import time
    t_end = time.monotonic() + timeout_s
    while not Path(path).exists():
        if time.monotonic() > t_end:
            raise AssertionError(f"{path} not written within {timeout_s} s")
        time.sleep(0.1)
    time.sleep(0.1)  # written in one go, but let the writer finish
    return Path(path)
