"""Site kinds as units: the spec (rths_core.site_kinds) and the master's registry
(rths_master.kinds) cover every kind the config knows; the config's location checks go
through the spec; the summary's named sections."""

from pathlib import Path

import pytest

from rths_core.config import SITE_KINDS, ConfigError, load_config
from rths_core.site_kinds import SPECS, spec
from rths_master.kinds import KINDS, kind_of
from rths_master.summary import SECTIONS, with_sections

THREE = Path(__file__).resolve().parents[1] / "examples" / "mdof" / "three_story_amd.toml"


def test_every_config_kind_has_a_spec_and_a_master_entry():
    assert set(SPECS) == set(SITE_KINDS) == set(KINDS)
    cfg = load_config(THREE)
    assert spec("actuator").dofs(cfg.sites["actuator"]) == (0, -1)  # story 1: over the ground
    assert spec("table").dofs(cfg.sites["table"]) == (2, -1)  # floor 3
    assert spec("actuator").tested_story(cfg.sites["actuator"]) == 0
    assert spec("table").tested_story(cfg.sites["table"]) is None
    assert kind_of(cfg.sites["table"]) is KINDS["table"]
    with pytest.raises(ValueError, match="unknown site kind 'crane' \\(known: actuator, table\\)"):
        spec("crane")


def test_the_location_checks_come_from_the_spec():
    with pytest.raises(ConfigError, match=r"sites.table.floor = 4: the model has 3 floor\(s\)"):
        load_config(THREE, ["sites.table.floor=4"])
    with pytest.raises(ConfigError, match=r"sites.actuator.story = 4: the model has 3 stories"):
        load_config(THREE, ["sites.actuator.story=4"])
    # two tables may reproduce the same floor; two actuators may not test the same story
    cfg = load_config(THREE, ['sites.t2.kind="table"', "sites.t2.floor=3"])
    assert cfg.site_names("table") == ["table", "t2"]


def test_summary_sections_are_named():
    s = with_sections({"latency": {"budget_ms": 1.7}}, latency={"overruns": 0},
                      master={"late_targets": {}}, run={"run_id": "x"}, recording=None)
    assert s == {"latency": {"budget_ms": 1.7, "overruns": 0}, "late_targets": {},
                 "run_id": "x"}
    assert "security" in SECTIONS
    with pytest.raises(ValueError, match="unknown summary section 'extra'"):
        with_sections({}, extra={})
