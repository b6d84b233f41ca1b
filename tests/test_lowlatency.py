"""``network.lowlatency``: Zenoh's low-latency unicast transport between the nodes (QoS off).
A real run of four OS processes over mutual TLS with it: the same physics as stepping the code
directly, a complete recording, the nodes' links reported as not checkable (Zenoh cannot list
a low-latency transport's links); and the transport really changed: the master's Zenoh
transmit thread, busy every step with the default transport (the canary), does no work."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from harness import BackgroundRun, direct_states, states

from protocol.zenoh_transport import zenoh_config
from rths_core.config import ConfigError, load_config


def _cfg(tmp: Path, name: str, lowlatency: bool, *extra: str, duration_s: str = "6.0"):
    return load_config(None, [f"run.duration_s={duration_s}", f"run.out_dir='{tmp}'",
                              f"run.name='{name}'",
                              f"network.lowlatency={'true' if lowlatency else 'false'}", *extra])


def _pid(tag: str, role: str = "master") -> int:
    for d in Path("/proc").iterdir():
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue
        if f"rths.cli node {role} " in cmd and tag in cmd:
            return int(d.name)
    raise AssertionError(f"no {role} process of {tag}")


def _tx_ticks(pid: int) -> int:
    """CPU (clock ticks, user + system) of the process's Zenoh transmit threads (``tx-N``)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            if (task / "comm").read_text().strip().rsplit("-", 1)[0] != "tx":
                continue
            f = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(f[11]) + int(f[12])
    return total


def test_a_secure_run_over_the_low_latency_transport_is_the_same_run(tmp_path):
    cfg = _cfg(tmp_path, "ll", True)
    run = BackgroundRun(cfg, pace="afap", out=tmp_path / "ll.mcap", quiet=True)
    code, s = run.result(180)
    assert code == 0 and s["status"] == "completed", s.get("abort_reason")
    assert s["recording"]["confirmed"] and s["recording"]["lost"] == 0, s["recording"]
    assert s["insecure_nodes"] == [] and s["security"].startswith("tls")  # as by default
    assert set(s["link_security"]) >= {"actuator", "table", "recorder"}, s["link_security"]
    for node, how in s["link_security"].items():
        assert "network.lowlatency" in how and "own word" in how, (node, how)
    assert states(tmp_path / "ll.mcap") == direct_states(cfg)


def test_the_low_latency_transport_has_no_transmit_thread_at_work(tmp_path):
    ticks = {}
    # the realtime runs only carry the traffic: their timing is not judged (nor stopped by a
    # loaded machine's misses; this runs beside other tests)
    loose = ("timing.max_consecutive_misses=100000", "safety.watchdog_steps=100000")
    for low in (False, True):
        name = f"tx{int(low)}"
        run = BackgroundRun(_cfg(tmp_path / name, name, low, *loose, duration_s="11.0"),
                            pace="realtime", quiet=True)
        run.wait_log("handshake ok")
        pid = _pid(str(tmp_path / name))
        time.sleep(1.0)  # under way
        t0 = _tx_ticks(pid)
        time.sleep(4.0)  # 2,000 steps at 500 Hz
        ticks[low] = _tx_ticks(pid) - t0
        code, s = run.result(180)
        assert s["status"] == "completed", s.get("abort_reason")
        assert s["recording"]["bundle_steps"] == 1  # realtime: the recorder's Bundle per step
    print(f"Zenoh tx threads over 4 s at 500 Hz (clock ticks): {ticks}")
    # the default transport's transmit thread sends every put (canary); the low-latency one's
    # puts go out from the publishing thread
    assert ticks[False] >= 5 and ticks[True] <= 1, ticks


def test_the_option_sets_zenohs_low_latency_transport_with_qos_off():
    conf = zenoh_config(["tcp/127.0.0.1:0"], [], lowlatency=True)
    assert conf.get_json("transport/unicast/lowlatency") == "true"
    assert conf.get_json("transport/unicast/qos/enabled") == "false"
    default = zenoh_config(["tcp/127.0.0.1:0"], [])
    assert default.get_json("transport/unicast/lowlatency") == "false"
    with pytest.raises(ConfigError):
        load_config(None, ["network.lowlatency='fast'"])


def test_a_zenoh_config_file_asking_for_it_is_honoured_without_a_crash(tmp_path, monkeypatch):
    """A user's ``$ZENOH_CONFIG`` that sets the low-latency transport: the session knows it
    from the config it opened, so the master's link check says it cannot tell rather than
    asking Zenoh for the links (which panics under it)."""
    from protocol.zenoh_transport import ZenohTransport
    from rths.orchestrate import free_ports

    f = tmp_path / "zenoh.json5"
    f.write_text("{ transport: { unicast: { lowlatency: true, qos: { enabled: false } } } }")
    monkeypatch.setenv("ZENOH_CONFIG", str(f))
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    with ZenohTransport([ep], []) as a, ZenohTransport([], [ep]) as b:
        assert a.lowlatency and b.lowlatency  # from the file, no argument given
        zid = str(b.session.info.zid())
        assert a.link_to(zid) is None
    monkeypatch.delenv("ZENOH_CONFIG")
    with ZenohTransport([ep], []) as c:  # without the file: the default transport, listed
        assert not c.lowlatency and c.link_to("0") is None
