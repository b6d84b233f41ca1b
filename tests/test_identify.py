"""rths.identify: step test on the emulators, FOPDT fits, proposed gains."""

import json

import numpy as np
import pytest

from rths.identify import add_identify_parser, fit_least_squares, fit_tangent, fopdt_step, identify
from rths_core.config import Config, load_config


def test_default_emulator_gives_the_papers_l_and_t():
    res = identify(Config())
    assert res["L_s"] == pytest.approx(0.014, rel=0.10)
    assert res["T_s"] == pytest.approx(0.030, rel=0.10)
    assert res["gain"] == pytest.approx(1.0, rel=0.01)
    ls = res["least_squares"]
    assert ls["L_s"] == pytest.approx(0.014, rel=0.02)
    assert ls["T_s"] == pytest.approx(0.030, rel=0.02)
    # the paper's rule: P = 0.9 T / L ~ 1.93, Ti = L / 0.3 ~ 0.047 s
    assert res["P"] == pytest.approx(1.93, rel=0.10)
    assert res["Ti_s"] == pytest.approx(0.047, rel=0.10)
    assert res["Td_s"] == 0.0
    # TSC lead = delay left by the PID alone; with it the residual is small
    assert 0.010 < res["tsc_tau_s"] < 0.035
    assert abs(res["residual_delay_2hz_s"]) < 0.005


def test_fits_recover_a_known_fopdt():
    t = np.arange(0, 0.6, 1e-4)
    y = fopdt_step(t, 2.0, 0.020, 0.050)
    tan = fit_tangent(t, y)
    assert tan["gain"] == pytest.approx(2.0, rel=1e-3)
    assert tan["L_s"] == pytest.approx(0.020, rel=0.02)
    assert tan["T_s"] == pytest.approx(0.050, rel=0.02)
    ls = fit_least_squares(t, y, tan)
    assert ls["L_s"] == pytest.approx(0.020, rel=1e-3)
    assert ls["T_s"] == pytest.approx(0.050, rel=1e-3)


def test_other_plants_and_the_table():
    cfg = load_config(None, ["actuator.plant.lag_s=0.05", "actuator.plant.dead_time_s=0.02",
                             "actuator.plant.gain=0.8"])
    res = identify(cfg)
    assert res["least_squares"]["T_s"] == pytest.approx(0.05, rel=0.02)
    assert res["gain"] == pytest.approx(0.8, rel=0.01)
    assert res["P"] == pytest.approx(0.9 * 0.05 / (0.8 * 0.02), rel=0.1)
    tab = identify(Config(), "table")
    assert 0.005 < tab["L_s"] < 0.03 and tab["T_s"] > 0


def test_cli_writes_json(tmp_path):
    import argparse
    ap = argparse.ArgumentParser()
    add_identify_parser(ap.add_subparsers())
    out = tmp_path / "id.json"
    args = ap.parse_args(["identify", "--json", str(out)])
    assert args.fn(args) == 0
    d = json.loads(out.read_text())
    for k in ("L_s", "T_s", "gain", "P", "Ti_s", "Td_s", "tsc_tau_s", "least_squares"):
        assert k in d
    assert d["convention"].startswith("physical delay: the measurement at t_k")


def test_cli_takes_any_site_and_names_the_sites_of_a_wrong_one(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    two = root / "examples" / "mdof" / "two_story_two_actuators.toml"
    for cmd in ("identify", "delay"):
        bad = subprocess.run([sys.executable, "-m", "rths.cli", cmd, str(two), "--slave",
                              "actuator"], capture_output=True, text=True, cwd=root)
        assert bad.returncode == 1
        assert "not a site of this config (sites: story1, story2)" in bad.stderr
        assert "Traceback" not in bad.stderr
    ok = identify(load_config(two), "story2")  # a site named other than actuator
    assert ok["L_s"] == pytest.approx(0.014, rel=0.05)
    # no --slave: the config's first actuator site (it used to default to "actuator")
    for cmd in ("identify", "delay"):
        r = subprocess.run([sys.executable, "-m", "rths.cli", cmd, str(two), "--json",
                            str(tmp_path / f"{cmd}.json")],
                           capture_output=True, text=True, cwd=root)
        assert r.returncode == 0, r.stderr
        assert "story1" in r.stdout and "not a site" not in r.stderr
