"""Helpers of the fault tests (tests/test_fault_*.py): the four nodes of a test as real OS
processes over real Zenoh (explicit endpoints, multicast scouting off), optionally each in a
network namespace, and the master's progress lines."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from rths.orchestrate import _node_cmd, new_run_id
from rths_core.config import Config

ROLES = ("recorder", "actuator", "table", "master")
# realtime runs: the watchdog's bound is what the fault tests measure, explicit at 25 steps
REALTIME_SETS = ("run.pace='realtime'", "safety.watchdog_steps=25")


class Nodes:
    """Start recorder, slaves and master of ``cfg`` (``netns``: role -> namespace)."""

    def __init__(self, tmp: Path, cfg: Config, name: str, *, pace: str,
                 netns: dict[str, str] | None = None) -> None:
        self.tmp = tmp
        self.cfg = cfg
        self.cfg_path = tmp / "config.json"
        self.cfg_path.write_text(cfg.model_dump_json())
        self.run = new_run_id(name)
        self.mcap = tmp / "r.mcap"
        self.summary_path = tmp / "s.json"
        extra = {"recorder": ("--out", str(self.mcap), "--stats", str(tmp / "st.json")),
                 "master": ("--summary", str(self.summary_path), "--progress", "jsonl",
                            "--pace", pace)}
        self.logs = {r: open(tmp / f"{r}.log", "w") for r in ROLES}  # noqa: SIM115
        self.p: dict[str, subprocess.Popen] = {}
        for r in ROLES:
            # plain TCP on purpose (faults, not security: tests/test_security.py); in a
            # namespace an isolated veth pair
            cmd = _node_cmd(r, self.cfg_path, self.run, *extra.get(r, ()), "--insecure")
            if netns and r in netns:
                cmd = ["ip", "netns", "exec", netns[r], *cmd]
            self.p[r] = subprocess.Popen(
                cmd, stderr=self.logs[r], text=True,
                stdout=subprocess.PIPE if r == "master" else self.logs[r])

    def wait_step(self, step: int) -> None:
        """Block until the master's progress passes ``step``."""
        for line in self.p["master"].stdout:
            if json.loads(line)["step"] >= step:
                return
        pytest.fail("the run did not get there: " + self.log("master"))

    def wait_master(self, timeout_s: float = 60) -> int:
        for _ in self.p["master"].stdout:  # keep the pipe drained until the master exits
            pass
        return self.p["master"].wait(timeout_s)

    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())

    def log(self, role: str) -> str:
        return (self.tmp / f"{role}.log").read_text()

    def close(self) -> None:
        for p in self.p.values():
            if p.poll() is None:
                p.terminate()
        for p in self.p.values():
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
        for f in self.logs.values():
            f.close()
