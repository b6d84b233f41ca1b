"""Pure numerical simulation of the paper's cases (ideal actuators, no network)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from recordings.mcap_reader import read_messages
from rths.simulation import simulate
from rths_core.config import load_config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper"
RECORDS = Path(os.environ.get("RTHS_RECORDS", "/work/shared/ground_motions"))


def sim(name, *sets, out=None):
    cfg = load_config(PAPER / f"{name}.toml", [f"ground_motion.records_dir='{RECORDS}'", *sets])
    return simulate(cfg, out)


def test_amd_lowers_drift_and_floor_acceleration_el_centro_20():
    with_amd, _ = sim("elcentro20_amd")
    without, _ = sim("elcentro20_nocontrol")
    assert with_amd["status"] == without["status"] == "completed"
    assert with_amd["peak_drift_m"] < 0.95 * without["peak_drift_m"]
    assert with_amd["peak_abs_floor_accel_mps2"] < 0.95 * without["peak_abs_floor_accel_mps2"]
    # the design estimate for El Centro 20 %: drift ~ 12 mm, AMD stroke ~ 0.1 m
    assert 0.006 < without["peak_drift_m"] < 0.018
    assert 0.05 < with_amd["peak_amd_stroke_m"] < 0.2


@pytest.mark.skipif(not (RECORDS / "kobe_takatori_1995_ns.csv").exists(),
                    reason="the shared ground-motion records are not on this machine")
def test_takatori_from_the_records_folder():
    with_amd, _ = sim("takatori10_amd")
    without, _ = sim("takatori10_nocontrol")
    assert with_amd["status"] == "completed"
    assert with_amd["peak_drift_m"] < without["peak_drift_m"]


def test_simulate_writes_the_same_messages(tmp_path):
    summary, rec = sim("elcentro20_amd", "run.duration_s=7", out=tmp_path / "s.mcap")
    n = summary["steps"]
    types = {}
    for m in read_messages(tmp_path / "s.mcap"):
        types[m.msg_type] = types.get(m.msg_type, 0) + 1
    # per step a Target and a Feedback per site and a State; the run's end as a Control; per
    # site the monitors every 0.1 s of simulated time (50 steps, the first after step 1)
    # and a final one (issue 21)
    q = 2 * ((n - 1) // 50 + 1)
    assert types == {"Target": 2 * n, "Feedback": 2 * n, "State": n, "Control": 1,
                     "Quality": q}
    assert summary["recording"]["messages"] == 5 * n + 1 + q


def test_cli_simulate_and_unknown_record(tmp_path):
    out = subprocess.run([sys.executable, "-m", "rths.cli", "simulate",
                          str(PAPER / "elcentro20_amd.toml"), "--set", "run.duration_s=6",
                          "--out", str(tmp_path / "a.mcap"), "--summary",
                          str(tmp_path / "a.json")], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    s = json.loads((tmp_path / "a.json").read_text())
    assert s["pace"] == "simulate" and s["status"] == "completed"
    bad = subprocess.run([sys.executable, "-m", "rths.cli", "simulate", "--set",
                          "ground_motion.record='no_such_quake'"], capture_output=True,
                         text=True, cwd=ROOT, env={**os.environ, "RTHS_RECORDS": str(tmp_path)})
    assert bad.returncode == 1
    assert "no_such_quake" in bad.stderr


@pytest.mark.fault
def test_a_failed_simulation_leaves_nothing_that_blocks_a_retry(tmp_path, monkeypatch):
    """A simulation that fails half-way (here: its progress callback raises at step 500)
    removes its partial recording; the retry into the same file works."""
    # progress every step, not every 0.25 s of wall time: a fast machine runs the 2,000 steps
    # in less than 0.25 s and never calls it (CI did: "DID NOT RAISE")
    import functools

    import rths_master.local as local
    monkeypatch.setattr(local, "Driver", functools.partial(local.Driver, progress_every_s=0.0))
    out = tmp_path / "retry.mcap"
    cfg = load_config(PAPER / "elcentro20_amd.toml",
                      [f"ground_motion.records_dir='{RECORDS}'", "run.duration_s=4"])

    def fail(seq, n):
        if seq >= 500:
            raise RuntimeError("disk pulled")

    with pytest.raises(RuntimeError, match="disk pulled"):
        simulate(cfg, out, progress=fail)
    assert not out.exists()
    summary, _ = simulate(cfg, out)
    assert summary["status"] == "completed"
    from recordings.info import run_info
    d = run_info(out)
    assert d["status"] == "completed" and d["steps"] == summary["steps"] == 2000
    with pytest.raises(FileExistsError):  # created exclusively: never over another's file
        simulate(cfg, out)
    assert run_info(out)["steps"] == 2000


@pytest.mark.fault
def test_amd_limit_trip_is_in_the_printed_summary(tmp_path):
    """El Centro x 0.8 with the AMD: the AMD goes past its limit sensor and onto the stoppers;
    the run completes, and the printed summary's status line and a row say so."""
    out = subprocess.run([sys.executable, "-m", "rths.cli", "simulate",
                          str(PAPER / "elcentro80_amd.toml"), "--out", str(tmp_path / "a.mcap"),
                          "--summary", str(tmp_path / "a.json")], capture_output=True,
                         text=True, cwd=ROOT, env={**os.environ, "COLUMNS": "200"})
    # the AMD on its stoppers is a saturation: the test completed but is invalid (exit 4,
    # issue 21), the verdict names it
    assert out.returncode == 4, out.stderr
    s = json.loads((tmp_path / "a.json").read_text())
    assert s["verdict"]["verdict"] == "invalid" and "saturation (table)" in s["verdict"]["deciding"]
    trip = s["limit_trips"][0]
    assert trip["site"] == "table" and trip["step"] == s["amd_limit_tripped_step"]
    assert trip["peak_stroke_m"] > 0.395
    text = " ".join(out.stderr.split())
    assert f"completed — AMD limit sensor of table tripped at step {trip['step']}" in text
    assert "limit tripped" in text and "> 395 mm" in text
