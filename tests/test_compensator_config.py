"""The compensator as a discriminated union (rths_core/compensator_config.py): each kind's
fields only, and the legacy flat form (TOML keys, ``--set`` overrides, the JSON dumps of older
recordings) upgraded to it."""

import json
from pathlib import Path

import pytest

from recordings.mcap_reader import read_metadata
from rths_core.compensator_config import (
    AtsCompensator,
    FilteredAtsCompensator,
    LeadPiCompensator,
    ModelFfCompensator,
    TscCompensator,
)
from rths_core.config import Config, ConfigError, PidConfig, load_config, validate_config
from rths_core.numerics.control import Tracker

GOLDEN = Path(__file__).parent / "data" / "golden_states.mcap"
CTRL = "sites.actuator.controller"


def _comp(cfg: Config, site: str = "actuator"):
    return cfg.sites[site].controller.compensator


def test_the_default_is_tsc_order_1_at_7_ms_and_the_table_leads_12_ms():
    cfg = Config()
    assert _comp(cfg) == TscCompensator(order=1, tau_s=0.007)
    assert _comp(cfg, "table") == TscCompensator(order=1, tau_s=0.012)


def test_each_kind_has_its_own_fields_only():
    with pytest.raises(ValueError, match="window_s"):
        PidConfig(compensator={"kind": "tsc", "window_s": 1.0})
    with pytest.raises(ValueError, match="order"):
        LeadPiCompensator(order=1)
    with pytest.raises(ValueError, match="does not match any of the expected tags"):
        PidConfig(compensator={"kind": "smith"})
    with pytest.raises(ValueError, match="lower bound 2.0 exceeds upper bound 0.5"):
        AtsCompensator(a0_bounds=(2.0, 0.5))
    with pytest.raises(ValueError, match="rates must be >= 0"):
        FilteredAtsCompensator(rate_per_s=(0.5, -1.0, 0.0))
    with pytest.raises(ValueError, match="needs coeffs: 2 to 4"):
        ModelFfCompensator(coeffs=(1.0,))
    with pytest.raises(ValueError, match="greater than 1"):
        LeadPiCompensator(gain=1.0)


FLAT_TOML = """
[sites.actuator]
kind = "actuator"
[sites.actuator.controller]
compensator = "ats_filtered"
tsc_order = 2             # of the TSC: dropped, the ATS never read it
tsc_tau_s = 0.02          # the ATS's a1 start
ats_window_s = 2.0
ats_a1_bounds_s = [0.0, 0.05]
ats_filter_hz = 15.0
lead_gain = 30.0          # of lead_pi: checked, dropped
[sites.table]
kind = "table"
[sites.table.controller]
p_gain = 1.5
tsc_order = 2
tsc_tau_s = 0.015
"""


def test_a_toml_of_the_flat_form_loads_in_the_new_shape(tmp_path):
    f = tmp_path / "flat.toml"
    f.write_text(FLAT_TOML)
    cfg = load_config(f)
    assert _comp(cfg) == FilteredAtsCompensator(a1_init_s=0.02, window_s=2.0,
                                                a1_bounds_s=(0.0, 0.05), filter_hz=15.0)
    assert _comp(cfg, "table") == TscCompensator(order=2, tau_s=0.015)
    assert cfg.sites["table"].controller.p_gain == 1.5


def test_the_vrths_example_in_the_flat_form_is_the_example(tmp_path, monkeypatch):
    new = Path(__file__).parents[1] / "examples" / "benchmarks" / "vrths" / "case1.toml"
    text = new.read_text()
    flat = text.replace('[sites.actuator.controller.compensator]\nkind = "lead_pi"\n'
                        'gain = 50.8316 ', 'compensator = "lead_pi"\nlead_gain = 50.8316 ')
    flat = flat.replace("\npole_rad_s = 8570.397", "\nlead_pole_rad_s = 8570.397")
    assert "lead_gain" in flat and "[sites.actuator.controller.compensator]" not in flat
    f = tmp_path / "case1_flat.toml"
    f.write_text(flat)
    monkeypatch.setenv("RTHS_VRTHS", str(tmp_path))  # the matrices file is not read here
    sets = ['model.n_dof=3']
    a, b = load_config(f, sets), load_config(new.resolve(), sets)
    assert _comp(a) == _comp(b) == LeadPiCompensator(gain=50.8316, pole_rad_s=8570.397)
    assert a.sites == b.sites


def test_an_override_on_a_flat_key_sets_the_field_it_names(tmp_path):
    assert _comp(load_config(None, [f"{CTRL}.tsc_tau_s=0.02"])) == TscCompensator(tau_s=0.02)
    assert _comp(load_config(None, [f"{CTRL}.tsc_order=0"])) == TscCompensator(order=0)
    # on a file of the new shape the flat key lands in its compensator table
    f = tmp_path / "new.toml"
    f.write_text('[sites.actuator]\nkind = "actuator"\n[sites.actuator.controller]\n'
                 'compensator = { kind = "ats", window_s = 2.0 }\n')
    assert _comp(load_config(f, [f"{CTRL}.tsc_tau_s=0.03"])) == AtsCompensator(
        window_s=2.0, a1_init_s=0.03)
    # the legacy name of a kind switches to it (its other fields at their defaults)
    assert _comp(load_config(f, [f'{CTRL}.compensator="lead_pi"', f"{CTRL}.lead_gain=20"])
                 ) == LeadPiCompensator(gain=20.0)


def test_the_new_shape_overrides_a_field_or_the_whole_compensator(tmp_path):
    assert _comp(load_config(None, [f"{CTRL}.compensator.tau_s=0.02"])) == TscCompensator(
        tau_s=0.02)  # a table without kind is the default kind, tsc
    sets = [f'{CTRL}.compensator={{kind = "model_ff", coeffs = [1.0, 0.025]}}']
    assert _comp(load_config(None, sets)) == ModelFfCompensator(coeffs=(1.0, 0.025))
    f = tmp_path / "new.toml"
    f.write_text('[sites.actuator]\nkind = "actuator"\n[sites.actuator.controller]\n'
                 'compensator = { kind = "ats", window_s = 2.0 }\n')
    assert _comp(load_config(f, [f"{CTRL}.compensator.min_rms_m=0.001"])) == AtsCompensator(
        window_s=2.0, min_rms_m=0.001)
    with pytest.raises(ConfigError, match=r"compensator\.tsc\.window_s.*not permitted"):
        load_config(f, [f'{CTRL}.compensator.kind="tsc"'])  # its ATS fields stay: replace it


def test_a_flat_key_of_another_kind_is_checked_then_dropped():
    cfg = load_config(None, [f"{CTRL}.ats_window_s=3.0"])
    assert _comp(cfg) == TscCompensator()
    with pytest.raises(ConfigError, match="ats_a0_bounds: lower bound 2.0 exceeds"):
        load_config(None, [f"{CTRL}.ats_a0_bounds=[2.0, 0.5]"])
    with pytest.raises(ConfigError, match="model_coeffs: .*valid"):
        load_config(None, [f'{CTRL}.model_coeffs="abc"'])
    with pytest.raises(ValueError, match="tsc_order is the legacy flat form of "
                                         r"compensator\.order \(kind 'tsc'\)"):
        PidConfig(tsc_order=0)  # in code: the new shape only


def test_an_old_recordings_config_dump_loads_in_the_new_shape():
    """The golden recording's metadata: a JSON dump of the flat form (every field)."""
    data = json.loads(read_metadata(GOLDEN)["config"]["json"])
    old = data["sites"]["actuator"]["controller"]
    assert old["compensator"] == "tsc" and "tsc_tau_s" in old and "ats_window_s" in old
    cfg = validate_config(data, "golden")
    assert _comp(cfg) == TscCompensator(order=1, tau_s=0.007)
    assert _comp(cfg, "table") == TscCompensator(order=1, tau_s=0.012)
    # the same dump of an ATS run: the TSC's tau was the ATS's a1 start
    data["sites"]["table"]["controller"].update(compensator="ats", ats_window_s=0.5)
    cfg = validate_config(data, "golden")
    assert _comp(cfg, "table") == AtsCompensator(a1_init_s=0.012, window_s=0.5)
    # and the new dump reloads to the same config
    assert validate_config(json.loads(cfg.model_dump_json()), "again") == cfg


def test_the_tracker_runs_each_kind_from_its_fields():
    dt = 1e-3
    ats = Tracker(PidConfig(compensator=AtsCompensator(a1_init_s=0.02, window_s=0.5)), dt)
    assert ats.tsc is None and ats.alt is None and ats.ats.a1 == 0.02 and ats.ats._w == 500
    tsc = Tracker(PidConfig(enabled=False, compensator=TscCompensator(order=1, tau_s=0.01)), dt)
    tsc.step(0.0, 0.0)
    assert tsc.step(1e-3, 0.0) == pytest.approx(1e-3 + 1e-3 / dt * 0.01)  # r + r' tau
    assert tsc.ats is None and tsc.alt is None
