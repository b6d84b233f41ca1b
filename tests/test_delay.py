"""rths.delay_test on the actuator slave's loop (the daemon's code)."""

import json

import pytest

from rths.delay_test import add_delay_parser, delay_report, sine_delay, uncompensated
from rths_core.config import Config


@pytest.mark.parametrize("freq_hz", [1.0, 1.5, 2.0])
def test_uncompensated_delay_is_the_papers(freq_hz):
    d = sine_delay(uncompensated(Config()), "actuator", freq_hz)
    assert 0.038 <= d["delay_xcorr_s"] <= 0.050
    assert d["delay_fd_s"] == pytest.approx(d["delay_xcorr_s"], abs=0.002)


@pytest.mark.parametrize("freq_hz", [1.0, 1.5, 2.0])
def test_pid_tsc_leaves_a_residual_like_the_papers(freq_hz):
    d = sine_delay(Config(), "actuator", freq_hz)
    assert d["delay_xcorr_s"] <= 0.018
    assert d["delay_xcorr_s"] >= 0.008  # the residual the HPF is there for (paper: 0.014 s)
    assert d["amp_ratio"] == pytest.approx(1.0, abs=0.05)


def test_report_and_cli(tmp_path):
    import argparse
    rep, hist = delay_report(Config(), freqs_hz=(0.5, 2.0, 5.0))
    assert [s["freq_hz"] for s in rep["sine"]] == [0.5, 2.0, 5.0]
    r = rep["random"]
    assert 0.030 < r["delay_uncompensated_s"] < 0.050
    assert r["delay_compensated_s"] < 0.018
    assert r["amp_ratio_compensated"] > r["amp_ratio_uncompensated"]
    ap = argparse.ArgumentParser()
    add_delay_parser(ap.add_subparsers())
    out, fig = tmp_path / "d.json", tmp_path / "d.png"
    args = ap.parse_args(["delay", "--json", str(out), "--figure", str(fig)])
    assert args.fn(args) == 0
    d = json.loads(out.read_text())
    for k in ("freq_hz", "delay_uncompensated_s", "delay_compensated_s",
              "amp_ratio_uncompensated", "amp_ratio_compensated"):
        assert k in d["sine"][0]
    assert "random" in d and fig.stat().st_size > 10_000
