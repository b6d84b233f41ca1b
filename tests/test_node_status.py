"""``rths status``: a node that is down gets one clear line (no Zenoh error, no traceback); a
node on mutual TLS (``network.security.tls_dir``) is asked over TLS like every node, and a
status without the config's security gets no answer from it. Real processes, real Zenoh
sessions on loopback."""

import json
import subprocess
import time

import pytest
from harness import RTHS, NodeProcs

from rths.certs import init_lab
from rths.orchestrate import free_ports

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


def status(cfg_path, node: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*RTHS, "status", node, str(cfg_path), "--timeout", "1", *extra],
                          capture_output=True, text=True, timeout=60)


def _config(tmp_path, tls_dir: str = "") -> str:
    ports = free_ports(4)
    eps = {n: f"tcp/127.0.0.1:{p}" for n, p in
           zip(("master", "actuator", "table", "recorder"), ports, strict=True)}
    data = {"network": {"endpoints": eps, "security": {"tls_dir": tls_dir}}}
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(data))
    return path


def test_a_node_that_is_down_is_named_in_one_line(tmp_path):
    r = status(_config(tmp_path), "actuator")
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("rths: actuator: no answer (down or unreachable at tcp/127.0.0.1:")
    assert "Error" not in r.stderr and "Traceback" not in r.stderr


def test_status_uses_the_config_security(tmp_path):
    certs = tmp_path / "certs"
    init_lab(certs)
    cfg = _config(tmp_path, str(certs))
    plain = tmp_path / "plain"
    plain.mkdir()
    data = json.loads(cfg.read_text())
    data["network"]["security"]["tls_dir"] = ""
    (plain / "cfg.json").write_text(json.dumps(data))
    p = NodeProcs(tmp_path)
    try:
        p.start("actuator", [*RTHS, "node", "actuator", str(cfg)])
        t_end = time.monotonic() + 60
        while True:  # the daemon's TLS listener comes up: asked until it answers
            r = status(cfg, "actuator", "--json")
            if r.returncode == 0 or time.monotonic() > t_end:
                break
            time.sleep(0.5)
        assert r.returncode == 0, r.stderr + p.log("actuator")
        ans = json.loads(r.stdout.strip().splitlines()[-1])
        assert ans["node"] == "actuator" and ans["state"] == "waiting"
        # another node's certificate works as well (any node of the config may query hellos)
        assert status(cfg, "actuator", "--as", "master").returncode == 0
        # without the config's TLS: no answer, said in one line
        r = status(plain / "cfg.json", "actuator")
        assert r.returncode == 1 and "actuator: no answer (down or unreachable at" in r.stderr
        assert "Traceback" not in r.stderr
    finally:
        p.close()
