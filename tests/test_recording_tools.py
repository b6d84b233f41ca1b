"""rths slice / merge / diff and the export window, on real recordings (afap and realtime runs
over Zenoh): a slice is a recording info, replay and export accept; a merge of one run's
pieces is the run again; a diff of a run against itself is zero and against its realtime run
is the difference the reports show."""

import csv
import json

import numpy as np
import pytest
from rths_cli_helpers import REALTIME, rths

from protocol.codec import decode, to_dict
from recordings.diff import diff_runs
from recordings.info import run_info
from recordings.mcap_reader import read_messages
from recordings.merge import MergeError, merge_recordings
from recordings.replay import replay
from recordings.signals import load_signals
from recordings.slice import attached_prefix, slice_recording
from recordings.window import Window, WindowError
from rths.report import run_metrics

DT = 0.002


@pytest.fixture(scope="module")
def runs(tmp_path_factory, recorded):
    tmp = tmp_path_factory.mktemp("tools")
    return {"afap": recorded(tmp, "afap"),
            "rt": recorded(tmp, "rt", "takatori10_amd", *REALTIME)}


def _messages(path):
    return [(m.topic, m.msg_type, m.sequence, m.payload) for m in read_messages(path)]


def test_slice_info_replay_round_trip(runs, tmp_path):
    src, out = runs["afap"], tmp_path / "cut.mcap"
    p = rths("slice", src, out, "--start", "5.5", "--end", "5.8")
    assert p.returncode == 0, p.stderr
    assert "steps 2750..2900" in p.stdout
    kept = _messages(out)
    # exactly the source's messages of steps 2750..2900 (wire bytes, seq), plus the lifecycle
    want = [m for m in _messages(src) if m[1] in ("Hello", "Control") or 2750 <= m[2] <= 2900]
    assert sorted(kept) == sorted(want)
    d = run_info(out)
    assert d["native"] and d["status"] == "completed"
    assert d["slice"]["first_seq"] == "2750" and d["slice"]["last_seq"] == "2900"
    state = [c for c in d["channels"] if c["stream"] == "master/state" and c["type"] == "State"]
    assert state[0]["first_seq"] == 2750 and state[0]["count"] == 151 and state[0]["lost"] == 0
    assert {a["name"] for a in d["attachments"]} >= {"ground_motion.npy", "replay_prefix.npy"}
    text = rths("info", out)
    assert text.returncode == 0 and "Slice:" in text.stdout and "2750..2900" in text.stdout
    prefix = attached_prefix(out)
    assert prefix.shape == (2749, 3) and prefix[0, 0] == 1 and prefix[-1, 0] == 2749
    # the prefix is the source's measured forces, bit for bit
    forces = {m.sequence: to_dict(decode(m.payload))["force_meas_n"] for m in read_messages(src)
              if m.msg_type == "State" and m.sequence < 2750}
    assert all(row[1:].tolist() == forces[int(row[0])] for row in prefix)
    r = rths("replay", out)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "replayed 2900 steps (2749 before the slice" in r.stdout
    assert "bit for bit" in r.stdout


def test_a_slice_of_a_slice_extends_the_prefix(runs, tmp_path):
    first, again = tmp_path / "cut.mcap", tmp_path / "cut2.mcap"
    slice_recording(runs["afap"], first, Window(5.5, 5.8))
    rep = slice_recording(first, again, Window(start_s=5.7))
    assert (rep.first_seq, rep.last_seq, rep.prefix_steps) == (2850, 2900, 2849)
    assert attached_prefix(again).shape == (2849, 3)
    r = replay(again)
    assert r.verified and r.mismatches == 0 and r.steps == 2900 and r.first_step == 2850


def test_a_tampered_slice_fails_replay(runs, tmp_path):
    """The replay of a slice checks something: a slice whose prefix forces are altered
    replays to other states (exit 3)."""
    from recordings.mcap_reader import read_attachments, read_metadata, read_schemas
    from recordings.mcap_writer import McapLogWriter
    from recordings.meta import npy_bytes
    out = tmp_path / "cut.mcap"
    slice_recording(runs["afap"], out, Window(5.5, 5.6))
    prefix = attached_prefix(out).copy()
    prefix[-200:, 1:] *= 1.01
    bad = tmp_path / "bad.mcap"
    with McapLogWriter(bad) as w:
        for t, text in read_schemas(out).items():
            w.add_schema(t, text)
        for name, data in read_metadata(out).items():
            w.add_metadata(name, data)
        for a in read_attachments(out).values():
            w.add_attachment(a.name, a.media_type,
                             npy_bytes(prefix) if a.name == "replay_prefix.npy" else a.data)
        for m in read_messages(out):
            w.write(m.topic, m.msg_type, m.payload, m.log_time_ns, m.publish_time_ns, m.sequence)
    r = rths("replay", bad)
    assert r.returncode == 3 and "steps differ" in r.stdout


def test_slice_topics_and_refusals(runs, tmp_path):
    src = runs["afap"]
    out = tmp_path / "fb.mcap"
    assert rths("slice", src, out, "--topics", "*/feedback", "--end", "5.2").returncode == 0
    streams = {c["stream"] for c in run_info(out)["channels"]}
    assert streams == {"actuator/feedback", "table/feedback"}
    r = rths("replay", out)
    assert r.returncode == 0 and "nothing to verify" in r.stdout  # no master state
    p = rths("slice", src, tmp_path / "x.mcap", "--topics", "nosuch/topic")
    assert p.returncode == 1 and "matches no topic" in p.stderr
    assert not (tmp_path / "x.mcap").exists()
    with pytest.raises(WindowError, match="no step"):
        slice_recording(src, tmp_path / "y.mcap", Window(start_s=100))
    assert not (tmp_path / "y.mcap").exists() and not list(tmp_path.glob(".*part"))
    with pytest.raises(WindowError, match="before --start"):
        Window(3, 2)
    before = out.read_bytes()
    with pytest.raises(FileExistsError, match="exists"):
        slice_recording(src, out, Window())
    assert out.read_bytes() == before


def test_export_window_csv_and_mat(runs, tmp_path):
    src = runs["afap"]
    dst = tmp_path / "w.csv"
    p = rths("export", src, dst, "--start", "5", "--end", "5.1", "--topics", "master/state")
    assert p.returncode == 0, p.stderr
    with open(dst, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert [int(r[1]) for r in body] == list(range(2500, 2551))
    assert all(h.startswith("master/state.") for h in header[2:])
    states = {m.sequence: to_dict(decode(m.payload)) for m in read_messages(src)
              if m.msg_type == "State"}
    col = header.index("master/state.disp_m[0] [m]")
    assert all(float(r[col]) == states[int(r[1])]["disp_m"][0] for r in body)
    import scipy.io
    mat = tmp_path / "w.mat"
    assert rths("export", src, mat, "--start", "5.5").returncode == 0
    m = scipy.io.loadmat(mat, squeeze_me=True, struct_as_record=False)
    assert m["master_state"].seq[0] == 2750 and m["actuator_feedback"].seq[0] == 2750
    with pytest.raises(WindowError, match="matches no topic"):
        from recordings.export import export
        export(src, tmp_path / "n.csv", window=Window(topics=("nothing",)))


def test_merge_two_pieces_of_one_run_is_the_run(runs, tmp_path):
    src = runs["afap"]
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    slice_recording(src, a, Window(end_s=5.4))
    slice_recording(src, b, Window(start_s=5.2))
    out = tmp_path / "m.mcap"
    p = rths("merge", a, b, "--out", out)
    assert p.returncode == 0, p.stderr
    assert sorted(_messages(out)) == sorted(_messages(src))  # every message once
    d = run_info(out)
    assert d["status"] == "completed" and d["lost"] == 0 and d["slice"] is None
    r = rths("replay", out)
    assert r.returncode == 0 and "replayed 3000 steps: states identical" in r.stdout
    # a piece alone is not complete: the merge's receipt counts what the file holds
    assert json.loads(json.dumps(d["receipt"]["missing"])) == {}


def test_merge_refuses_two_different_runs(runs, tmp_path):
    with pytest.raises(MergeError, match="not recordings of one run"):
        merge_recordings([runs["afap"], runs["rt"]], tmp_path / "m.mcap")
    p = rths("merge", runs["afap"], runs["rt"], "--out", tmp_path / "m.mcap")
    assert p.returncode == 1 and "rths diff" in p.stderr
    assert not (tmp_path / "m.mcap").exists()


def test_diff_of_a_run_against_itself_is_zero(runs, tmp_path):
    d = diff_runs(runs["afap"], runs["afap"])
    names = [r.signal for r in d.rows]
    assert names[:3] == ["drift, story 1", "abs. accel., floor 1", "restoring force, floor 1"]
    assert "table: AMD stroke" in names and "actuator: measured force" in names
    for r in d.rows:
        assert r.peak_diff == 0 and r.max_abs_diff == 0 and r.nrms_pct == 0, r
        assert r.delay_s == 0, r
        assert r.steps == 3000 and r.peak_a > 0
    fig = tmp_path / "self.svg"
    p = rths("diff", runs["afap"], runs["afap"], "--figure", fig)
    assert p.returncode == 0, p.stderr
    assert fig.read_bytes().lstrip().startswith(b"<?xml")
    assert "drift, story 1" in p.stdout and "NRMS [%]" in p.stdout


def test_diff_against_the_realtime_run_is_the_reports_difference(runs, tmp_path):
    a, b = runs["afap"], runs["rt"]
    d = diff_runs(a, b)
    sa, sb = load_signals(a), load_signals(b)
    ma, mb = run_metrics(sa), run_metrics(sb)
    row = {r.signal: r for r in d.rows}
    drift = row["drift, story 1"]
    # the same peaks as the two reports, and their difference
    assert drift.peak_a * 1e3 == pytest.approx(ma["peak_drift_mm"], rel=1e-12)
    assert drift.peak_b * 1e3 == pytest.approx(mb["peak_drift_mm"], rel=1e-12)
    assert drift.peak_diff * 1e3 == pytest.approx(mb["peak_drift_mm"] - ma["peak_drift_mm"],
                                                  rel=1e-9, abs=1e-12)
    accel = row["abs. accel., floor 1"]
    assert accel.peak_diff == pytest.approx(mb["peak_abs_accel_mps2"] - ma["peak_abs_accel_mps2"],
                                            rel=1e-9, abs=1e-15)
    # the model's states change where its inputs did: a held measurement that differs from
    # the one it replaced (a miss at rest holds the same value and changes nothing)
    inputs_differ = not all(np.array_equal(getattr(sa, f)(), getattr(sb, f)(), equal_nan=True)
                            for f in ("force_corr_n", "amd_force_model_n"))
    assert (drift.max_abs_diff > 0) == inputs_differ, (drift.max_abs_diff, inputs_differ)
    if inputs_differ:
        assert drift.nrms_pct > 0
    # the CLI prints it in lab units (mm) and as JSON (SI)
    p = rths("diff", a, b, "--json", "--no-figure")
    assert p.returncode == 0, p.stderr
    js = {s["signal"]: s for s in json.loads(p.stdout)["signals"]}
    assert js["drift, story 1"]["peak_diff"] == drift.peak_diff
    p = rths("diff", a, b, "--no-figure")
    cells = next(x for x in p.stdout.splitlines() if x.startswith("drift, story 1")).split()
    assert cells[3] == "mm"  # "drift," "story" "1" unit peakA peakB peakB-A ...
    assert np.isclose(float(cells[6]), drift.peak_diff * 1e3, rtol=1e-3, atol=1e-9)
