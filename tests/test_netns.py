"""Master and slaves on separate "machines": Linux network namespaces joined by a veth pair.

Namespace A (10.201.<n>.1) runs the master and the recorder, namespace B (10.201.<n>.2) the
two slaves; nothing runs on loopback across them. Needs root and iproute2 (``make test``
installs it).
"""

import json

from harness import Nodes, needs_netns

from recordings.mcap_reader import read_messages
from rths_core.config import load_config

pytestmark = needs_netns


def test_run_across_two_namespaces(netns_hosts, tmp_path):
    hosts = netns_hosts("ns", "a", "b", net=201)
    (ns_a, ip_a), (ns_b, ip_b) = (hosts.ns["a"], hosts.ip["a"]), (hosts.ns["b"], hosts.ip["b"])
    eps = (f'{{master="tcp/{ip_a}:7447", recorder="tcp/{ip_a}:7450", '
           f'actuator="tcp/{ip_b}:7448", table="tcp/{ip_b}:7449"}}')
    cfg = load_config(None, ["run.duration_s=6", f"network.endpoints={eps}",
                             f"run.out_dir='{tmp_path}'"])
    # an isolated veth pair between two namespaces: plain TCP is acceptable (Nodes says so)
    n = Nodes(tmp_path, cfg, "netns", pace="afap",
              netns={"recorder": ns_a, "master": ns_a, "actuator": ns_b, "table": ns_b})
    try:
        assert n.wait_master(120) == 0, n.log("master")
        for role in ("recorder", "actuator", "table"):
            assert n.p.wait(role, 30) == 0, n.log(role)
    finally:
        n.close()
    s = n.summary()
    assert s["status"] == "completed" and s["steps"] == 3000
    st = json.loads(n.stats_path.read_text())
    assert st["lost"] == 0
    n_state = sum(1 for m in read_messages(n.mcap) if m.msg_type == "State")
    assert n_state == 3000
