"""Rogue payloads change nothing: during a real afap run (``run_distributed``, four OS
processes over plain TCP on loopback: ``insecure``, no TLS) a third session puts 10 MB of
noise on a slave's target key, then a few undecodable bytes (the canary), and a well-formed
feedback with seq 2**63 - 1. Zenoh's maximum message size keeps the 10 MB from reaching the
slave (it rejects exactly one message, the canary: the rogue did reach it); the
master rejects the feedback (outside its seq window: counted in ``rejected_messages``, neither
late nor recorded, so ``recording.lost`` stays 0); the states are bit-identical to stepping the
code directly."""

from __future__ import annotations

import os
import time

import pytest
from harness import BackgroundRun, direct_states, states

from protocol import keys
from protocol.codec import encode_model
from protocol.messages import Feedback
from rths.orchestrate import Observer
from rths_core.config import load_config

SEQ_MAX = 2**63 - 1

# a row of the fault matrix (make faults); timing: its figures repeated at rest and under load
pytestmark = [pytest.mark.fault, pytest.mark.timing]


def test_rogue_payloads_change_nothing(tmp_path, figure):
    # 20 s of record (10,000 steps, 3.5 s or more afap here): the run must outlast the
    # observer's connecting and its puts (3 s, 1,500 steps, ended first once afap sent the
    # recorder one Bundle per 10 steps); the run still going after them is asserted below
    cfg = load_config(None, ["run.duration_s=20", "ground_motion.pad_s=0.1",
                             f"run.out_dir='{tmp_path}'", "run.name='rogue'"])
    run = BackgroundRun(cfg, pace="afap", out=tmp_path / "r.mcap", quiet=True, insecure=True)
    try:
        run_dir = run.wait_log("handshake ok")
        run_id = run_dir.name
        eps = list(load_config(run_dir / "config.json").network.endpoints.values())
        with Observer(eps, run_id) as obs:
            peers = obs.wait_peers(len(eps))  # connected to every node (not assumed: awaited)
            tgt = obs.z.publisher(keys.target(run_id, "actuator"), block=True)
            tgt.put(os.urandom(10 << 20))
            tgt.put(b"\x93junk")  # the canary: a small undecodable put does reach the slave
            obs.z.publisher(keys.feedback(run_id, "actuator"), block=True).put(encode_model(
                Feedback(seq=SEQ_MAX, t_rx_ns=1, t_tx_ns=1, disp_m=0.05, vel_mps=0.0,
                         accel_mps2=0.0, force_n=1e9, cmd_m=0.0, ctrl_p=0.0, ctrl_i=0.0,
                         ctrl_d=0.0, ctrl_ff=0.0, amd_stroke_m=0.0, amd_vel_mps=0.0, flags=0)))
            time.sleep(0.5)
            assert run.is_alive(), "the run ended before the rogue's puts: it saw none of them"
    finally:
        code, s = run.result(120)
    act_log = (run_dir / "logs" / "actuator.log").read_text()
    print(f"rogue: summary rejected {s['rejected_messages']}, late {s['latency']['late_feedback']}"
          f", recording {s['recording']}; actuator: {act_log.strip().splitlines()[-1]}")
    assert code == 0 and s["status"] == "completed", s["abort_reason"]
    figure("10 MB noise on a target key + feedback seq 2**63-1", "rejected messages",
           s["rejected_messages"], "messages", worse="low")
    assert s["rejected_messages"] == 1  # the forged feedback: outside the seq window
    assert s["latency"]["late_feedback"] == 0
    assert peers == len(eps)  # the rogue was connected to every node, the actuator included
    # the slave rejected exactly one message: the small canary; the 10 MB never reached it
    assert "1 rejected messages (first:" in act_log, act_log
    assert s["recording"]["lost"] == 0 and s["recording"]["invalid"] == 0
    assert s["recording"]["out_of_window"] == 0  # the master did not forward it
    assert states(tmp_path / "r.mcap") == direct_states(cfg)  # bit for bit

