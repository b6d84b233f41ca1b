"""rths report on real recordings: the figures of an RTHS run, a comparison as PDF, the
numerical twin for Fig. 9 from the recording alone, and the figures a simulate run gets."""

import shutil

import pytest
from rths_cli_helpers import rths

from recordings.info import run_info
from recordings.signals import load_signals
from rths.report import case_title


@pytest.fixture(scope="module")
def runs(tmp_path_factory, recorded):
    tmp = tmp_path_factory.mktemp("report")
    return {"amd": recorded(tmp, "amd"), "off": recorded(tmp, "off", "takatori10_nocontrol"),
            "sim": recorded(tmp, "sim", simulate=True)}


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
    assert not list(out.glob("link_*"))  # lockstep: no link figure


def test_fig9_from_a_moved_recording_alone(runs, tmp_path):
    moved = tmp_path / "elsewhere" / "amd.mcap"
    moved.parent.mkdir()
    shutil.copy(runs["amd"], moved)
    p = rths("report", moved, "--format", "svg", cwd=tmp_path, records=False)
    assert p.returncode == 0, p.stderr
    figs = moved.parent / "amd.figures"  # the recording's own folder of figures
    assert (figs / "fig9_numerical.svg").exists()
    twin = run_info(figs / "numerical.mcap")
    assert twin["pace"] == "simulate" and twin["steps"] == 3000
    # again (the twin is made anew), and a run of another model in the same folder: its
    # figures go to its own folder, nothing of the first is overwritten or picked up
    p = rths("report", moved, "--format", "svg", cwd=tmp_path, records=False)
    assert p.returncode == 0, p.stderr
    other = moved.parent / "sim.mcap"
    shutil.copy(runs["sim"], other)
    before = {f.name: f.stat().st_mtime_ns for f in figs.iterdir()}
    p = rths("report", other, "--format", "svg", cwd=tmp_path, records=False)
    assert p.returncode == 0, p.stderr
    assert {f.name: f.stat().st_mtime_ns for f in figs.iterdir()} == before
    assert {f.stem for f in (moved.parent / "sim.figures").glob("*.svg")} == {
        "response", "hysteresis", "amd"}


def test_a_stale_figure_of_an_earlier_report_is_removed(runs, tmp_path):
    out = tmp_path / "shared"
    out.mkdir()
    (out / "tracking.png").write_bytes(b"stale")  # e.g. of an RTHS run reported here before
    p = rths("report", runs["sim"], "--out", out)
    assert p.returncode == 0, p.stderr
    assert {f.stem for f in out.glob("*.png")} == {"response", "hysteresis", "amd"}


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
