"""Sites as data and MDOF models through the one step core: the examples run over Zenoh and
as `rths simulate`, an RTHS with ideal emulated sites equals its numerical twin, and every
driver shares the record and the safety policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from protocol.codec import decode, to_dict
from recordings.mcap_reader import read_messages
from recordings.replay import replay
from rths.inprocess import run_inprocess
from rths.orchestrate import run_distributed
from rths.simulation import simulate
from rths_core.config import ConfigError, load_config
from rths_master.ground import prepare_ground

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / "examples" / "mdof" / "three_story_amd.toml"
TWO = ROOT / "examples" / "mdof" / "two_story_two_actuators.toml"

# ideal emulated sites: no dead time, a 0.1 ms lag, the command straight to the plant (no PID,
# no TSC), a stiff table, no force correction (nothing to correct)
IDEAL_ACT = ["plant.dead_time_s=0", "plant.lag_s=1e-5", "controller.enabled=false",
             "controller.tsc_order=0"]
IDEAL_TAB = ["plant.dead_time_s=0", "plant.natural_freq_hz=400", "plant.damping_ratio=1.0",
             "controller.enabled=false", "controller.tsc_order=0"]


def _ideal(path: Path, sites: dict[str, str], *more: str):
    sets = ['force_correction.kind="none"', *more]
    for name, kind in sites.items():
        sets += [f"sites.{name}.{s}" for s in (IDEAL_ACT if kind == "actuator" else IDEAL_TAB)]
    return load_config(path, sets)


def test_three_story_rths_with_ideal_sites_equals_its_numerical_twin():
    # AMD off: a physical table following a 2 ms staircase has acceleration spikes, and the
    # AMD's reaction carries m_d times them, so no emulated table is ideal for the AMD
    cfg = _ideal(THREE, {"actuator": "actuator", "table": "table"}, "run.duration_s=20",
                 "amd_control.enabled=false")
    s_rths, r_rths = run_inprocess(cfg)
    s_num, r_num = simulate(cfg)
    assert s_rths["status"] == s_num["status"] == "completed"
    n = s_rths["steps"] + 1
    x_r, x_n = r_rths.x[:n], r_num.x[:n]
    assert np.abs(x_n).max() > 5e-3  # a real response, not a quiet run
    assert np.linalg.norm(x_r - x_n) / np.linalg.norm(x_n) < 0.01
    for a, b in zip(s_rths["per_story"], s_num["per_story"], strict=True):
        assert a["peak_drift_m"] == pytest.approx(b["peak_drift_m"], rel=0.01)


def test_three_story_has_three_stories_and_the_amd_on_the_roof():
    cfg = load_config(THREE)
    s, rec = simulate(cfg)
    assert [p["story"] for p in s["per_story"]] == [1, 2, 3]
    assert s["peak_drift_m"] == max(p["peak_drift_m"] for p in s["per_story"])
    # the AMD acts on the roof only, and the table follows the roof's absolute motion
    assert np.abs(rec.control[:, 2]).max() > 0 and not rec.control[:, :2].any()
    _, zg = prepare_ground(cfg)
    n = s["steps"] + 1
    assert np.array_equal(rec.tgt("table", "disp_m")[1:n], rec.x[1:n, 2] + zg[1:n])
    # with AMD control on the roof the building's peak drift and acceleration are lower
    s0, _ = simulate(load_config(THREE, ["amd_control.enabled=false"]))
    assert s["peak_drift_m"] < 0.9 * s0["peak_drift_m"]
    assert s["peak_abs_floor_accel_mps2"] < s0["peak_abs_floor_accel_mps2"]


def test_sites_config_errors_are_clear():
    with pytest.raises(ConfigError, match=r"sites.actuator.story = 4: the model has 3 stories"):
        load_config(THREE, ["sites.actuator.story=4"])
    with pytest.raises(ConfigError, match="more than one actuator site on story"):
        load_config(TWO, ["sites.story2.story=1"])
    with pytest.raises(ConfigError, match="not a usable site name"):
        load_config(None, ['sites.master.kind="actuator"'])
    with pytest.raises(ConfigError, match="sites"):
        load_config(None, ['sites.lab3.kind="crane"'])


@pytest.mark.parametrize("path", [THREE, TWO], ids=["three_story_amd", "two_story_two_actuators"])
def test_mdof_examples_run_end_to_end_over_zenoh(path, tmp_path):
    cfg = load_config(path, ["run.duration_s=4", f"run.out_dir={tmp_path}"])
    code, s = run_distributed(cfg, pace="afap", out=tmp_path / "r.mcap",
                              summary=tmp_path / "s.json", quiet=True)
    assert code == 0, s.get("abort_reason")
    assert s["status"] == "completed" and s["steps"] == 2000
    assert s["recording"]["lost"] == 0
    assert set(s["tracking"]) == set(cfg.sites)
    # exactly one Target and one Feedback per site and step, one State per step, per-DOF lists
    n: dict[tuple[str, str], int] = {}
    ndof = cfg.n_dof
    for m in read_messages(tmp_path / "r.mcap"):
        site = m.topic.split("/")[2]
        n[(site, m.msg_type)] = n.get((site, m.msg_type), 0) + 1
        if m.msg_type == "State":
            d = to_dict(decode(m.payload))
            assert len(d["disp_m"]) == ndof and len(d["force_meas_n"]) == len(cfg.sites)
    for site in cfg.sites:
        assert n[(site, "Target")] == n[(site, "Feedback")] == 2000
    assert n[("master", "State")] == 2000
    # the same step core on the recorded forces reproduces the states bit for bit
    rep = replay(tmp_path / "r.mcap")
    assert rep.steps == 2000 and rep.mismatches == 0
    # and the network run equals the in-process driver of the same config
    s_in, rec = run_inprocess(cfg)
    x_net = [to_dict(decode(m.payload))["disp_m"] for m in read_messages(tmp_path / "r.mcap")
             if m.msg_type == "State"]
    assert np.array_equal(np.array(x_net), rec.x[1:2001])
