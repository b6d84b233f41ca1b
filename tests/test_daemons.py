"""Node daemons that stay up: two masters with different run ids, one after the other, through
a Zenoh router (client mode), against the same slave and recorder daemons; states identical
run to run; health queries; JSON logs; SIGTERM ends every daemon with exit 0."""

import json
import socket

import pytest
from harness import RTHS, NodeProcs, states, wait_for_file

from protocol import keys
from protocol.codec import decode, to_model
from protocol.messages import Hello
from protocol.zenoh_transport import ZenohTransport
from rths.daemon import RunLobby
from rths.verdict import EXIT_INVALID


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_daemons_serve_two_masters_through_a_router(tmp_path):
    port = free_port()
    router = f"tcp/127.0.0.1:{port}"
    sets = ["--set", "run.duration_s=6", "--set", 'network.mode="client"',
            "--set", f'network.connect=["{router}"]']
    p = NodeProcs(tmp_path)
    try:
        # plain TCP on loopback on purpose (daemons, not security: tests/test_security.py)
        p.start("router", [*RTHS, "router", "--listen", router, "--insecure"])
        for site in ("actuator", "table"):
            p.start(site, [*RTHS, "node", site, *sets, "--log-format", "json", "--insecure"])
        p.start("recorder", [*RTHS, "node", "recorder", *sets, "--out-dir", str(tmp_path / "rec"),
                             "--insecure"])
        for run in ("first", "second"):
            p.start(f"master-{run}", [*RTHS, "node", "master", *sets, "--insecure",
                                      "--run-id", run,
                                      "--pace", "afap", "--summary", str(tmp_path / f"{run}.json")])
            assert p.wait(f"master-{run}", 90) == 0, p.log(f"master-{run}")
            s = json.loads((tmp_path / f"{run}.json").read_text())
            assert s["status"] == "completed" and s["steps"] == 3000
            assert s["recording"]["path"] == str(tmp_path / "rec" / f"{run}.mcap")
            log = p.log(f"master-{run}")
            assert "waiting for actuator, table, recorder" in log
            assert "actuator answered" in log and "recorder answered" in log
        # both recordings closed, complete, and the same test twice (fresh emulators per run)
        for run in ("first", "second"):
            st = json.loads(wait_for_file(tmp_path / "rec" / f"{run}.stats.json").read_text())
            assert st["lost"] == 0 and st["end"] == "end"
        a, b = states(tmp_path / "rec" / "first.mcap"), states(tmp_path / "rec" / "second.mcap")
        assert len(a) == 3000 and a == b
        # the daemons are back to waiting and say so
        for node in ("actuator", "recorder"):
            q = p.start(f"status-{node}", [*RTHS, "status", node, *sets, "--json"])
            assert q.wait(30) == 0, p.log(f"status-{node}")
            ans = json.loads(p.log(f"status-{node}").strip().splitlines()[-1])
            assert ans["state"] in ("waiting", "safe") and ans["run"] == "-"
            assert ans["insecure"] is True  # started with --insecure: it says so
        # JSON lines: one object per line with ts, node, event
        events = [json.loads(line) for line in p.log("actuator").splitlines()]
        assert all({"ts", "t_ns", "node", "event"} <= e.keys() for e in events)
        assert [e["run"] for e in events if e["event"] == "bound"] == ["first", "second"]
        assert [e["reason"] for e in events if e["event"] == "test_end"] == ["end", "end"]
        for node in ("actuator", "table", "recorder", "router"):
            assert p.terminate(node, 15) == 0, p.log(node)
        assert "stopped by SIGTERM" in p.log("actuator")
    finally:
        p.close()


@pytest.mark.fault
def test_daemon_recording_names_the_pace_the_master_ran(tmp_path):
    """Recorder and slave daemons started without a pace (config: afap), a master with
    ``--pace realtime``: the recording (info, report titles) says realtime, and it is
    confirmed complete (the master's receipt)."""
    from recordings.info import run_info
    from recordings.signals import load_signals
    from rths.report import case_title

    port = free_port()
    router = f"tcp/127.0.0.1:{port}"
    # the pace's name is this test's subject, not the abort rules: a run of 1000 steps that
    # a stall phase of this VM held for 100 ms (a clean clone's master aborted on 50
    # consecutive misses, 69.8 % missed) is still a realtime recording, so neither the
    # master's miss streak nor the slaves' watchdog stops it short of half a second
    sets = ["--set", "run.duration_s=2", "--set", 'network.mode="client"',
            "--set", f'network.connect=["{router}"]',
            "--set", "timing.max_consecutive_misses=1000", "--set", "safety.watchdog_steps=250",
            "--set", "safety.fresh_steps=250", "--insecure"]
    p = NodeProcs(tmp_path)
    try:
        p.start("router", [*RTHS, "router", "--listen", router, "--insecure"])
        for site in ("actuator", "table"):
            p.start(site, [*RTHS, "node", site, *sets])
        p.start("recorder", [*RTHS, "node", "recorder", *sets, "--out-dir", str(tmp_path / "rec")])
        p.start("master", [*RTHS, "node", "master", *sets, "--run-id", "rt", "--pace", "realtime",
                           "--summary", str(tmp_path / "rt.json")])
        code = p.wait("master", 90)
        s = json.loads((tmp_path / "rt.json").read_text())
        # completed: valid (0) or, realtime on a shared VM, judged invalid (4: the verdict)
        assert code in (0, EXIT_INVALID) and s["status"] == "completed", p.log("master")
        assert s["recording"]["confirmed"] and s["recording"]["lost"] == 0
        d = run_info(tmp_path / "rec" / "rt.mcap")
        assert d["pace"] == "realtime" and d["status"] == "completed"
        assert case_title(load_signals(tmp_path / "rec" / "rt.mcap")).endswith("pace realtime")
        for node in ("actuator", "table", "recorder", "router"):
            assert p.terminate(node, 15) == 0, p.log(node)
    finally:
        p.close()


class _Busy:
    """A RunSession in the middle of a test (what a running slave reports)."""

    def hello(self) -> bytes:
        raise AssertionError("a busy daemon answers another run with its busy hello")

    def state(self) -> str:
        return "running"

    def run(self) -> str:
        return "end"

    def stop(self, reason: str) -> None:
        raise AssertionError("a running test must not give way")

    def close(self) -> None:
        pass


def test_lobby_binds_on_request_and_answers_busy_for_another_run():
    ep = f"tcp/127.0.0.1:{free_port()}"
    with ZenohTransport([ep], []) as daemon_t, ZenohTransport([], [ep]) as master_t:
        lobby = RunLobby(daemon_t, "actuator", "hash0")
        # an idle daemon stays silent and notes the run a master asked for (the master's
        # session may need a moment to learn the daemon's queryable: ask until it does)
        asked = None
        for _ in range(20):
            assert master_t.query(keys.hello_all("r1"), timeout_s=0.5) == []
            asked = lobby.next_run(timeout_s=0.1)
            if asked is not None:
                break
        assert asked == "r1"
        lobby.bind("r1", _Busy())
        ans = master_t.query(keys.hello_all("r2"), timeout_s=1.0)
        assert len(ans) == 1 and ans[0][0] == keys.hello("r2", "actuator")
        h = to_model(decode(ans[0][1], expect=Hello.TYPE_ID))
        assert json.loads(h.info) == {"state": "busy", "run": "r1"}
        # a health probe (wildcard run) is answered with the bound run
        ans = master_t.query("rths/*/actuator/hello", timeout_s=1.0)
        h = to_model(decode(ans[0][1], expect=Hello.TYPE_ID))
        assert json.loads(h.info)["run"] == "r1" and ans[0][0] == keys.hello("r1", "actuator")
