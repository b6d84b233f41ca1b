"""Full runs over real Zenoh sessions on loopback: four OS processes (recorder, master,
actuator, table), peer mode, explicit endpoints, multicast scouting off."""

import json
import signal

import numpy as np
import pytest
from harness import Nodes, direct_states, states
from mcap.reader import make_reader

from recordings.mcap_reader import read_messages, read_metadata
from rths.orchestrate import run_distributed, with_loopback_ports
from rths_core.config import load_config

DURATION = "6.0"  # s of simulated time (5 s of lead-in + 1 s of record) -> 3000 steps


def short_cfg(tmp_path, *extra):
    return load_config(None, [f"run.duration_s={DURATION}", f"run.out_dir='{tmp_path}'",
                              "run.name='e2e'", *extra])


@pytest.fixture(scope="module")
def two_afap_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("afap")
    runs = []
    for i in range(2):
        cfg = short_cfg(tmp)
        code, summary = run_distributed(cfg, pace="afap", out=tmp / f"run{i}.mcap",
                                        summary=tmp / f"run{i}.json", quiet=True)
        runs.append((code, summary, tmp / f"run{i}.mcap"))
    return runs


def test_run_completes_with_no_loss(two_afap_runs):
    code, s, _ = two_afap_runs[0]
    assert code == 0, s
    assert s["status"] == "completed"
    assert s["abort_reason"] is None
    assert s["steps"] == 3000
    assert s["recording"]["lost"] == 0
    assert s["recording"]["bundle_steps"] == 10  # afap, recording.bundle_period_s unset
    assert s["latency"]["deadline_misses"] == 0
    for key in ("peak_drift_m", "peak_abs_floor_accel_mps2", "tracking", "latency", "dt_s"):
        assert key in s
    for slave in ("actuator", "table"):
        assert set(s["tracking"][slave]) == {"J1_mm", "J2", "J3", "delay_s"}
    assert s["exit_codes"] == {"recorder": 0, "actuator": 0, "table": 0, "master": 0}


def test_mcap_holds_one_target_feedback_state_per_step(two_afap_runs):
    _, s, path = two_afap_runs[0]
    counts: dict[tuple[str, str], list[int]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "msgpack"
            assert schema.encoding == "jsonschema"
            counts.setdefault((channel.topic, schema.name), []).append(message.sequence)
    run = s["run_id"]
    steps = list(range(1, s["steps"] + 1))
    for topic in (f"rths/{run}/actuator/target", f"rths/{run}/table/target",
                  f"rths/{run}/actuator/feedback", f"rths/{run}/table/feedback"):
        name = "Target" if topic.endswith("target") else "Feedback"
        assert sorted(counts[(topic, name)]) == steps, topic
    assert sorted(counts[(f"rths/{run}/master/state", "State")]) == steps
    meta = read_metadata(path)
    assert json.loads(meta["config"]["json"])["run"]["name"] == "e2e"


def test_afap_runs_are_deterministic(two_afap_runs):
    a = states(two_afap_runs[0][2])
    b = states(two_afap_runs[1][2])
    assert len(a) == len(b) == 3000
    assert a == b  # bit for bit
    assert max(abs(r[1][0]) for r in a) > 1e-5  # the structure moved


@pytest.mark.serial  # realtime (tests/conftest.py SERIAL): alone, after the afap ones
def test_killed_slave_aborts_safely_and_leaves_a_readable_recording(tmp_path):
    """A node that dies mid-test: the master notices, aborts, the recording stays readable."""
    cfg = with_loopback_ports(load_config(None, ["run.duration_s=30", f"run.out_dir='{tmp_path}'",
                                                 "run.name='kill'", "timing.afap_timeout_s=1.0"]))
    n = Nodes(tmp_path, cfg, "kill", pace="realtime")
    try:
        n.wait_step(300)  # the run is under way (the master's progress lines): kill the table
        n.p["table"].send_signal(signal.SIGKILL)
        assert n.wait_master(60) == 2
        n.p.wait("recorder", 30)
        n.p.wait("actuator", 30)
    finally:
        n.close()
    s = n.summary()
    assert s["status"] == "aborted"
    assert "table" in s["abort_reason"]
    assert 300 <= s["steps"] < 15000
    st = states(n.mcap)
    assert len(st) == s["steps"]  # every state up to the abort is in the recording
    assert [r[0] for r in st] == list(range(1, s["steps"] + 1))
    assert n.p["actuator"].returncode == 2  # it was told to abort and went safe
    assert "abort" in n.log("actuator")
    arr = np.array([r[1] for r in st])
    assert np.all(np.isfinite(arr))


def test_replay_reproduces_the_recorded_states(two_afap_runs):
    from recordings.replay import replay

    rep = replay(two_afap_runs[0][2])
    assert rep.steps == 3000
    assert rep.mismatches == 0


def test_replay_detects_a_different_model(two_afap_runs, tmp_path):
    """Replaying with another damping must not reproduce the states (the check can fail)."""
    import json as _json

    from recordings.mcap_reader import read_messages, read_metadata, read_schemas
    from recordings.mcap_writer import McapLogWriter
    from recordings.replay import replay

    src = two_afap_runs[0][2]
    meta = read_metadata(src)
    cfg = _json.loads(meta["config"]["json"])
    cfg["model"]["damping_n_s_per_m"] = 250_000.0
    meta["config"]["json"] = _json.dumps(cfg)
    dst = tmp_path / "tampered.mcap"
    with McapLogWriter(dst) as w:
        for name, schema in read_schemas(src).items():
            w.add_schema(name, schema)
        for name, data in meta.items():
            w.add_metadata(name, data)
        for m in read_messages(src):
            w.write(m.topic, m.msg_type, m.payload, m.log_time_ns, m.publish_time_ns, m.sequence)
    rep = replay(dst)
    assert rep.mismatches > 0


def test_report_draws_the_figures(two_afap_runs, tmp_path):
    from recordings.signals import load_signals
    from rths.report import make_report

    files = make_report(two_afap_runs[0][2], tmp_path, numerical=False)
    # the first page: the integrity monitors over time (issue 21)
    assert [f.name for f in files] == ["quality.png", "response.png", "tracking.png",
                                       "hysteresis.png", "amd.png", "latency.png",
                                       "index.html"]
    assert "verdict: VALID" in files[-1].read_text()
    for f in files[:-1]:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = load_signals(two_afap_runs[0][2])
    assert np.isfinite(s.drift_m()[1:]).all()
    assert np.isfinite(s.measured_disp_m("actuator")[1:]).all()


def test_network_run_equals_direct_stepping(two_afap_runs, tmp_path):
    """Zenoh between the nodes changes nothing: the states equal stepping the code directly."""
    cfg = short_cfg(tmp_path)
    assert states(two_afap_runs[0][2]) == direct_states(cfg)


def test_recording_mode_all_also_records_everything(tmp_path):
    cfg = short_cfg(tmp_path, "recording.mode='all'")
    code, s = run_distributed(cfg, pace="afap", out=tmp_path / "all.mcap",
                              summary=tmp_path / "all.json", quiet=True)
    assert code == 0 and s["recording"]["lost"] == 0
    n = {}
    for m in read_messages(tmp_path / "all.mcap"):
        n[m.msg_type] = n.get(m.msg_type, 0) + 1
    # every message as published: the combined targets (one per step), both feedbacks, states
    assert n["Targets"] == n["State"] == s["steps"] and n["Feedback"] == 2 * s["steps"]
    assert "Bundle" not in n and "Target" not in n


def test_per_slave_target_puts_give_the_same_states(two_afap_runs, tmp_path):
    """timing.combined_targets = false (one Target put per slave) steps the same code."""
    cfg = short_cfg(tmp_path, "timing.combined_targets=false")
    code, s = run_distributed(cfg, pace="afap", out=tmp_path / "sep.mcap",
                              summary=tmp_path / "sep.json", quiet=True)
    assert code == 0 and s["recording"]["lost"] == 0
    assert states(tmp_path / "sep.mcap") == states(two_afap_runs[0][2])


def test_bundles_of_several_steps_record_every_step(tmp_path):
    """recording.bundle_period_s = 0.02 (one Bundle per 10 steps; 3,005 steps, so the last is a
    partial one, sent before the end): the recorder logs every step's target, feedback and
    state, in step order, the receipt finds none missing, and the states are those of
    stepping the code directly."""
    cfg = short_cfg(tmp_path, "run.duration_s=6.01", "recording.bundle_period_s=0.02")
    code, s = run_distributed(cfg, pace="afap", out=tmp_path / "b.mcap",
                              summary=tmp_path / "b.json", quiet=True)
    assert code == 0 and s["status"] == "completed", s
    assert s["steps"] == 3005
    assert s["recording"]["lost"] == 0 and not s["recording"].get("missing"), s["recording"]
    seqs: dict[str, list[int]] = {}
    for m in read_messages(tmp_path / "b.mcap"):
        if m.msg_type in ("Target", "Feedback", "State"):
            seqs.setdefault(m.topic.split("/", 2)[2], []).append(m.sequence)
    assert sorted(seqs) == ["actuator/feedback", "actuator/target", "master/state",
                            "table/feedback", "table/target"]
    for topic, got in seqs.items():
        assert got == list(range(1, 3006)), topic
    assert states(tmp_path / "b.mcap") == direct_states(cfg)
