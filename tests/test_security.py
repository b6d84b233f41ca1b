"""Mutual TLS and access control by certificate name, on real Zenoh sessions over loopback
(explicit endpoints, multicast scouting off), and secure four-process runs with rogue peers.

Rogues are hostile: their configs carry no access control of ours, only what they hold
(no certificate, plain TCP, or a CA-signed certificate of another name)."""

import json
import os
import socket
import threading
import time
from pathlib import Path

import pytest

from protocol import keys
from protocol.access_control import tls_files
from protocol.codec import (
    FEEDBACK_I,
    decode,
    encode_control,
    encode_fields,
    encode_model,
    encode_target,
    to_dict,
)
from protocol.messages import Feedback, Hello, Status, Targets
from protocol.pace import arm_reason
from protocol.zenoh_transport import ZenohTransport, open_node, secure_config, zenoh_config
from recordings.info import run_info
from recordings.mcap_reader import read_messages
from rths.certs import init_lab, make_node_cert
from rths.orchestrate import free_ports, run_distributed, with_loopback_ports
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.handshake import HandshakeError
from rths_master.loop import MasterLoop
from rths_master.status_watch import StatusWatch
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop

RUN = "sec"
SETTLE_S = 1.5  # TLS session set-up between two peers on this loaded VM

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    init_lab(d)
    make_node_cert(d, "rogue")
    return d


def _eps():
    ports = free_ports(4)
    return {n: f"tcp/127.0.0.1:{p}" for n, p in zip(("master", "actuator", "table", "recorder"),
                                                    ports, strict=True)}


def rogue_transport(connect: list[str], lab, cn: str | None, tls: bool = True):
    """A hostile peer: plain TCP, TLS without a certificate, or TLS with ``cn``'s certificate;
    no access control of its own."""
    tls_eps = [e.replace("tcp/", "tls/") for e in connect]
    conf = zenoh_config([], tls_eps if tls else connect)
    # retry every 0.1 s (Zenoh's default backs off to 4 s, longer than a short afap run)
    conf.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 50, "period_max_ms": 100, "period_increase_factor": 1}))
    if tls:
        conf.insert_json5("transport/link/tls/root_ca_certificate",
                          json.dumps(str(lab / "ca.pem")))
        if cn:
            f = tls_files(lab, cn)
            conf.insert_json5("transport/link/tls/connect_certificate",
                              json.dumps(f["connect_certificate"]))
            conf.insert_json5("transport/link/tls/connect_private_key",
                              json.dumps(f["connect_private_key"]))
            conf.insert_json5("transport/link/tls/enable_mtls", "true")  # present the cert
    return ZenohTransport([], [], conf)


def _n_fb():
    return len(Feedback.model_fields)


def forged_feedback(seq: int) -> bytes:
    return encode_fields(Feedback.TYPE_ID, [seq, 1, 2] + [0.05] * (_n_fb() - 3))


def forged_targets(seq: int, nonce: int = 0) -> bytes:
    n = len(Targets.model_fields)
    return encode_fields(Targets.TYPE_ID, [seq, time.time_ns(), [0.1] * 8, nonce][:n])


def forged_status(node: str, state: str = "safe") -> bytes:
    return encode_model(Status(seq=1, t_ns=time.time_ns(), node=node, state=state,
                               reason="watchdog: forged"))


def _drain(ch):
    out = []
    while (r := ch.try_recv()) is not None:
        out.append(r.payload)
    return out


def _until(pred, timeout_s: float = 20.0, period_s: float = 0.02) -> bool:
    """Wait on a condition (True), or give up after ``timeout_s`` (False)."""
    t_end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > t_end:
            return False
        time.sleep(period_s)
    return True


def _recv_until(ch, want: bytes, timeout_s: float = 20.0) -> list[bytes]:
    """Everything ``ch`` receives up to and including the canary ``want``."""
    got: list[bytes] = []
    assert _until(lambda: (got.extend(_drain(ch)) or want in got), timeout_s), (want, got)
    return got


def test_only_master_moves_a_slave_and_a_slave_only_sends_its_own_feedback(lab):
    eps = _eps()
    sec = type("S", (), {"tls_dir": str(lab), "auth_file": ""})()
    with open_node("actuator", eps, sec) as act, open_node("master", eps, sec) as master, \
            open_node("recorder", eps, sec) as rec:
        tch = act.subscribe(f"rths/{RUN}/*/target")
        sch = act.subscribe(f"rths/{RUN}/table/status")  # the canary of the table's puts
        fch = master.subscribe(f"rths/{RUN}/*/feedback")
        time.sleep(SETTLE_S)
        master.publisher(f"rths/{RUN}/actuator/target").put(b"m1")
        act.publisher(f"rths/{RUN}/actuator/feedback").put(b"a1")
        assert _recv_until(tch, b"m1") == [b"m1"]
        assert _recv_until(fch, b"a1") == [b"a1"]
        rogues = {
            "plain tcp": rogue_transport([eps["actuator"], eps["master"]], lab, None, tls=False),
            "tls, no certificate": rogue_transport([eps["actuator"], eps["master"]], lab, None),
            "cn=rogue": rogue_transport([eps["actuator"], eps["master"]], lab, "rogue"),
            "cn=table": rogue_transport([eps["actuator"], eps["master"]], lab, "table"),
        }
        try:
            def peers() -> dict[str, int]:
                return {k: len(r.session.info.peers_zid()) for k, r in rogues.items()}
            _until(lambda: peers()["cn=rogue"] == peers()["cn=table"] == 3)
            peers = peers()
            # TLS keeps out the first two; the certificates of other names connect (to the
            # actuator, the master and, learnt from them, the recorder)...
            assert peers == {"plain tcp": 0, "tls, no certificate": 0, "cn=rogue": 3,
                             "cn=table": 3}
            for r in rogues.values():
                r.session.put(f"rths/{RUN}/actuator/target", encode_target(5, 1, 0.1, 0, 0, 0))
                r.session.put(f"rths/{RUN}/slaves/target", forged_targets(5))
                r.session.put(f"rths/{RUN}/actuator/target", encode_control(5, 1, "abort"))
                r.session.put(f"rths/{RUN}/actuator/feedback", forged_feedback(5))
            # canaries: the table's own feedback and status, put after its forged puts on the
            # same links, do arrive; then the master's own target
            rogues["cn=table"].session.put(f"rths/{RUN}/table/feedback", b"t-own")
            rogues["cn=table"].session.put(f"rths/{RUN}/table/status", b"t-status")
            assert _recv_until(fch, b"t-own") == [b"t-own"]  # no forged actuator feedback
            assert _recv_until(sch, b"t-status") == [b"t-status"]
            master.publisher(f"rths/{RUN}/actuator/target").put(b"m-canary")
            # ...but move nothing: the slave's target stream holds only the master's canary
            assert _recv_until(tch, b"m-canary") == [b"m-canary"]
            # the rogue with a certificate reads nothing either (egress only to known nodes):
            # a recorder subscription declared at the same moment gets the master's put
            spy = rogues["cn=rogue"].subscribe(f"rths/{RUN}/**")
            legit = rec.subscribe(f"rths/{RUN}/actuator/target")
            pub = master.publisher(f"rths/{RUN}/actuator/target")
            assert _until(lambda: (pub.put(b"m2") or bool(_drain(legit))), 20, 0.1)
            assert set(_drain(tch)) == {b"m2"}
            assert _drain(spy) == []
        finally:
            for r in rogues.values():
                r.close()


def test_a_10_mb_put_never_reaches_the_application():
    port = free_ports(1)[0]
    with ZenohTransport([f"tcp/127.0.0.1:{port}"], []) as node:
        ch = node.subscribe(f"rths/{RUN}/actuator/target")
        # the sender is any Zenoh peer (shared memory on, default 1 GiB message size)
        with ZenohTransport([], [f"tcp/127.0.0.1:{port}"],
                            zenoh_config([], [f"tcp/127.0.0.1:{port}"])) as flood:
            time.sleep(SETTLE_S)
            key = f"rths/{RUN}/actuator/target"
            flood.session.put(key, b"\x00" * 10_000_000)
            flood.session.put(key, b"\x01" * 70_000)
            flood.session.put(key, b"small")  # the canary, after the big ones on one link
            assert _recv_until(ch, b"small") == [b"small"]


def test_user_password_on_top_of_tls(lab, tmp_path):
    """With ``auth_file`` a peer holding the master's certificate but a wrong password cannot
    connect (Zenoh usrpwd); the right password connects."""
    users = tmp_path / "users.txt"
    users.write_text("master:m-secret\nactuator:a-secret\n")
    wrong = tmp_path / "wrong.txt"
    wrong.write_text("master:guess\nactuator:a-secret\n")
    eps = _eps()
    # the impostor listens elsewhere, so only its own connection to the actuator is tried
    eps_impostor = dict(eps, master=f"tcp/127.0.0.1:{free_ports(1)[0]}")
    good = type("S", (), {"tls_dir": str(lab), "auth_file": str(users)})()
    bad = type("S", (), {"tls_dir": str(lab), "auth_file": str(wrong)})()
    peers = {}
    for name, sec in (("right password", good), ("wrong password", bad)):
        with open_node("actuator", eps, good) as act, open_node("master", eps_impostor, sec):
            time.sleep(SETTLE_S)
            peers[name] = len(act.session.info.peers_zid())
    assert peers == {"right password": 1, "wrong password": 0}


def test_zenoh_config_env_is_read_under_ours(tmp_path, monkeypatch):
    f = tmp_path / "zenoh.json5"
    f.write_text('{ id: "a1b2c3d4", mode: "client" }  // a user\'s Zenoh file')
    monkeypatch.setenv("ZENOH_CONFIG", str(f))
    port = free_ports(1)[0]
    with ZenohTransport([f"tcp/127.0.0.1:{port}"], []) as t:
        assert str(t.session.info.zid()) == "a1b2c3d4"  # theirs
    conf = zenoh_config([f"tcp/127.0.0.1:{port}"], [])
    assert json.loads(conf.get_json("id")) == "a1b2c3d4"
    assert json.loads(conf.get_json("mode")) == "peer"  # ours over theirs
    f.write_text("{ not json5")
    with pytest.raises(ValueError, match="ZENOH_CONFIG=.*not a usable Zenoh config"):
        ZenohTransport([f"tcp/127.0.0.1:{port}"], [])


def test_node_with_missing_certificate_says_which_file(lab):
    with pytest.raises(ValueError, match="missing .*nobody.pem"):
        secure_config("nobody", ["master", "nobody"], ["tcp/127.0.0.1:1"], [], str(lab))


# --- identity from the key, a nonce per test -----------------------------------------------

def _sec(lab):
    return type("S", (), {"tls_dir": str(lab), "auth_file": ""})()


def test_a_status_naming_another_node_is_rejected_by_its_key(lab):
    """A peer holding the lab's ``table`` certificate may write the table's status key only;
    a Status there naming "actuator" is the table's, not the actuator's: rejected, counted,
    logged; the actuator's key it cannot write at all (access control)."""
    eps = _eps()
    logged: list[str] = []
    with open_node("master", eps, _sec(lab)) as master, \
            open_node("table", eps, _sec(lab)) as table:
        watch = StatusWatch(master, RUN, log=logged.append)
        own = table.publisher(keys.status(RUN, "table"), realtime=False)
        other = table.publisher(keys.status(RUN, "actuator"), realtime=False)
        try:
            def route_up() -> bool:  # the table's own Status until one arrives: a new
                # publisher's first puts can go before the master's subscription reaches it
                own.put(forged_status("table", "waiting"))
                return watch.wait_for(lambda latest: "table" in latest, 0.2)
            assert _until(route_up, 20, 0)
            own.put(forged_status("actuator"))  # on its own key, naming the actuator
            other.put(forged_status("actuator"))  # on the actuator's key: denied
            own.put(forged_status("table", "armed"))  # the canary, after them on its key
            assert watch.wait_for(lambda latest: latest["table"].state == "armed", 20)
            assert "actuator" not in watch.latest  # nobody blames the actuator
            assert watch.rejects.count >= 1
            assert all("names node 'actuator'" in r for r in watch.rejects.first)
            assert len(logged) == 1 and keys.status(RUN, "table") in logged[0]
        finally:
            watch.close()


def _master_loop(cfg, t):
    ag, zg = prepare_ground(cfg)
    return MasterLoop(cfg, StepCore(cfg, ag, zg), t, RUN, config_hash(cfg))


def _hello(node: str, cfg) -> bytes:
    return encode_model(Hello(node=node, config_hash=config_hash(cfg), pid=os.getpid(),
                              host=socket.gethostname()))


def test_a_handshake_answer_naming_another_node_is_rejected(lab):
    """The table's certificate answers the master's handshake as the actuator: on its own
    hello key (allowed, but the payload names another node: rejected, counted) and on the
    actuator's (denied by the access control). The master waits for the real actuator, whose
    answer (the canary) it accepts."""
    cfg = load_config(None, ["run.duration_s=0.5"])
    eps = _eps()
    with open_node("master", eps, _sec(lab)) as master, \
            open_node("table", eps, _sec(lab)) as table:
        table.serve(keys.hello(RUN, "table"), lambda: _hello("actuator", cfg))
        table.serve(keys.hello(RUN, "actuator"), lambda: _hello("actuator", cfg))
        loop = _master_loop(cfg, master)
        try:
            assert _until(lambda: len(master.session.info.peers_zid()) == 1)
            with pytest.raises(HandshakeError, match="no answer from actuator"):
                loop.handshake(("actuator",), timeout_s=3)
            assert loop.hello_rejects.count >= 1
            assert all(r.startswith(keys.hello(RUN, "table")) and "names node 'actuator'" in r
                       for r in loop.hello_rejects.first)
            with open_node("actuator", eps, _sec(lab)) as act:
                act.serve(keys.hello(RUN, "actuator"), lambda: _hello("actuator", cfg))
                seen = loop.handshake(("actuator",), timeout_s=20)
                assert seen["actuator"]["node"] == "actuator"
                assert seen["actuator"]["insecure"] is False
        finally:
            loop.close()


def test_a_target_of_another_test_is_never_executed(figure):
    """Over plain TCP (no access control to help): the slave is armed for test B; targets of
    test A (same run id, A's nonce: a replay) are dropped and counted, never executed; B's
    target of the same seq (the canary) is executed and answered."""
    cfg = load_config(None, ["run.duration_s=1"])
    pm, ps = free_ports(2)
    nonce_a, nonce_b = 0x1234_5678_9ABC_DEF0, 0x0FED_CBA9_8765_4321
    with ZenohTransport([f"tcp/127.0.0.1:{pm}"], []) as master_t, \
            ZenohTransport([f"tcp/127.0.0.1:{ps}"], [f"tcp/127.0.0.1:{pm}"]) as slave_t:
        rt = SlaveRuntime("actuator", RUN, ServoLoop(cfg.sites["actuator"], cfg.run.dt_s),
                          slave_t, config_hash(cfg), site_index=0, log=lambda m: None)
        assert rt.insecure is True  # plain TCP: it says so
        th = threading.Thread(target=rt.serve_forever, daemon=True)
        th.start()
        fch = master_t.subscribe(keys.feedback(RUN, "actuator"))
        # a hello answer means the slave's subscriptions are declared (as in the handshake)
        hello: list = []

        def answered() -> bool:  # keeps the answer: asking again may time out
            hello[:] = master_t.query(keys.hello(RUN, "actuator"), 0.5)
            return bool(hello)
        assert _until(answered)
        h = to_dict(decode(hello[0][1]))
        assert h["insecure"] is True
        own = master_t.publisher(keys.target(RUN, "actuator"), block=True)
        shared = master_t.publisher(keys.targets(RUN), block=True)
        own.put(encode_control(0, time.time_ns(), "arm", arm_reason("afap"), nonce_b))
        assert _until(lambda: rt.state == "armed")
        for seq in (1, 2, 3):  # test A's targets, as its master sent them (both forms)
            own.put(encode_target(seq, time.time_ns(), 0.001, 0.0, 0.0, 0.0, nonce_a))
            shared.put(forged_targets(seq, nonce_a))
        own.put(encode_target(1, time.time_ns(), 0.001, 0.0, 0.0, 0.0, nonce_b))  # the canary
        got = []

        def fb() -> bool:
            while (r := fch.try_recv()) is not None:
                got.append(decode(r.payload)[FEEDBACK_I["seq"]])
            return bool(got)
        assert _until(fb)
        figure("replayed target of another test (same run id)", "executed",
               rt.steps - got.count(1), "targets")
        assert got == [1] and rt.steps == 1  # the canary, once; none of test A's
        assert _until(lambda: rt.dropped_nonce == 6)  # shared and own stream: 3 + 3
        assert rt.dropped_order == 0 and rt.state == "running"  # not a reason to stop
        assert rt.status().dropped_nonce == 6
        own.put(encode_control(1, time.time_ns(), "end", "", nonce_b))
        th.join(20)
        assert not th.is_alive() and rt.steps == 1


# --- four-process runs --------------------------------------------------------------------

def _state_times(path):
    return [to_dict(decode(m.payload))["t_ns"] for m in read_messages(path, topics=None)
            if m.msg_type == "State"]


def _during_run(rogues, name, s):
    """The rogue was connected before the first step and kept forging until the last.

    Its rounds of forgeries cover the run: no gap between the first step, the rounds and the
    last step longer than the rogue's pause plus 0.5 s (one 10 MB put may take that long)."""
    t = _state_times(s["recording"]["path"])
    assert name in rogues.connected_ns, (name, rogues.max_peers, rogues.puts)
    assert rogues.connected_ns[name] < t[0], name
    during = [p for p in rogues.put_ns if t[0] < p < t[-1]]
    assert during, (name, len(rogues.put_ns))  # forging while the steps ran
    marks = [t[0], *during, t[-1]]
    gap_s = max(b - a for a, b in zip(marks, marks[1:], strict=False)) / 1e9
    assert gap_s <= rogues.interval_s + 0.5, (name, gap_s, len(rogues.put_ns))


def _states(path):
    out = []
    for m in read_messages(path, topics=None):
        if m.msg_type == "State":
            d = to_dict(decode(m.payload))  # all but wall-clock times and round trips
            out.append(tuple(v for k, v in d.items() if not k.endswith("_ns")))
    return out


class Rogues(threading.Thread):
    """Hostile peers during a run: they keep forging targets, controls, feedback and ends."""

    def __init__(self, eps: dict, run_id: str, lab, kinds: list[tuple[str, str | None, bool]],
                 big: bool = False) -> None:
        super().__init__(daemon=True)
        self.eps, self.run_id, self.lab, self.kinds, self.big = eps, run_id, lab, kinds, big
        self.stop = threading.Event()
        self.max_peers: dict[str, int] = {}
        self.connected_ns: dict[str, int] = {}
        self.ready = threading.Event()
        self.started_ns = 0
        self.last_put_ns = 0
        self.put_ns: list[int] = []  # when each round of forgeries was out
        self.puts = 0
        self.interval_s = 0.2 if big else 0.02

    def run(self) -> None:
        r = f"rths/{self.run_id}"
        eps = list(self.eps.values())
        ts = {name: (rogue_transport(eps, self.lab, cn, tls), cn) for name, cn, tls in self.kinds}
        self.started_ns = time.time_ns()
        self.ready.set()
        try:
            seq = 0
            while not self.stop.is_set():
                seq += 1
                for name, (t, cn) in ts.items():
                    s = t.session
                    n_peers = len(s.info.peers_zid())
                    self.max_peers[name] = max(self.max_peers.get(name, 0), n_peers)
                    if n_peers and name not in self.connected_ns:
                        self.connected_ns[name] = time.time_ns()
                    if self.big:
                        s.put(f"{r}/actuator/target", b"\x00" * 10_000_000)
                        continue
                    for slave in ("actuator", "table"):
                        if slave == cn:
                            continue  # a slave's own feedback is what its certificate allows
                        for k in range(seq * 5, seq * 5 + 10):  # cover the steps in flight
                            s.put(f"{r}/{slave}/feedback", forged_feedback(k))
                    # a Status on its own key naming the other slave, "safe" on its own:
                    # accepted, it would stop the run blaming that slave
                    own = cn if cn in ("actuator", "table") else "actuator"
                    s.put(f"{r}/{own}/status",
                          forged_status("table" if own == "actuator" else "actuator"))
                    s.put(f"{r}/actuator/target", encode_target(seq, 1, 0.1, 0, 0, 0))
                    s.put(f"{r}/slaves/target", forged_targets(seq))
                    s.put(f"{r}/master/state", encode_control(seq, 1, "end"))
                    if seq % 20 == 0:
                        s.put(f"{r}/table/target", encode_control(seq, 1, "abort", "forged"))
                    self.puts += 1
                self.last_put_ns = time.time_ns()
                self.put_ns.append(self.last_put_ns)
                self.stop.wait(self.interval_s)
        finally:
            for t, _ in ts.values():
                t.close()


@pytest.fixture(scope="module")
def runs(lab, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("secure_runs")
    base = load_config(None, ["run.duration_s=2", f"run.out_dir='{tmp}'", "run.name='sec'",
                              "recording.mode='all'"])  # the recorder subscribes to everything
    secure = load_config(None, [f"network.security.tls_dir='{lab}'", "run.duration_s=2",
                                f"run.out_dir='{tmp}'", "run.name='sec'",
                                "recording.mode='all'"])
    out = {}

    def go(tag, cfg, rogues=None, insecure=False, **kw):
        cfg = with_loopback_ports(cfg)
        run_id = f"sec-{tag}"
        th = None
        if rogues is not None:
            th = Rogues(cfg.network.endpoints, run_id, lab, rogues, **kw)
            th.start()
            th.ready.wait(60)  # sessions open; they connect within 0.1 s of a node listening
        try:
            code, s = run_distributed(cfg, pace="afap", out=tmp / f"{tag}.mcap",
                                      summary=tmp / f"{tag}.json", quiet=True, ports="config",
                                      run_id=run_id, insecure=insecure)
        finally:
            if th is not None:
                th.stop.set()
                th.join(30)
        out[tag] = (code, s, _states(tmp / f"{tag}.mcap"), th)

    go("secure", secure)
    go("secure_rogues", secure, [("cn=rogue", "rogue", True), ("cn=table", "table", True),
                                 ("cn=actuator", "actuator", True),
                                 ("no certificate", None, True), ("plain tcp", None, False)])
    # the default `rths run` (no tls_dir in the config): certificates of its own, so a peer
    # without one of them gets nowhere
    go("default", base, [("no certificate", None, True), ("plain tcp", None, False)])
    go("tcp_10mb", base, [("plain tcp", None, False)], insecure=True, big=True)
    return out


def _completed(code, s):
    assert code == 0, s
    assert s["status"] == "completed" and s["steps"] == 1000
    assert s["exit_codes"] == {"recorder": 0, "actuator": 0, "table": 0, "master": 0}
    assert s["rejected_messages"] == 0
    assert s["recording"]["lost"] == 0 and s["recording"]["invalid"] == 0
    assert s["recording"]["out_of_window"] == 0


def test_secure_run_completes(runs):
    code, s, states, _ = runs["secure"]
    _completed(code, s)
    assert len(states) == 1000


def test_rogues_change_nothing_states_bit_identical(runs, figure):
    code, s, states, rogues = runs["secure_rogues"]
    _completed(code, s)
    assert rogues.puts > 50, "the rogues were not active during the run"
    # certificates of other names got through TLS; no certificate / plain TCP did not
    for name in ("cn=rogue", "cn=table", "cn=actuator"):
        _during_run(rogues, name, s)
    assert rogues.max_peers["no certificate"] == 0
    assert rogues.max_peers["plain tcp"] == 0
    figure("rogues with the lab's table/actuator/rogue certificates", "states changed",
           sum(a != b for a, b in zip(states, runs["secure"][2], strict=False))
           + abs(len(states) - len(runs["secure"][2])), "states")
    assert states == runs["secure"][2]
    for slave in ("actuator", "table"):
        log = open(f"{s['run_dir']}/logs/{slave}.log").read()
        assert "end; 1000 steps, 0 refused, 0 dropped" in log, log
        assert "0 rejected messages" in log, log


def test_rogues_do_not_make_the_master_blame_a_slave(runs, figure):
    code, s, states, rogues = runs["secure_rogues"]
    assert code == 0 and s["status"] == "completed", s.get("abort_reason")
    # the certificates of table and actuator published Status naming the other slave "safe"
    # on their own keys throughout the run: rejected by key, counted, no one blamed
    figure("forged Status naming the other slave (TLS, CN=table/actuator)",
           "forged Status rejected by key", s["rejected_status"], "messages", worse="low")
    assert s["rejected_status"] > 0 and s["rejected_hellos"] == 0
    assert s["insecure_nodes"] == [] and s["security"] == "tls"
    assert "rejected a Status on rths/sec-secure_rogues/" in open(
        f"{s['run_dir']}/logs/master.log").read()


def test_default_run_is_tls_with_its_own_certificates(runs, figure):
    code, s, states, rogues = runs["default"]
    _completed(code, s)
    assert s["security"] == "tls (certificates of this run)"
    assert 0 < s["security_certs_s"] < 5
    assert s["insecure_nodes"] == [] and s["rejected_status"] == 0
    # a peer without a certificate of this run, or over plain TCP, never connected...
    figure("rogue peers without a certificate of the run (default rths run)",
           "rogue peers connected", max(rogues.max_peers.values()), "peers")
    assert rogues.puts > 50 and rogues.max_peers == {"no certificate": 0, "plain tcp": 0}
    t = _state_times(s["recording"]["path"])
    assert rogues.started_ns < t[0] and rogues.last_put_ns > t[-1]
    # ...and the states are those of a run without rogues (the canary: the run completed)
    assert states == runs["secure"][2]
    # the run's certificates lived in a private folder, gone after the run
    tls_dir = Path(json.loads(Path(s["run_dir"], "config.json").read_text())
                   ["network"]["security"]["tls_dir"])
    assert tls_dir.name.startswith("rths-certs-") and not tls_dir.exists()
    assert run_info(s["recording"]["path"])["security"] == "tls"


def test_10_mb_puts_on_a_target_key_change_nothing(runs):
    code, s, states, rogues = runs["tcp_10mb"]
    _completed(code, s)
    # --insecure: plain TCP, and every node and the recording say so
    assert s["security"] == "insecure"
    assert s["insecure_nodes"] == ["actuator", "master", "recorder", "table"]
    assert run_info(s["recording"]["path"])["security"] == "insecure"
    _during_run(rogues, "plain tcp", s)  # an open TCP run: the flooder is connected
    assert states == runs["secure"][2]
    log = open(f"{s['run_dir']}/logs/actuator.log").read()
    assert "0 rejected messages" in log, log
