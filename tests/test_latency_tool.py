"""``rths latency``: responders and the pinging side as real processes over Zenoh on loopback."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rths.orchestrate import free_ports

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "rths.cli", "latency"]


@pytest.fixture
def responders():
    ports = free_ports(3)
    procs = [subprocess.Popen([*CLI, "--serve", "--listen", f"tcp/127.0.0.1:{p}", "--name", n],
                              cwd=ROOT, stderr=subprocess.PIPE, text=True)
             for p, n in zip(ports[:2], ("actuator", "table"), strict=True)]
    yield [f"tcp/127.0.0.1:{p}" for p in ports[:2]], ports[2]
    for p in procs:
        p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
    for p in procs:
        assert p.returncode == 0, p.stderr.read()


def ping(endpoints, *extra):
    args = [*CLI, "--json", "--rate", "200", "--duration", "2"]
    for ep in endpoints:
        args += ["--connect", ep]
    return subprocess.run([*args, *extra], cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_two_responders_answer_and_a_generous_budget_passes(responders):
    eps, _ = responders
    out = ping(eps, "--budget-ms", "1000", "--max-miss-rate", "0.05")
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads(out.stdout)
    assert r["sent"] == 400 and r["ok"] is True
    assert set(r["per_responder"]) == {"actuator", "table"}
    for s in r["per_responder"].values():
        assert s["lost"] <= 20  # both answered (nearly) every ping
        assert 0 < s["rtt_p50_ms"] < 1000
        assert abs(s["clock_offset_ms"]) < 1.0  # same machine, same clock


def test_an_impossible_budget_fails_with_exit_code_3(responders):
    eps, _ = responders
    out = ping(eps, "--budget-ms", "0.000001")
    assert out.returncode == 3
    assert json.loads(out.stdout)["ok"] is False


def test_no_responder_is_an_error(responders):
    _, free = responders
    out = ping([f"tcp/127.0.0.1:{free}"], "--duration", "0.5", "--wait", "2")
    assert out.returncode == 1
    assert json.loads(out.stdout)["reason"].startswith("0 of 1 responders answered within 2 s")
