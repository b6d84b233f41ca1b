"""The paper's findings on the emulated system, in-process (rths.inprocess: the master's model
and both slaves' loops step for step, as in the distributed afap run, without a network).

Loops on the specimen (disp = deformation delta, force = specimen force):
true f_m vs x_m (measured), uncorrected f_m vs x_r (target), corrected f~_m vs x_r.
"""

from pathlib import Path

import pytest

from rths.inprocess import run_inprocess
from rths_core.config import load_config
from rths_core.metrics import loop_area

GM = 'ground_motion.records_dir="/work/shared/ground_motions"'
pytestmark = pytest.mark.skipif(not Path("/work/shared/ground_motions").is_dir(),
                                reason="ground motions not available")

# (record, scale, AMD on): the design's six cases and the paper's Table 4
PAPER_J = {
    ("elcentro", 0.2, False): (0.5656, 0.1845, 0.04360),
    ("elcentro", 0.2, True): (0.3359, 0.1877, 0.03379),
    ("takatori", 0.1, False): (0.5416, 0.1770, 0.04683),
    ("takatori", 0.1, True): (0.3733, 0.1805, 0.04412),
    ("jma_kobe", 0.07, False): (0.6068, 0.2035, 0.04669),
    ("jma_kobe", 0.07, True): (0.3621, 0.1895, 0.03693),
}


def _run(*sets: str):
    return run_inprocess(load_config(None, [GM, *sets]))


def _loops(rec, steps):
    n = steps + 1
    dd, dm = rec.tgt("actuator", "disp_m")[:n], rec.fb("actuator", "disp_m")[:n]
    fm, fc = rec.fb("actuator", "force_n")[:n], rec.force_corr["actuator"][:n]
    return loop_area(dm, fm), loop_area(dd, fm), loop_area(dd, fc)


@pytest.mark.parametrize("scale,amd", [(0.2, True), (0.2, False), (0.5, False), (0.8, False)])
def test_hpf_brings_the_loop_close_to_the_true_one(scale, amd):
    s, rec = _run(f"ground_motion.scale={scale}", f"amd_control.enabled={str(amd).lower()}",
                  'force_correction.kind="hpf"', "force_correction.cutoff_hz=0.2")
    assert s["status"] == "completed"
    true, unc, corr = _loops(rec, s["steps"])
    assert abs(corr - true) < 0.3 * abs(unc - true)
    if scale >= 0.5:  # nonlinear range: the specimen dissipates clearly
        assert true > 1000.0 and corr > 0.5 * true
    # the residual delay the HPF works against (paper: about 0.014 s)
    assert 0.010 < s["tracking"]["actuator"]["delay_s"] < 0.018


@pytest.mark.parametrize("amd", [True, False])
def test_without_correction_the_linear_range_loop_is_negative(amd):
    s, rec = _run("ground_motion.scale=0.2", f"amd_control.enabled={str(amd).lower()}",
                  'force_correction.kind="none"')
    true, unc, _ = _loops(rec, s["steps"])
    assert true > 0.0 and unc < 0.0


@pytest.mark.parametrize("scale", [0.5, 0.8])
def test_without_correction_the_nonlinear_loop_loses_energy(scale):
    # hysteresis outweighs the delay's negative damping here: the loop stays positive but far
    # from the true one (the paper's Fig. 11, middle column)
    s, rec = _run(f"ground_motion.scale={scale}", "amd_control.enabled=false",
                  'force_correction.kind="none"')
    true, unc, _ = _loops(rec, s["steps"])
    assert unc < 0.7 * true


def test_an_unstable_test_is_aborted_safely():
    # no compensation (delay 0.042 s: negative damping K tau ~ 1e6 N s/m >> C), no correction,
    # a linear specimen (no hysteresis to dissipate): the drift grows until the actuator's
    # first limit stops the test: its force capacity (500 kN = 40 mm on the specimen) or its
    # stroke (50 mm)
    s, rec = _run("actuator.controller.enabled=false", "actuator.controller.tsc_order=0",
                  'force_correction.kind="none"', "amd_control.enabled=false",
                  'actuator.specimen.model="linear"')
    assert s["status"] == "aborted"
    assert s["abort_reason"].startswith("actuator")
    assert "stroke" in s["abort_reason"] or "force" in s["abort_reason"]
    assert s["steps"] < 19000
    assert abs(rec.x[s["steps"], 0]) > 0.075  # 7x the drift of the stable test


def test_the_amd_limit_sensor_stops_el_centro_80_percent_safely():
    # one safety policy for every driver: the in-process run aborts on the AMD limit sensor
    # only when amd_control.abort_on_limit_sensor says so, as the Zenoh master does
    s, _ = _run("ground_motion.scale=0.8", "amd_control.enabled=true",
                "amd_control.abort_on_limit_sensor=true")
    assert s["status"] == "aborted" and "limit sensor" in s["abort_reason"]
    trip = s["amd_limit_tripped_step"]
    assert trip is not None and s["steps"] == trip
    s, _ = _run("ground_motion.scale=0.8", "amd_control.enabled=true")
    assert s["status"] == "completed" and s["amd_limit_tripped_step"] == trip


def test_phase_lead_alternative_also_corrects():
    s, rec = _run("ground_motion.scale=0.5", "amd_control.enabled=false",
                  'force_correction.kind="phase_lead"', "force_correction.lead_s=0.008")
    true, unc, corr = _loops(rec, s["steps"])
    assert abs(corr - true) < 0.5 * abs(unc - true)


@pytest.mark.parametrize("case", list(PAPER_J))
def test_tracking_errors_are_the_papers_order_of_magnitude(case):
    record, scale, amd = case
    s, _ = _run(f'ground_motion.record="{record}"', f"ground_motion.scale={scale}",
                f"amd_control.enabled={str(amd).lower()}")
    assert s["status"] == "completed"
    tr = s["tracking"]["actuator"]
    j1, j2, j3 = PAPER_J[case]
    # J1 of the story drift x = delta / s_d (the paper's max|D_d| ~ 13 mm is the drift's)
    j1_drift = tr["J1_mm"] / 0.5
    for ours, paper in ((j1_drift, j1), (tr["J2"], j2), (tr["J3"], j3)):
        assert paper / 10.0 < ours < paper * 10.0
    assert 0.5 < tr["J2"] / j2 < 1.5


def test_inprocess_is_deterministic():
    a, ra = _run("run.duration_s=3")
    b, rb = _run("run.duration_s=3")
    assert a["steps"] == b["steps"] == 1500
    assert (ra.feedback["actuator"] == rb.feedback["actuator"]).all()
    assert (ra.x == rb.x).all()
