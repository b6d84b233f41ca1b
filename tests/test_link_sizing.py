"""The delay-tolerant coupling's sizing proposed from the measured link: closed forms of
``propose_sizing``, and real round trips on real Zenoh sessions (a site whose hello takes
30 ms) giving a proposal that flags the 1 ms / 4 ms sizing that aborted a fault-free run."""

from __future__ import annotations

import time

import pytest

from protocol.zenoh_transport import ZenohTransport
from rths.orchestrate import free_ports
from rths_core.config import ConfigError, load_config
from rths_core.numerics.link import propose_sizing
from rths_master.link_probe import measure_rtt, sizing_report


def test_propose_sizing_closed_forms():
    # a constant 80 ms round trip: forward 40 ms, playout = no jitter + 2 steps
    assert propose_sizing([0.080] * 10, 0.002) == {"forward_ms": 40.0, "playout_ms": 4.0}
    # jitter 10 ms at the top: + 10 ms
    assert propose_sizing([0.080, 0.081, 0.090], 0.002, quantile=1.0) == {
        "forward_ms": 40.0, "playout_ms": 14.0}
    # nearest-rank quantile: the 0.5 quantile of 1..4 ms is the 2nd sample
    assert propose_sizing([0.004, 0.001, 0.003, 0.002], 0.001, quantile=0.5,
                          margin_steps=0) == {"forward_ms": 0.5, "playout_ms": 1.0}
    # at least one step, whatever the link
    assert propose_sizing([1e-5], 0.01, margin_steps=0)["playout_ms"] == 10.0
    for bad in ([], [float("nan")]):
        with pytest.raises(ValueError):
            propose_sizing(bad, 0.002)
    with pytest.raises(ValueError):
        propose_sizing([0.01], 0.0)


def test_the_coupling_alone_is_refused_with_a_way_to_size_it():
    with pytest.raises(ConfigError, match="playout_ms=6"):
        load_config(None, ["link.coupling='delay_tolerant'"])


def test_measured_link_flags_an_undersized_sizing_with_the_set_that_fixes_it():
    ep, ep2 = (f"tcp/127.0.0.1:{p}" for p in free_ports(2))
    cfg = load_config(None, ["link.coupling='delay_tolerant'", "link.default.forward_ms=1",
                             "link.default.playout_ms=4", "run.pace='realtime'"])

    def slow_hello() -> bytes:
        time.sleep(0.030)  # a 30 ms round trip
        return b"hello"

    with ZenohTransport([ep], []) as site, ZenohTransport([ep2], []) as fast, \
            ZenohTransport([], [ep, ep2]) as master:
        site.serve("rths/r1/actuator/hello", slow_hello)
        fast.serve("rths/r1/table/hello", lambda: b"hello")  # a fast one: the canary
        t_end = time.monotonic() + 20
        while len(master.query("rths/r1/*/hello", 1.0)) < 2 and time.monotonic() < t_end:
            time.sleep(0.1)
        rtt = measure_rtt(master, "r1", ["actuator", "table"], n=8)
    assert len(rtt["actuator"]) == 8 and len(rtt["table"]) == 8
    assert min(rtt["actuator"]) >= 0.030 and min(rtt["table"]) < 0.030
    rep = sizing_report(cfg, rtt)
    a = rep["actuator"]
    assert a["proposed"]["forward_ms"] >= 15.0 and a["configured"]["forward_ms"] == 1.0
    assert "forward_ms >= " in a["hint"] and "--set link.default.forward_ms=" in a["hint"]
    assert f"--set link.default.playout_ms={a['proposed']['playout_ms']:g}" in a["hint"]
