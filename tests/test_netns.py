"""Master and slaves on separate "machines": Linux network namespaces joined by a veth pair.

Namespace A (10.201.<n>.1) runs the master and the recorder, namespace B (10.201.<n>.2) the
two slaves; nothing runs on loopback across them. Needs root and iproute2 (``make test``
installs it).
"""

import json
import os
import shutil
import subprocess
import sys

import pytest

from recordings.mcap_io import read_messages
from rths_core.config import load_config

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None,
    reason="network namespaces need root and iproute2 (ip)")


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, text=True)


@pytest.fixture
def two_hosts():
    n = os.getpid() % 200 + 20
    a, b = f"rths_a{n}", f"rths_b{n}"
    ip_a, ip_b = f"10.201.{n}.1", f"10.201.{n}.2"
    try:
        sh("ip", "netns", "add", a)
        sh("ip", "netns", "add", b)
        sh("ip", "link", "add", f"va{n}", "type", "veth", "peer", "name", f"vb{n}")
        sh("ip", "link", "set", f"va{n}", "netns", a)
        sh("ip", "link", "set", f"vb{n}", "netns", b)
        for ns, dev, ip in ((a, f"va{n}", ip_a), (b, f"vb{n}", ip_b)):
            sh("ip", "-n", ns, "addr", "add", f"{ip}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
    except subprocess.CalledProcessError as exc:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        pytest.skip(f"cannot create network namespaces here: {exc.stderr.strip()}")
    yield (a, ip_a), (b, ip_b)
    for ns in (a, b):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_run_across_two_namespaces(two_hosts, tmp_path):
    (ns_a, ip_a), (ns_b, ip_b) = two_hosts
    eps = (f'{{master="tcp/{ip_a}:7447", recorder="tcp/{ip_a}:7450", '
           f'actuator="tcp/{ip_b}:7448", table="tcp/{ip_b}:7449"}}')
    cfg = load_config(None, ["run.duration_s=6", f"network.endpoints={eps}",
                             f"run.out_dir='{tmp_path}'"])
    cfg_path = tmp_path / "config.json"
    cfg_path.write_text(cfg.model_dump_json())
    run_id = "netns"
    # an isolated veth pair between two namespaces: plain TCP is acceptable, say so
    base = [sys.executable, "-m", "rths.cli", "node", "--insecure"]
    nodes = {
        "recorder": (ns_a, ["recorder", str(cfg_path), "--run-id", run_id, "--out",
                            str(tmp_path / "r.mcap"), "--stats", str(tmp_path / "st.json")]),
        "actuator": (ns_b, ["actuator", str(cfg_path), "--run-id", run_id, "--once"]),
        "table": (ns_b, ["table", str(cfg_path), "--run-id", run_id, "--once"]),
        "master": (ns_a, ["master", str(cfg_path), "--run-id", run_id, "--summary",
                          str(tmp_path / "s.json"), "--pace", "afap"]),
    }
    procs = {}
    logs = {}
    try:
        for role, (ns, args) in nodes.items():
            logs[role] = open(tmp_path / f"{role}.log", "w")
            procs[role] = subprocess.Popen(["ip", "netns", "exec", ns, *base, *args],
                                           stdout=logs[role], stderr=subprocess.STDOUT)
        assert procs["master"].wait(120) == 0, (tmp_path / "master.log").read_text()
        for role in ("recorder", "actuator", "table"):
            assert procs[role].wait(30) == 0, (tmp_path / f"{role}.log").read_text()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for f in logs.values():
            f.close()
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["status"] == "completed" and s["steps"] == 3000
    st = json.loads((tmp_path / "st.json").read_text())
    assert st["lost"] == 0
    n_state = sum(1 for m in read_messages(tmp_path / "r.mcap") if m.msg_type == "State")
    assert n_state == 3000
