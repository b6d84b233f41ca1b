"""recordings.signals takes a site's kind, index and DOF from the recording's stored config,
never from its name; a site the recording lacks is a clear error."""

import os
from pathlib import Path

import numpy as np
import pytest

from recordings.signals import amd_force_scale, disp_scale, load_signals
from rths.simulation import simulate
from rths_core.config import read_config_data, validate_config

ROOT = Path(__file__).resolve().parents[1]
RECORDS = Path(os.environ.get("RTHS_RECORDS", "/work/shared/ground_motions"))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    data = read_config_data(ROOT / "examples" / "mdof" / "three_story_amd.toml")
    sites = data["sites"]
    # names that are no kind: the column must come from the config (roof = floor 3)
    data["sites"] = {"column": sites["actuator"], "roof": sites["table"]}
    data["sites"]["roof"]["amd_force_scale"] = 2.5
    data.setdefault("ground_motion", {})["records_dir"] = str(RECORDS)
    data.setdefault("run", {})["duration_s"] = 8.0
    cfg = validate_config(data)
    out = tmp_path_factory.mktemp("sig") / "s.mcap"
    summary, rec = simulate(cfg, out)
    return load_signals(out), summary, rec


def test_kind_index_and_dof_come_from_the_stored_config(run):
    sig, summary, rec = run
    n = summary["steps"] + 1
    assert sig.sites == ["column", "roof"]
    assert sig.kind("roof") == "table" and sig.sites_of("actuator") == ["column"]
    # the roof is floor 3: the AMD force on the model is control_n[2], not column 0
    np.testing.assert_array_equal(sig.amd_force_model_n()[1:n], rec.control[1:n, 2])
    assert np.any(rec.control[1:n, 2])
    np.testing.assert_array_equal(sig.force_meas_n()[1:n], rec.fb("column", "force_n")[1:n])
    np.testing.assert_array_equal(sig.amd_stroke_m("roof")[1:n],
                                  rec.fb("roof", "amd_stroke_m")[1:n])
    assert amd_force_scale(sig) == 2.5
    assert disp_scale(sig) == sig.site_config("column").get("disp_scale", 0.5)


def test_an_unknown_site_is_an_error(run):
    sig, _, _ = run
    for read in (sig.rtt_ns, sig.misses, sig.force_meas_n, sig.kind, sig.amd_stroke_m):
        with pytest.raises(ValueError, match="'table' is not in this recording's config"):
            read("table")
    with pytest.raises(ValueError, match="'roof' is a table site, not a actuator"):
        sig.force_meas_n("roof")
