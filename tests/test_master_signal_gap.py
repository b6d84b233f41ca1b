"""A Ctrl-C between the master's handshake and its run is noted and stops the run before its
first step, with a summary that says the user interrupted it. Found by a clean clone's
``test_ctrl_c_is_recorded_as_ctrl_c``: its SIGINT came right after "handshake ok", between the
two phases ``run_with_signals`` covers, and the master ended without a summary ("rths:
interrupted"). Real slave and recorder processes over Zenoh on loopback; the master in this
process, so that the signal comes exactly in that gap: from its second look for another master,
which runs there."""

from __future__ import annotations

import os
import signal

import pytest

from rths.orchestrate import NodeProcs, new_run_id, with_loopback_ports
from rths_core.config import load_config


def test_a_signal_right_after_the_handshake_stops_the_run_with_a_summary(tmp_path, monkeypatch):
    from rths import nodes

    cfg = with_loopback_ports(load_config(None, ["run.duration_s=5",
                                                 f"run.out_dir='{tmp_path}'"]))
    cfg_path = tmp_path / "config.json"
    cfg_path.write_text(cfg.model_dump_json())
    run = new_run_id("gap")
    real, looks = nodes.other_master, []

    def look(t, run_id, *args, **kw):
        looks.append(kw.get("tries", 2))
        if len(looks) == 2:  # the look after the handshake, before the run
            os.kill(os.getpid(), signal.SIGINT)
        return real(t, run_id, *args, **kw)

    monkeypatch.setattr(nodes, "other_master", look)
    before = signal.getsignal(signal.SIGINT)  # pytest's, or a worker's SIG_IGN (xdist)
    with NodeProcs(tmp_path) as p:
        for role in ("recorder", *cfg.site_names()):
            out = ("--out", str(tmp_path / "r.mcap")) if role == "recorder" else ()
            p.start_node(role, cfg_path, run, *out, "--insecure")
        try:
            code, s = nodes.run_master_test(cfg, run, tmp_path / "s.json")
        except KeyboardInterrupt:
            pytest.fail("the SIGINT after the handshake was not noted: KeyboardInterrupt")
    assert looks == [2, 1]  # both looks ran: the signal came in the gap (the canary)
    assert code == 2 and s["status"] == "aborted" and s["steps"] == 0, s
    assert s["abort_reason"] == "interrupted by the user (Ctrl-C, SIGINT)", s["abort_reason"]
    assert signal.getsignal(signal.SIGINT) == before  # restored after
