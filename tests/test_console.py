"""rths console and the Foxglove bridge on a real recording: the model's decimated rows equal
the recording at their steps, the web API's security rules, a real Zenoh playback reaching the
console (ring subscriptions, no hot streams of a live run), and a Foxglove WebSocket client
receiving State and Feedback that validate against the advertised schemas."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from rths_cli_helpers import env

from protocol import keys
from protocol.codec import decode, encode_model
from protocol.messages import FLAG_LIMIT_SWITCH, Feedback, Operator
from protocol.zenoh_transport import ZenohTransport
from recordings.mcap_reader import read_messages
from recordings.streams import load_recording
from rths.console.app import Console, load_source
from rths.console.attach import Attachment
from rths.console.model import ConsoleModel
from rths.console.server import ConsoleSecurityError, ConsoleServer, check_bind
from rths.orchestrate import free_ports


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("console"), "run", "elcentro20_amd")


def _wait(cond, timeout_s, what):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _check_rows_against_recording(model: ConsoleModel, rec_path) -> int:
    """Every chart row equals the recording at its seq; returns the rows checked."""
    r = load_recording(rec_path)
    st = r.streams["master/state"]
    idx = {int(s): i for i, s in enumerate(st.seq)}
    cols = model.columns
    n = 0
    for row in model.rows:
        d = dict(zip(cols, row, strict=True))
        i = idx[int(d["seq"])]
        assert d["t_s"] == pytest.approx(d["seq"] * r.dt_s)
        assert d["story1.drift_m"] == st.columns["disp_m[0]"][i]
        assert d["actuator.force_raw_n"] == st.columns["force_meas_n[0]"][i]
        assert d["actuator.force_corr_n"] == st.columns["force_corr_n[0]"][i]
        fb = r.streams["actuator/feedback"]
        j = int(np.searchsorted(fb.seq, d["seq"]))
        assert d["actuator.meas_m"] == fb.columns["disp_m"][j]
        tg = r.streams["actuator/target"]
        k = int(np.searchsorted(tg.seq, d["seq"]))
        assert d["actuator.target_m"] == tg.columns["disp_m"][k]
        assert d["table.amd_stroke_m"] == r.streams["table/feedback"].columns["amd_stroke_m"][
            int(np.searchsorted(r.streams["table/feedback"].seq, d["seq"]))]
        n += 1
    return n


def test_model_decimates_on_the_server_and_rows_equal_the_recording(rec):
    src = load_source(rec)
    from rths.console.app import layout_for
    model = ConsoleModel(layout_for(src, src.run_id), chart_hz=50.0)
    msgs = list(read_messages(rec))
    for m in msgs:
        model.ingest(m.topic.split("/", 2)[2], m.payload)
    steps = sum(1 for m in msgs if m.msg_type == "State")
    assert model.every == 10  # 500 Hz -> 50 Hz
    assert len(model.rows) == steps // 10  # the browser gets a tenth of the steps
    assert _check_rows_against_recording(model, rec) == len(model.rows)
    assert model.phase == "completed" and model.summary["status"] == "completed"
    assert model.summary["steps"] == steps
    assert model.summary["latency"]["actuator"]["p50_ms"] > 0
    # a limit flag becomes an event at once, not at the next chart row
    fb = Feedback(seq=steps + 1, t_rx_ns=0, t_tx_ns=0, disp_m=0, vel_mps=0, accel_mps2=0,
                  force_n=0, cmd_m=0, ctrl_p=0, ctrl_i=0, ctrl_d=0, ctrl_ff=0,
                  amd_stroke_m=0.396, amd_vel_mps=0, flags=FLAG_LIMIT_SWITCH)
    model.ingest("table/feedback", encode_model(fb))
    ev = model.events[-1]
    assert ev["kind"] == "limit" and ev["site"] == "table" and ev["flags"] == ["AMD limit sensor"]
    assert model.snapshot()["limit_flags"] == {"table": ["AMD limit sensor"]}
    model.ingest("x/feedback", b"\x01garbage")
    assert model.rejected == 1


def _get(url, headers=None):
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


def _post(url, body, headers=None):
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *a, **k):
        return None


def test_web_page_binds_loopback_elsewhere_needs_a_token_and_posts_need_the_header(rec):
    src = load_source(rec)
    from rths.console.app import layout_for
    model = ConsoleModel(layout_for(src, src.run_id))
    with pytest.raises(ConsoleSecurityError, match="needs --token"):
        check_bind("0.0.0.0", "", tls=False)
    with pytest.raises(ConsoleSecurityError, match="16 characters"):
        check_bind("127.0.0.1", "short", tls=False)
    check_bind("0.0.0.0", "", tls=True)
    check_bind("::1", "", tls=False)
    calls = []
    token = "t" * 24
    srv = ConsoleServer(model, "127.0.0.1", 0, token=token,
                        operate=lambda *a: calls.append(a) or {"done": True}).start()
    try:
        base = srv.url
        code, body, _ = _get(base + "api/snapshot")
        assert code == 401 and b"token" in body
        code, _, _ = _get(base + "api/snapshot", {"Authorization": "Bearer " + "x" * 24})
        assert code == 401
        code, body, _ = _get(base + "api/snapshot", {"Authorization": f"Bearer {token}"})
        assert code == 200 and json.loads(body)["layout"]["run_id"] == src.run_id
        # ?token= once sets the cookie (HttpOnly, SameSite=Strict) and redirects
        opener = urllib.request.build_opener(_NoRedirect)
        try:
            opener.open(base + f"?token={token}", timeout=5)
            raise AssertionError("expected a redirect")
        except urllib.error.HTTPError as e:
            assert e.code == 303
            cookie = e.headers["Set-Cookie"]
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        code, body, h = _get(base, {"Cookie": cookie.split(";")[0]})
        assert code == 200 and b"rths console" in body
        assert "default-src 'self'" in h["Content-Security-Policy"]
        auth = {"Authorization": f"Bearer {token}"}
        assert _post(base + "api/operator/stop", {"who": "ann"}, auth)[0] == 403  # no header
        assert calls == []
        hdr = {**auth, "X-Rths-Console": "1"}
        assert _post(base + "api/operator/stop", {}, hdr)[0] == 400  # who is required
        assert _post(base + "api/operator/abort", {"who": "ann"}, hdr)[0] == 404
        code, body = _post(base + "api/operator/stop", {"who": "ann", "reason": "oil"}, hdr)
        assert code == 200 and body["done"]
        assert calls == [("stop", "ann", "127.0.0.1", "oil")]
        code, body, _ = _get(base + "static/../server.py", auth)
        assert code == 404
        code, body, _ = _get(base + "static/vendor/uPlot.iife.min.js", auth)
        assert code == 200 and b"uPlot" in body
    finally:
        srv.close()
    ro = ConsoleServer(model, "127.0.0.1", 0).start()  # a playback: read-only
    try:
        code, body = _post(ro.url + "api/operator/arm", {"who": "ann"}, {"X-Rths-Console": "1"})
        assert code == 409 and "read-only" in body["error"]
    finally:
        ro.close()


def _play(rec, ep, *extra):
    return subprocess.Popen([sys.executable, "-m", "rths.cli", "play", str(rec), "--listen", ep,
                             "--wait-s", "30", *extra], env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_console_attached_to_a_playback_over_zenoh_sees_every_chart_row(rec):
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    src = load_source(rec)
    play = _play(rec, ep, "--rate", "4")
    try:
        with ZenohTransport([], [ep]) as t:
            c = Console(src, t, src.run_id, figures=True).start()
            try:
                _wait(lambda: c.model.phase == "completed", 60, "the end of the playback")
                assert play.wait(30) == 0, play.stderr.read()
                n_state = sum(1 for m in read_messages(rec) if m.msg_type == "State")
                # ring subscriptions may drop only if the console falls behind: not here
                _wait(lambda: len(c.model.rows) == n_state // c.model.every, 10, "every row")
                assert _check_rows_against_recording(c.model, rec) == n_state // 10
                _wait(lambda: c.model.recording.get("figures"), 90, "the report's figures")
                assert "hysteresis.png" in c.model.recording["figures"]
                code, body, _ = _get(c.url + "recording")
                assert code == 200 and body == rec.read_bytes()
                code, body, h = _get(c.url + "figures/hysteresis.png")
                assert code == 200 and body[:4] == b"\x89PNG"
                snap = json.loads(_get(c.url + "api/snapshot")[1])
                assert snap["summary"]["master"]["status"] == "completed"
                assert snap["operator_enabled"] is False
            finally:
                c.close()
    finally:
        play.kill()


def test_a_live_console_never_subscribes_to_a_slave_hot_stream_and_puts_operator_keys():
    """Live (a config): master/**, statuses and operator keys only; an operator action is an
    Operator message on rths/<run>/console/<action>, seen by a node's subscriber."""
    from rths_core.config import load_config
    cfg = load_config(None)
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    with ZenohTransport([ep], []) as node, ZenohTransport([], [ep]) as ct:
        stop_ch = node.subscribe(keys.operator("r1", "stop"))
        fb_pub = node.publisher(keys.feedback("r1", "actuator"))
        log_pub = node.publisher("rths/r1/master/log")
        from rths.console.app import Source, layout_for
        src = Source(cfg, "r1", None, [0.0, 0.002], [0.0, 0.0])
        model = ConsoleModel(layout_for(src, "r1"))
        a = Attachment(ct, model, "r1").start()
        try:
            assert not any("feedback" in e or e.endswith("/target") for e in a.key_exprs)
            _wait(log_pub.matching, 10, "the console's master/** subscription (canary)")
            assert not fb_pub.matching()  # nobody subscribes to the slave's feedback
            res = a.stop("ann", "bench 3", "oil leak", timeout_s=0.3)
            assert res["acked"] is False  # no slave reported safe: repeated, then gave up
            got = decode(stop_ch.recv().payload, expect=Operator.TYPE_ID)
            assert got[4:8] == ["stop", "ann", "bench 3", "oil leak"]
        finally:
            a.close()


def _foxglove_client(port, want, timeout_s, protos=("foxglove.sdk.v1", "foxglove.websocket.v1"),
                     chosen=None, enough=None):
    """A minimal Foxglove WebSocket client (subprotocol foxglove.sdk.v1, formerly
    foxglove.websocket.v1): subscribe to every advertised channel whose topic ends with one of
    ``want``; return (channels, messages) once it has ``enough`` messages (default: State and
    Feedback, more than 50)."""
    import websockets

    async def run():
        chans, msgs, subs = {}, [], {}
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=list(protos)) as ws:
            if chosen is not None:
                chosen.append(ws.subprotocol)
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                try:
                    m = await asyncio.wait_for(ws.recv(), timeout=0.5)
                except TimeoutError:
                    continue
                if isinstance(m, str):
                    d = json.loads(m)
                    if d.get("op") == "advertise":
                        new = []
                        for c in d["channels"]:
                            chans[c["id"]] = c
                            if c["topic"].endswith(want) and c["id"] not in subs.values():
                                sid = len(subs) + 1
                                subs[sid] = c["id"]
                                new.append({"id": sid, "channelId": c["id"]})
                        if new:
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": new}))
                elif m[0] == 1:  # message data: op, subscription id u32, log time u64, payload
                    sid = int.from_bytes(m[1:5], "little")
                    msgs.append((chans[subs[sid]], json.loads(m[13:])))
                    if enough is not None:
                        if len(msgs) >= enough:
                            return chans, msgs
                    elif {c["schemaName"] for c, _ in msgs} >= {"State", "Feedback"} and \
                            len(msgs) > 50:
                        return chans, msgs
        return chans, msgs

    return asyncio.run(run())


def test_foxglove_bridge_state_and_feedback_decode_with_the_advertised_schemas(rec):
    import jsonschema

    from rths.console.foxglove_bridge import FoxgloveBridge
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    src = load_source(rec)
    play = _play(rec, ep, "--loop")
    try:
        with ZenohTransport([], [ep]) as t:
            b = FoxgloveBridge(t, src.run_id, src.cfg.run.dt_s, port=0, hot_streams=True,
                               sites=tuple(src.cfg.site_names())).start()
            try:
                chans, msgs = _foxglove_client(b.port, ("master/state", "actuator/feedback"),
                                               60)
            finally:
                b.close()
    finally:
        play.kill()
    kinds = {c["schemaName"] for c, _ in msgs}
    assert {"State", "Feedback"} <= kinds, kinds
    topics = {c["topic"] for c in chans.values()}
    # the same channel names as the Foxglove export: rths/<run>/<stream>
    assert f"rths/{src.run_id}/master/state" in topics
    assert f"rths/{src.run_id}/actuator/feedback" in topics
    for c, obj in msgs:
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
        schema = json.loads(c["schema"])
        jsonschema.validate(obj, schema)
        assert obj["t_s"] == pytest.approx(obj["seq"] * 0.002)
        assert set(schema["x-rths-wire"]["fields"]) <= set(obj)
    # an exported file has the same channels and schemas
    from recordings.export import export
    from recordings.mcap_reader import read_schemas
    out = rec.with_name("fox.mcap")
    export(rec, out, "foxglove", force=True)
    exported = json.loads(read_schemas(out)["Feedback"])
    live = json.loads(next(c["schema"] for c, _ in msgs if c["schemaName"] == "Feedback"))
    assert exported == live
    assert not math.isnan(msgs[0][1]["t_s"])


@pytest.mark.parametrize("proto", ["foxglove.sdk.v1", "foxglove.websocket.v1"])
def test_foxglove_bridge_accepts_either_subprotocol_name(rec, proto):
    """A viewer offering only the protocol's older name (foxglove.websocket.v1) is served as
    one offering foxglove.sdk.v1: the handshake names what it offered, the stream flows."""
    from rths.console.foxglove_bridge import FoxgloveBridge
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    src = load_source(rec)
    play = _play(rec, ep, "--loop")
    chosen = []
    try:
        with ZenohTransport([], [ep]) as t:
            b = FoxgloveBridge(t, src.run_id, src.cfg.run.dt_s, port=0, hot_streams=True,
                               sites=tuple(src.cfg.site_names())).start()
            try:
                _, msgs = _foxglove_client(b.port, ("master/state", "actuator/feedback"), 60,
                                           protos=(proto,), chosen=chosen)
                legacy = b.front.legacy_clients
            finally:
                b.close()
    finally:
        play.kill()
    assert chosen == [proto]
    assert legacy == (proto == "foxglove.websocket.v1")
    assert {"State", "Feedback"} <= {c["schemaName"] for c, _ in msgs}
    assert all(obj["t_s"] == pytest.approx(obj["seq"] * 0.002) for _, obj in msgs)


def test_operator_watch_takes_arm_start_and_the_first_stop_from_the_console_keys():
    """A node's OperatorWatch (real Zenoh): arm and start are taken in order, STOP calls
    on_stop once with who/where, a payload on the wrong key is refused."""
    from rths.operator import OperatorWatch
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    stops = []
    with ZenohTransport([ep], []) as node, ZenohTransport([], [ep]) as ct:
        w = OperatorWatch(node, "r1", ("arm", "start", "stop"), on_stop=stops.append)
        from rths.console.app import Source, layout_for
        from rths_core.config import load_config
        cfg = load_config(None)
        model = ConsoleModel(layout_for(Source(cfg, "r1", None, [0.0], [0.0]), "r1"))
        a = Attachment(ct, model, "r1")
        try:
            _wait(lambda: a._pub("arm").pub.matching_status.matching, 10, "the watch")
            assert w.wait_for("arm", timeout_s=0.2) is None  # nothing yet
            a.operator("arm", "ann", "bench 3")
            got = w.wait_for("arm", timeout_s=10)
            assert got["who"] == "ann" and got["where"] == "bench 3"
            wrong = Operator(seq=9, t_ns=0, command="stop", who="x", where="y")
            a._pub("start").put(encode_model(wrong))  # a stop on the start key: refused
            a.operator("start", "ann", "bench 3")
            assert w.wait_for("start", timeout_s=10)["command"] == "start"
            assert w.rejected == 1 and stops == []
            a.operator("stop", "ann", "bench 3", "oil leak")
            a.operator("stop", "bob", "office")
            _wait(lambda: len(w.log) == 4, 10, "both stops")
            assert stops == ["operator stop by ann at bench 3: oil leak"]
            assert w.wait_for("arm", timeout_s=1) is None  # after a STOP nothing is armed
        finally:
            a.close()
            w.close()


def test_with_tls_only_the_console_certificate_may_stop_and_a_node_cannot_forge_it(tmp_path):
    """Mutual TLS and the generated access control, real Zenoh: the actuator's supervisor
    session takes the console certificate's STOP; the table's certificate (a node of the lab,
    not the console) putting the same key is denied on ingress, while its own status gets
    through (the canary)."""
    from protocol.zenoh_transport import secure_config
    from rths.certs import init_lab
    from rths.operator import OperatorWatch
    lab = tmp_path / "certs"
    init_lab(lab)  # makes the console's certificate too
    nodes = ["master", "actuator", "table", "recorder"]
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"

    def session(cn, listen, connect):
        conf = secure_config(cn, nodes, listen, connect, str(lab))
        return ZenohTransport(listen, connect, conf, secure=True)

    stops = []
    with session("actuator", [ep], []) as act:
        w = OperatorWatch(act, "r1", ("stop",), on_stop=stops.append)
        canary = act.subscribe("rths/r1/table/status")
        with session("table", [], [ep]) as table, session("console", [], [ep]) as console:
            forged = Operator(seq=1, t_ns=0, command="stop", who="table", where="lab B")
            t_pub = table.publisher(keys.operator("r1", "stop"), block=True)
            s_pub = table.publisher("rths/r1/table/status", block=True)
            c_pub = console.publisher(keys.operator("r1", "stop"), block=True)
            _wait(s_pub.matching, 20, "the TLS link")
            t_pub.put(encode_model(forged))
            s_pub.put(b"canary")
            assert canary.recv().payload == b"canary"
            time.sleep(0.3)  # the forged stop would have come before the canary; and later
            assert stops == [] and w.log == []
            real = Operator(seq=1, t_ns=0, command="stop", who="ann", where="office")
            c_pub.put(encode_model(real))
            _wait(lambda: stops, 10, "the console's stop")
            assert stops == ["operator stop by ann at office"]
        w.close()


@pytest.mark.parametrize("per_bundle", [1, 7, 10])
def test_bundles_as_the_master_sends_them_give_the_same_rows_and_limit_events(rec, per_bundle):
    """Live, the console reads the master's Bundles, ``per_bundle`` steps each, each step's
    items ending with its state, as the master gathers them (between chart rows only the
    state and the feedbacks' flags and stroke): the same rows as the recording's streams, and
    a limit flag raised between two rows is an event of its own step."""
    from protocol.codec import encode_fields
    from protocol.messages import Bundle
    from rths.console.app import layout_for
    src = load_source(rec)
    by: dict[int, list] = {}
    for m in read_messages(rec):
        if m.msg_type in ("Target", "Feedback", "State"):
            by.setdefault(m.sequence, []).append([m.topic.split("/", 2)[2], 0, m.payload])
    live = ConsoleModel(layout_for(src, src.run_id))
    played = ConsoleModel(layout_for(src, src.run_id))
    for m in read_messages(rec):
        played.ingest(m.topic.split("/", 2)[2], m.payload)
    last = max(by)
    fb = Feedback(seq=last - 3, t_rx_ns=0, t_tx_ns=0, disp_m=0, vel_mps=0, accel_mps2=0,
                  force_n=0, cmd_m=0, ctrl_p=0, ctrl_i=0, ctrl_d=0, ctrl_ff=0,
                  amd_stroke_m=0.41, amd_vel_mps=0, flags=FLAG_LIMIT_SWITCH)
    by[last - 3].append(["table/feedback", 0, encode_model(fb)])  # (last - 3) % 10 != 0
    by[last - 2].append(["table/feedback", 0, b"\x93\x02\x02\x00"])  # malformed: counted
    steps = sorted(by)
    for s in steps:  # each step's state last (the master's order)
        by[s].sort(key=lambda it: it[0] == "master/state")
    for j in range(0, len(steps), per_bundle):
        items = [it for s in steps[j:j + per_bundle] for it in by[s]]
        live.ingest("master/log", encode_fields(Bundle.TYPE_ID, (steps[j], 0, items)))
    assert live.rows == played.rows and len(live.rows) == last // 10
    ev = [e for e in live.events if e["kind"] == "limit"]
    assert len(ev) == 1 and ev[0]["step"] == last - 3 and ev[0]["site"] == "table"
    assert live._summary()["peak_amd_stroke_m"]["table"] == pytest.approx(0.41)
    assert live.rejected == 1
