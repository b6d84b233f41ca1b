"""The summary's own words agree with each other: ``lost`` beside ``missing`` (seq gaps said
apart), no receipt = counts unknown (never ``messages 0`` / ``lost`` = all sent), the time a
run covers starts with the lead-in, the peak drift names its story, ideal sites print no zero
J rows, paths are printed whole under the table."""

from __future__ import annotations

import pytest

from rths.cli import _print_summary
from rths_master.summary import apply_recording, recording_receipt

SENT = {"master/state": 1001, "actuator/target": 1000, "actuator/feedback": 1000}


def test_no_receipt_says_the_counts_are_unknown_and_when_the_query_ended():
    r = recording_receipt(SENT, None, 8.3, 30.0)
    assert not r["confirmed"] and r["unconfirmed"] == SENT and r["missing"] == {}
    assert r["messages"] is None and r["lost"] is None and r["written"] is None
    assert "ended after 8.3 s of the 30 s allowed" in r["error"], r["error"]
    assert "within 30 s" not in r["error"]
    full = recording_receipt(SENT, None, 30.0, 30.0)
    assert "no answer within 30 s" in full["error"]
    s = {"status": "completed"}
    apply_recording(s, r)
    assert s["status"] == "incomplete"
    assert "3,001" not in s["abort_reason"]  # per topic, not a made-up total
    assert "1,001 master/state" in s["abort_reason"] and "unconfirmed" in s["abort_reason"]


def test_lost_and_missing_agree_seq_gaps_said_apart():
    written = dict(SENT)
    r = recording_receipt(SENT, {"written": written, "lost": 1, "messages": 3001}, 0.2, 30)
    assert r["confirmed"] and r["missing"] == {} and r["lost"] == 1 and r["seq_gaps"] == 1
    short = dict(SENT, **{"master/state": 1000})
    r = recording_receipt(SENT, {"written": short, "lost": 1, "messages": 3000}, 0.2, 30)
    assert r["missing"] == {"master/state": 1} and r["lost"] == 1 and r["seq_gaps"] == 0


def _summary(**kw):
    s = {"status": "completed", "pace": "afap", "case": "c", "steps": 10000, "dt_s": 0.002,
         "simulated_s": 20.0, "lead_in_s": 5.0, "peak_drift_m": 0.0123, "peak_drift_story": 2,
         "per_story": [{"story": 1}, {"story": 2}], "peak_abs_floor_accel_mps2": 1.0,
         "peak_specimen_force_n": 1e3, "peak_amd_stroke_m": 0.01,
         "tracking": {"actuator": {"J1_mm": 0.0, "J2": 0.0, "J3": 0.0, "delay_s": 0.0},
                      "table": {"J1_mm": 0.2, "J2": 0.05, "J3": 0.01, "delay_s": 0.002}},
         "recording": {"path": "/a/very/long/" + "x" * 150 + "/recording.mcap",
                       "messages": 30002, "lost": 1, "seq_gaps": 1, "missing": {}},
         "wall_s": 3.0, "realtime_factor": 6.7}
    s.update(kw)
    return s


def test_printed_table_words(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # a wide terminal: cells are not wrapped
    s = _summary()
    _print_summary(s)
    err = capsys.readouterr().err
    assert "recording: " + s["recording"]["path"] in err  # whole, on its own line
    assert "xxx/recording.mcap" not in err.split("recording: ")[0]  # not in the table
    assert "peak drift (story 2)" in err
    assert "lead-in at rest 5 s, then 15.00 s of the record" in err
    assert "actuator J1" not in err and "table J1 / J2 / J3" in err  # ideal: no zero row
    assert "1 seq gaps in the file, 0 missing of what the master sent" in err


def test_printed_table_without_a_receipt(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    rec = recording_receipt(SENT, None, 8.3, 30.0)
    _print_summary(_summary(recording={"path": "/r.mcap", **rec}, per_story=[{"story": 1}]))
    err = capsys.readouterr().err
    assert "counts unknown (no receipt from the recorder)" in err
    assert "0 msgs" not in err and "None" not in err
    assert "peak drift (story" not in err  # one story: nothing to name


@pytest.mark.parametrize("config", [None, "examples/mdof/two_story_two_actuators.toml"])
def test_summary_names_the_peak_story_and_the_lead_in(config):
    from rths.simulation import simulate
    from rths_core.config import load_config
    cfg = load_config(config, ["run.duration_s=8"])
    s, _ = simulate(cfg)
    assert s["simulated_s"] == pytest.approx(s["steps"] * s["dt_s"]) == pytest.approx(8.0)
    assert s["lead_in_s"] == cfg.ground_motion.pad_s
    drifts = [p["peak_drift_m"] for p in s["per_story"]]
    assert s["peak_drift_m"] == max(drifts) > 0
    assert s["peak_drift_story"] == drifts.index(max(drifts)) + 1
