"""rths export: every format read back with its own library and checked against the native
recording (a real afap run over Zenoh); overwrites and exports of exports are refused."""

import csv
import json

import numpy as np
import pytest
import scipy.io
from mcap.reader import make_reader
from rths_cli_helpers import rths, sha256

from protocol.codec import decode, to_dict
from recordings.export import ExportError, export
from recordings.mcap_format import RecordingError
from recordings.mcap_reader import read_messages


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("export"), "run")


def native(path):
    """stream -> seq -> decoded fields, straight from the wire bytes."""
    out = {}
    for m in read_messages(path):
        if m.msg_type in ("State", "Target", "Feedback"):
            stream = m.topic.split("/", 2)[2]
            out.setdefault(stream, {})[m.sequence] = to_dict(decode(m.payload))
    return out


def test_csv_matches_the_recording(rec, tmp_path):
    dst = tmp_path / "run.csv"
    p = rths("export", rec, dst)
    assert p.returncode == 0, p.stderr
    with open(dst, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:2] == ["t_s [s]", "seq"]
    # per-DOF / per-site list fields: one column per element, name[i]
    assert "master/state.disp_m[0] [m]" in header and "actuator/feedback.force_n [N]" in header
    nat = native(rec)
    dt = 0.002
    col = {h: i for i, h in enumerate(header)}
    for r in body:
        seq = int(r[1])
        assert float(r[0]) == seq * dt
        st = nat["master/state"][seq]
        assert float(r[col["master/state.disp_m[0] [m]"]]) == st["disp_m"][0]  # bit for bit
        for i in range(2):  # per site: actuator, table
            assert float(r[col[f"master/state.force_corr_n[{i}] [N]"]]) == st["force_corr_n"][i]
        fb = nat["table/feedback"][seq]
        assert float(r[col["table/feedback.amd_stroke_m [m]"]]) == fb["amd_stroke_m"]
        assert int(r[col["actuator/target.t_ns [ns]"]]) == nat["actuator/target"][seq]["t_ns"]
    assert len(body) == len(nat["master/state"])
    # numpy reads it too (units in the header do not get in the way)
    a = np.genfromtxt(dst, delimiter=",", skip_header=1)
    assert a.shape == (len(body), len(header))


def test_mat_matches_the_recording(rec, tmp_path):
    dst = tmp_path / "run.mat"
    assert rths("export", rec, dst).returncode == 0
    m = scipy.io.loadmat(dst, squeeze_me=True, struct_as_record=False)
    nat = native(rec)
    st = m["master_state"]
    seqs = sorted(nat["master/state"])
    assert np.array_equal(st.seq, seqs)
    assert np.array_equal(st.t_s, np.array(seqs) * 0.002)
    assert np.array_equal(np.ravel(st.disp_m), [nat["master/state"][s]["disp_m"][0]
                                                for s in seqs])
    assert np.array_equal(np.asarray(st.rtt_ns).reshape(len(seqs), 2),
                          [nat["master/state"][s]["rtt_ns"] for s in seqs])
    fb = m["actuator_feedback"]
    assert np.array_equal(fb.force_n, [nat["actuator/feedback"][s]["force_n"] for s in seqs])
    assert st.units.disp_m == "m" and st.units.accel_mps2 == "m/s^2"
    assert m["config"].ground_motion.record == "takatori"
    assert json.loads(m["config_json"])["ground_motion"]["scale"] == 0.1
    assert m["summary"].status == "completed" and m["summary"].steps == seqs[-1]
    # the summary is the test's results as stored in the recording, not the info metadata
    from recordings.mcap_reader import read_metadata
    stored = json.loads(read_metadata(rec)["summary"]["json"])
    assert m["summary"].peak_drift_m == stored["peak_drift_m"] > 0
    assert m["summary"].tracking.actuator.J1_mm == stored["tracking"]["actuator"]["J1_mm"]
    assert json.loads(m["summary_json"])["peak_drift_m"] == stored["peak_drift_m"]
    assert m["info"].status == "completed" and m["info"].messages > 0


def test_foxglove_mcap_is_json_on_simulated_time(rec, tmp_path):
    dst = tmp_path / "fox.mcap"
    assert rths("export", rec, dst).returncode == 0
    nat = native(rec)
    n = 0
    with open(dst, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            assert "t_s" in json.loads(schema.data)["properties"]
            d = json.loads(message.data)
            assert message.log_time == round(d["seq"] * 0.002 * 1e9)
            assert d["t_s"] == d["seq"] * 0.002
            stream = channel.topic.split("/", 2)[2]
            if schema.name in ("State", "Feedback", "Target"):
                expect = nat[stream][d["seq"]]
                assert {k: d[k] for k in expect} == expect
                n += 1
    assert n == sum(len(v) for v in nat.values())


def test_overwrite_and_export_of_export_refused_input_intact(rec, tmp_path):
    before = sha256(rec)
    # onto itself, even with --force
    p = rths("export", rec, rec, "--format", "foxglove", "--force")
    assert p.returncode == 1 and "input recording" in p.stderr and "Traceback" not in p.stderr
    # over an existing file without --force
    existing = tmp_path / "old.csv"
    existing.write_text("keep me")
    p = rths("export", rec, existing)
    assert p.returncode == 1 and "--force" in p.stderr
    assert existing.read_text() == "keep me"
    assert rths("export", rec, existing, "--force").returncode == 0
    # an export as input
    fox = tmp_path / "fox.mcap"
    assert rths("export", rec, fox).returncode == 0
    for dst in ("again.mcap", "again.csv"):
        p = rths("export", fox, tmp_path / dst)
        assert p.returncode == 1 and "export" in p.stderr and "Traceback" not in p.stderr
        assert not (tmp_path / dst).exists()
    for cmd in (("replay", fox), ("report", fox, "--out", tmp_path / "fig"),
                ("replay", existing)):
        p = rths(*cmd)
        assert p.returncode == 1 and "original .mcap" in p.stderr, p.stderr
    assert sha256(rec) == before


def test_format_errors(rec, tmp_path):
    with pytest.raises(ExportError, match="extension"):
        export(rec, tmp_path / "x.txt")
    with pytest.raises(ExportError, match="pyarrow"):
        export(rec, tmp_path / "x.parquet", "parquet")
    with pytest.raises(RecordingError, match="not an MCAP"):
        (tmp_path / "junk.mcap").write_bytes(b"junk")
        export(tmp_path / "junk.mcap", tmp_path / "y.csv")
