"""The console's live quality panel and the Foxglove bridge's Quality channel, fed by real
``Quality`` messages (the master's integrity monitors, ``protocol.messages.Quality``) put on
``rths/<run>/master/quality`` by a real Zenoh session on loopback: the panel's state per site
turns pass -> warn -> fail (green, amber, red) as a criterion is crossed, the verdict so far
follows, the HTTP API serves it, and a Foxglove client receives the Quality messages valid
against the advertised schema."""

from __future__ import annotations

import json
import time
import urllib.request

import pytest

from protocol import keys
from protocol.codec import encode_model
from protocol.messages import Quality
from protocol.zenoh_transport import ZenohTransport
from rths.console.app import Console, Source
from rths.console.model import QUALITY_COLOURS
from rths.orchestrate import free_ports
from rths_core.config import load_config

RUN = "q1"


def _quality(seq: int, site: str, worst: int, verdict: str, crossed: str = "",
             **kw: float) -> bytes:
    d = dict(seq=seq, t_ns=seq * 2_000_000, site=site, tracking_indicator=1e-6 * seq,
             tracking_indicator_rate=1e-7, energy_error_j=0.01 * seq, energy_error_ratio=0.002,
             delay_s=0.001, j1=1e-4, j2=0.01, j3=0.02, saturations=0, misses_frac=0.0,
             held_frac=0.0, stall_max_ns=4_000_000, period_dev_max_ns=1_000_000, worst=worst,
             verdict=verdict, crossed=crossed)
    d.update(kw)
    return encode_model(Quality(**d))


def _wait(cond, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _snapshot(url: str) -> dict:
    with urllib.request.urlopen(url + "api/snapshot", timeout=5) as r:
        assert r.status == 200
        return json.loads(r.read())


def test_quality_panel_turns_colour_as_a_criterion_is_crossed():
    cfg = load_config(None)
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    with ZenohTransport([ep], []) as master, ZenohTransport([], [ep]) as ct:
        pub = master.publisher(keys.quality(RUN), block=True)
        c = Console(Source(cfg, RUN, None, [0.0, 0.002], [0.0, 0.0]), ct, RUN,
                    figures=False).start()
        try:
            _wait(pub.matching, 10, "the console's master/** subscription")
            # 1. both sites pass: green, verdict valid
            pub.put(_quality(100, "actuator", 0, "valid"))
            pub.put(_quality(100, "table", 0, "valid"))
            _wait(lambda: len(_snapshot(c.url)["quality"]["sites"]) == 2, 10, "both sites")
            q = _snapshot(c.url)["quality"]
            assert q["verdict"] == "valid" and q["state"] == "pass"
            assert {s: v["state"] for s, v in q["sites"].items()} == {"actuator": "pass",
                                                                     "table": "pass"}
            assert q["sites"]["actuator"]["colour"] == QUALITY_COLOURS["pass"]
            assert q["sites"]["actuator"]["energy_error_j"] == pytest.approx(1.0)
            # 2. the actuator crosses the delay criterion's warn: amber, questionable
            pub.put(_quality(150, "actuator", 1, "questionable", "delay", delay_s=0.012))
            _wait(lambda: _snapshot(c.url)["quality"]["sites"]["actuator"]["state"] == "warn",
                  10, "the actuator's warn")
            q = _snapshot(c.url)["quality"]
            a = q["sites"]["actuator"]
            assert a["colour"] == QUALITY_COLOURS["warn"] and a["crossed_list"] == ["delay"]
            assert a["delay_s"] == 0.012 and a["seq"] == 150
            assert q["verdict"] == "questionable" and q["colour"] == QUALITY_COLOURS["warn"]
            assert q["sites"]["table"]["state"] == "pass"  # the other site is unchanged
            # an older sample arriving late does not turn it back
            pub.put(_quality(120, "actuator", 0, "valid"))
            # 3. the table saturates: red, invalid
            pub.put(_quality(200, "table", 2, "invalid", "saturation,delay", saturations=1))
            _wait(lambda: _snapshot(c.url)["quality"]["verdict"] == "invalid", 10, "invalid")
            q = _snapshot(c.url)["quality"]
            assert q["sites"]["table"]["colour"] == QUALITY_COLOURS["fail"]
            assert q["sites"]["table"]["crossed_list"] == ["saturation", "delay"]
            assert q["sites"]["actuator"]["seq"] == 150  # the late seq 120 was not taken
            assert q["state"] == "fail"
            # each turn is an event, in order
            with urllib.request.urlopen(c.url + "api/events?since=0", timeout=5) as r:
                evs = [e for e in json.loads(r.read())["events"]
                       if e["kind"] in ("quality", "verdict")]
            assert [e["text"] for e in evs] == [
                "actuator: warn (delay) at step 150", "verdict so far: questionable",
                "table: fail (saturation, delay) at step 200", "verdict so far: invalid"]
            # the page has the panel
            with urllib.request.urlopen(c.url, timeout=5) as r:
                assert b'id="quality-sites"' in r.read()
        finally:
            c.close()


def test_a_quality_for_an_unknown_site_is_rejected_not_shown():
    from rths.console.app import layout_for
    from rths.console.model import ConsoleModel
    cfg = load_config(None)
    m = ConsoleModel(layout_for(Source(cfg, RUN, None, [0.0, 0.002], [0.0, 0.0]), RUN))
    m.ingest("master/quality", _quality(5, "actuator", 0, "valid"))  # canary
    m.ingest("master/quality", _quality(5, "rogue", 2, "invalid", "delay"))
    snap = m.snapshot()
    assert list(snap["quality"]["sites"]) == ["actuator"] and snap["rejected"] == 1
    assert snap["quality"]["verdict"] == "valid"
    # the end: the after-test summary carries the last verdict
    from protocol.codec import encode_control
    m.ingest("master/quality", _quality(9, "actuator", 1, "questionable", "energy_error"))
    m.ingest("master/state", encode_control(10, 0, "end"))
    assert m.snapshot()["summary"]["verdict"] == "questionable"


def test_foxglove_bridge_forwards_quality_with_its_schema():
    import jsonschema
    from test_console import _foxglove_client

    from rths.console.foxglove_bridge import FoxgloveBridge
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    with ZenohTransport([ep], []) as master, ZenohTransport([], [ep]) as bt:
        pub = master.publisher(keys.quality(RUN), block=True)
        b = FoxgloveBridge(bt, RUN, 0.002, port=0, sites=("actuator", "table")).start()
        try:
            _wait(pub.matching, 10, "the bridge's master/** subscription")
            import threading
            stop = threading.Event()

            def feed() -> None:  # ~10 Hz per site, as the master does
                k = 0
                while not stop.is_set():
                    k += 1
                    for site in ("actuator", "table"):
                        pub.put(_quality(50 * k, site, k % 3, "valid" if k < 3 else "invalid"))
                    stop.wait(0.1)

            th = threading.Thread(target=feed, daemon=True)
            th.start()
            try:
                chans, msgs = _foxglove_client(b.port, ("master/quality",), 15, enough=20)
            finally:
                stop.set()
                th.join(2)
        finally:
            b.close()
    topics = {c["topic"]: c for c in chans.values()}
    ch = topics[f"rths/{RUN}/master/quality"]
    assert ch["schemaName"] == "Quality" and ch["encoding"] == "json"
    assert len(msgs) >= 20, len(msgs)
    schema = json.loads(ch["schema"])
    for _, obj in msgs:
        jsonschema.validate(obj, schema)
        assert obj["t_s"] == pytest.approx(obj["seq"] * 0.002)
    assert {obj["site"] for _, obj in msgs} == {"actuator", "table"}
    assert {obj["worst"] for _, obj in msgs} == {0, 1, 2}
