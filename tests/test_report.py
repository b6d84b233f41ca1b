"""rths report on real recordings: the figures of an RTHS run, a comparison as PDF, the
numerical twin for Fig. 9 from the recording alone, and the figures a simulate run gets."""

import shutil

import pytest
from rths_cli_helpers import record, rths

from recordings.info import run_info
from recordings.report import case_title
from recordings.signals import load_signals


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    return {"amd": record(tmp, "amd"), "off": record(tmp, "off", "takatori10_nocontrol"),
            "sim": record(tmp, "sim", simulate=True)}


def test_compare_as_pdf(runs, tmp_path):
    out = tmp_path / "fig"
    p = rths("report", runs["amd"], "--compare", runs["off"], "--format", "pdf", "--out", out)
    assert p.returncode == 0, p.stderr
    names = {"response", "tracking", "hysteresis", "amd", "latency", "fig10_control"}
    for n in names:
        assert (out / f"{n}.pdf").read_bytes()[:4] == b"%PDF", n
    html = (out / "index.html").read_text()
    assert "peak_drift_mm" in html and "actuator_J1_mm" in html
    assert "amd.mcap" in html and "off.mcap" in html
    assert not (out / "numerical.mcap").exists()  # an OTHER was given: no simulation


def test_fig9_from_a_moved_recording_alone(runs, tmp_path):
    moved = tmp_path / "elsewhere" / "amd.mcap"
    moved.parent.mkdir()
    shutil.copy(runs["amd"], moved)
    p = rths("report", moved, "--format", "svg", cwd=tmp_path, records=False)
    assert p.returncode == 0, p.stderr
    assert (moved.parent / "fig9_numerical.svg").exists()
    twin = run_info(moved.parent / "numerical.mcap")
    assert twin["pace"] == "simulate" and twin["steps"] == 3000


def test_simulate_recording_gets_the_figures_that_make_sense(runs, tmp_path):
    out = tmp_path / "sim"
    p = rths("report", runs["sim"], "--out", out)
    assert p.returncode == 0, p.stderr
    made = {f.stem for f in out.glob("*.png")}
    assert made == {"response", "hysteresis", "amd"}
    p = rths("replay", runs["sim"])
    assert p.returncode == 0 and "nothing to verify" in p.stdout


def test_titles_name_case_record_scale_and_pace(runs):
    t = case_title(load_signals(runs["off"]))
    assert t == "takatori10_nocontrol — takatori × 0.1, AMD off, pace afap"
