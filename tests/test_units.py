"""rths_core.units: the quantity -> unit vocabulary, and --units on export and info (SI stays
in the recording)."""

import csv
import json

import pytest
import scipy.io
from rths_cli_helpers import rths

from protocol.codec import decode, to_dict
from recordings.mcap_reader import read_messages
from rths_core.units import LAB, SI, UnitError, parse_units, quantity_of


def test_systems_and_maps():
    assert parse_units("si") is SI and parse_units(None) is SI and parse_units("lab") is LAB
    assert [LAB.unit(q) for q in ("disp", "vel", "accel", "force", "time", "t")] == [
        "mm", "mm/s", "m/s^2", "kN", "ms", "s"]
    u = parse_units("disp=cm,force=kip")
    assert u.unit("disp") == "cm" and u.unit("force") == "kip" and u.unit("time") == "s"
    assert parse_units("lab,force=N").unit("force") == "N"
    assert parse_units("lab,force=N").unit("disp") == "mm"
    assert parse_units("accel=g").show(9.80665, "accel") == pytest.approx(1.0)


def test_conversions_are_exact_factors():
    assert LAB.show(0.0123, "disp") == pytest.approx(12.3)
    assert LAB.show(2500.0, "force") == pytest.approx(2.5)
    assert LAB.factor("time", "ns") == pytest.approx(1e-6)  # ns -> ms
    assert LAB.of_si("ns") == (pytest.approx(1e-6), "ms")
    assert LAB.of_si("N") == (pytest.approx(1e-3), "kN")
    assert LAB.of_si("Hz") == (1.0, "Hz") and LAB.of_si("") == (1.0, "")
    assert SI.of_si("m") == (1.0, "m")
    assert parse_units("force=kip").show(4448.2216152605, "force") == pytest.approx(1.0)
    assert quantity_of("m/s^2") == "accel" and quantity_of("kg") is None
    assert LAB.fmt(0.004123, "disp") == "4.123 mm" and LAB.text("accel") == "m/s²"
    assert LAB.math("accel") == "m/s$^2$"


@pytest.mark.parametrize("bad, words", [
    ("imperial", "unknown system"), ("disp", "unknown system"), ("lab,disp", "not quantity=unit"),
    ("speed=mm/s", "unknown quantity"), ("disp=kN", "not a unit of disp")])
def test_bad_units_say_what_is_known(bad, words):
    with pytest.raises(UnitError, match=words):
        parse_units(bad)


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("units"), "run")


def test_export_in_lab_units(rec, tmp_path):
    dst = tmp_path / "lab.csv"
    p = rths("export", rec, dst, "--units", "lab")
    assert p.returncode == 0, p.stderr
    with open(dst, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:2] == ["t_s [s]", "seq"]
    col = {h: i for i, h in enumerate(header)}
    for h in ("master/state.disp[0] [mm]", "master/state.force_meas[0] [kN]",
              "master/state.rtt[0] [ms]", "master/state.accel_mps2[0] [m/s^2]",
              "table/feedback.amd_stroke [mm]", "actuator/target.t [ms]"):
        assert h in col, (h, header)
    # a unit in every header of a quantity (seq, flags, nonce are counts and bits)
    unitless = {h for h in header if "[" not in h}
    assert unitless == {"seq", "actuator/feedback.flags", "table/feedback.flags",
                        "master/state.flags", "actuator/target.nonce", "table/target.nonce"}
    states = {m.sequence: to_dict(decode(m.payload)) for m in read_messages(rec)
              if m.msg_type == "State"}
    for r in body[::97]:
        st = states[int(r[1])]
        assert float(r[col["master/state.disp[0] [mm]"]]) == st["disp_m"][0] * 1e3
        assert float(r[col["master/state.force_meas[0] [kN]"]]) == st["force_meas_n"][0] * 1e-3
    mat = tmp_path / "lab.mat"
    assert rths("export", rec, mat, "--units", "disp=mm,force=kN").returncode == 0
    m = scipy.io.loadmat(mat, squeeze_me=True, struct_as_record=False)
    st = m["master_state"]
    assert st.units.disp == "mm" and st.units.force_meas == "kN" and st.units.vel_mps == "m/s"
    seqs = list(st.seq.astype(int))
    assert st.disp[seqs.index(2999)] == states[2999]["disp_m"][0] * 1e3
    # the recording itself is untouched: SI on the wire bytes, as before
    assert rths("replay", rec).returncode == 0
    p = rths("export", rec, tmp_path / "f.mcap", "--units", "lab")
    assert p.returncode == 1 and "stays in SI" in p.stderr


def test_info_and_summary_units(rec):
    lab = rths("info", rec)
    si = rths("info", rec, "--units", "si")
    assert lab.returncode == 0 and si.returncode == 0
    peaks_lab = next(x for x in lab.stdout.splitlines() if x.startswith("Peaks:"))
    peaks_si = next(x for x in si.stdout.splitlines() if x.startswith("Peaks:"))
    d = json.loads(rths("info", rec, "--json").stdout)
    drift = d["peaks"]["peak_drift_m"]
    assert f"drift {drift * 1e3:.4g} mm" in peaks_lab and "kN" in peaks_lab
    assert f"drift {drift:.4g} m," in peaks_si and " N" in peaks_si
    assert "Steps:       3000 x 2 ms" in lab.stdout and "x 0.002 s" in si.stdout
    p = rths("info", rec, "--units", "furlongs")
    assert p.returncode == 1 and "unknown system" in p.stderr


def test_printed_summary_units(tmp_path):
    from rths_cli_helpers import PAPER, SHORT
    over = [a for s in SHORT for a in ("--set", s)]
    out = {}
    for units in ("lab", "si"):
        p = rths("simulate", PAPER / "takatori10_amd.toml", *over, "--out",
                 tmp_path / f"{units}.mcap", "--summary", tmp_path / f"{units}.json",
                 "--units", units, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        out[units] = next(x for x in p.stderr.splitlines() if "peak drift" in x)
    drift = json.loads((tmp_path / "si.json").read_text())["peak_drift_m"]
    assert f"{drift * 1e3:.4g} mm" in out["lab"] and f"{drift:.4g} m " in out["si"]
