"""Every figure of ``rths report`` and ``rths diff`` rendered from real recordings, and read
back: every axis label ends with its unit in brackets, symbols are mathtext (no ASCII
pseudo-math), no legend lies on an axes' data area, and vector output is vector."""

import re

import pytest
from rths_cli_helpers import REALTIME

from recordings.diff import diff_runs
from rths import figure_style
from rths.diff_figure import diff_figure
from rths.report import LOOP_SIGN, make_report
from rths_core.units import LAB, SI

UNIT = re.compile(r"\[[^\[\]]+\]$")
PSEUDO_MATH = ("''", "f~", "x'", "-G x'")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, recorded):
    tmp = tmp_path_factory.mktemp("figures")
    return {"amd": recorded(tmp, "amd"), "off": recorded(tmp, "off", "takatori10_nocontrol"),
            "sim": recorded(tmp, "sim", simulate=True),
            "rt": recorded(tmp, "rt", "takatori10_amd", *REALTIME)}


@pytest.fixture
def drawn(monkeypatch):
    """Every figure saved through figure_style.save: name -> what a reader sees in it."""
    seen = {}
    save = figure_style.save

    def spy(fig, path, title=None):
        if title:
            fig.suptitle(title)  # the layout as saved (save sets the same title)
        fig.canvas.draw()
        axes = []
        for ax in fig.axes:  # boxes in display pixels, frozen (savefig changes the dpi)
            leg = ax.get_legend()
            axes.append({"x": ax.get_xlabel(), "y": ax.get_ylabel(), "title": ax.get_title(),
                         "box": ax.get_window_extent().frozen(),
                         "legend": None if leg is None else leg.get_window_extent().frozen()})
        seen[path.stem] = {"axes": axes, "sup": fig._supxlabel.get_text()
                           if fig._supxlabel else ""}
        return save(fig, path, title)

    monkeypatch.setattr(figure_style, "save", spy)
    return seen


def _check(name, fig):
    for ax in fig["axes"]:
        for which in ("x", "y"):
            text = ax[which].replace("\n", " ").strip()
            if text:  # shared axes leave the inner x labels empty
                assert UNIT.search(text), f"{name}: {which} label {text!r} has no [unit]"
                assert not any(p in text for p in PSEUDO_MATH), (name, text)
        assert not any(p in ax["title"] for p in PSEUDO_MATH), (name, ax["title"])
        if ax["legend"] is not None:
            assert not ax["legend"].overlaps(ax["box"]), f"{name}: a legend covers the data"


def test_every_report_figure_has_units_and_clear_legends(runs, tmp_path, drawn):
    files = make_report(runs["amd"], tmp_path / "fig",
                        compare=[runs["sim"], runs["off"], runs["rt"]])
    names = {f.stem for f in files if f.suffix == ".png"}
    assert names == {"quality", "response", "tracking", "hysteresis", "amd", "latency",
                     "fig9_numerical",
                     "fig10_control", "compare"}
    assert set(drawn) == names
    for name, fig in drawn.items():
        _check(name, fig)
    assert drawn["hysteresis"]["sup"] == LOOP_SIGN  # what the sign of an area means
    y = [a["y"] for a in drawn["response"]["axes"]]
    assert y[0] == "drift $x$ [mm]" and y[2] == "restoring force $R$ [kN]"
    titles = " ".join(a["title"] for a in drawn["hysteresis"]["axes"])
    assert r"$\tilde f_m$ vs $x_r$" in titles and "loop area" in titles


def test_si_figures_say_si_units(runs, tmp_path, drawn):
    make_report(runs["sim"], tmp_path / "si", units="si", fmt="svg")
    assert set(drawn) == {"response", "hysteresis", "amd"}
    for name, fig in drawn.items():
        _check(name, fig)
    assert drawn["response"]["axes"][0]["y"] == "drift $x$ [m]"
    assert drawn["amd"]["axes"][2]["y"] == "physical force [N]"
    assert (tmp_path / "si" / "response.svg").read_bytes().lstrip().startswith(b"<?xml")


def test_diff_figure(runs, tmp_path, drawn):
    d = diff_runs(runs["amd"], runs["rt"])
    for units, fmt in ((LAB, "pdf"), (SI, "png")):
        path = diff_figure(d, tmp_path / f"diff.{fmt}", units)
        assert path.stat().st_size > 1000
        _check("diff", drawn["diff"])
    assert (tmp_path / "diff.pdf").read_bytes()[:4] == b"%PDF"
    ys = [a["y"] for a in drawn["diff"]["axes"]]
    assert "drift, story 1 [m]" in ys and "B − A [N]" in ys
