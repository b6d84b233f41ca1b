"""Every slave's limit aborts the test: real runs (``rths.orchestrate.run_distributed``: four
OS processes over Zenoh on loopback, afap) with one limit set low enough to trip early; the
summary names the site and the limit, exit code 2, the other slave acknowledges the abort.
The lead-in is 0.1 s so the record moves the structure from step ~50 on."""

from __future__ import annotations

import pytest

from rths.orchestrate import run_distributed
from rths_core.config import load_config

CASES = {  # name: (--set overrides, the words the abort reason must hold)
    "actuator-stroke": (["sites.actuator.plant.stroke_m=0.0002"],
                        "actuator at its limits (stroke"),
    "actuator-velocity": (["sites.actuator.plant.max_velocity_mps=0.002"],
                          "actuator at its limits (target refused, velocity"),
    "actuator-jump": (["sites.actuator.plant.max_step_m=2e-6"],
                      "actuator at its limits (target refused, per-step jump"),
    "actuator-force": (["sites.actuator.plant.max_force_n=500"],
                       "actuator at its limits (force"),
    "table-stroke": (["sites.table.plant.stroke_m=0.0005"], "table at its limits (stroke"),
    "table-velocity": (["sites.table.plant.max_velocity_mps=0.005"],
                       "table at its limits (target refused, velocity"),
    "table-acceleration": (["sites.table.plant.max_accel_mps2=0.05"],
                           "table at its limits (target refused, acceleration"),
    "amd-limit-sensor": (["sites.table.amd.limit_sensor_m=0.0005",
                          "amd_control.abort_on_limit_sensor=true"],
                         "AMD limit sensor of table tripped"),
}

pytestmark = pytest.mark.fault  # a row of the fault matrix (make faults)


@pytest.mark.parametrize("case", list(CASES))
def test_limit_aborts_the_test(tmp_path, case, figure):
    sets, words = CASES[case]
    cfg = load_config(None, ["run.duration_s=2", "ground_motion.pad_s=0.1",
                             f"run.out_dir='{tmp_path}'", f"run.name='{case}'", *sets])
    code, s = run_distributed(cfg, pace="afap", quiet=True)
    print(f"{case}: {s['abort_reason']!r} after {s['steps']} steps; acks {s['abort_acks']}")
    assert code == 2 and s["status"] == "aborted", s["abort_reason"]
    assert words in s["abort_reason"], s["abort_reason"]
    assert 0 < s["steps"] < 1000
    figure(f"slave limit: {case}", "aborted at step", s["steps"], "steps", worse="low")
    # every slave acknowledged (an empty dict would pass a subset test: check the names too)
    assert sorted(s["abort_acks"]) == ["actuator", "table"], s["abort_acks"]
    assert set(s["abort_acks"].values()) <= {"safing", "safe"}, s["abort_acks"]
    assert s["exit_codes"] == {"recorder": 0, "actuator": 2, "table": 2, "master": 2}
    assert s["recording"]["lost"] == 0
