"""The vRTHS benchmark from config alone: the example cases load and run in-process through
the step core and the real servo loop (the sample controller, the benchmark's plant, the
specimen as a partition of a matrices model); compensators and partitions chosen by config."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rths import vrths_model
from rths.benchmark import runtime_criteria
from rths.benchmark_criteria import CRITERIA
from rths.inprocess import run_inprocess
from rths_core.compensator_config import (
    FilteredAtsCompensator,
    LeadPiCompensator,
    ModelFfCompensator,
)
from rths_core.config import ConfigError, PidConfig, load_config, validate_config
from rths_core.numerics.compensation import LeadPi, ModelFeedforward
from rths_core.numerics.control import FilteredAts, Tracker
from rths_master.ground import prepare_ground

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get(vrths_model.DATA_ENV, "/work/shared/benchmarks/vrths"))
CASES = [ROOT / "examples" / "benchmarks" / "vrths" / f"case{k}.toml" for k in vrths_model.CASES]
DT = vrths_model.DT_S

needs_data = pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(),
                                reason=f"no benchmark files in {DATA}")


@pytest.fixture
def data_env(monkeypatch):
    monkeypatch.setenv(vrths_model.DATA_ENV, str(DATA))


@needs_data
@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_example_cases_load(path, data_env):
    cfg = load_config(path)
    assert cfg.run.dt_s == DT and cfg.model.kind == "matrices"
    assert cfg.sites["actuator"].controller.compensator == LeadPiCompensator()
    assert cfg.sites["actuator"].plant.model == "vrths"
    part = cfg.model.partitions["actuator"]
    assert part.dofs == (1,) and part.stiffness_n_per_m == 1.19e6


@needs_data
def test_case1_runs_from_config_alone_with_the_published_tracking(data_env):
    """The whole El Centro record at 4096 Hz through the step core and the servo loop. The
    runtime closes each step with that step's feedback (the measurement after the command):
    J1..J3 are the published ones once the measurement is read one sample later (the
    benchmark's x_m(t_k) precedes u_k); J4..J9 are those of the pure-numerics loop with the same
    step's force (within 5 %), 9..20 % below the published row, whose loop uses the previous
    sample's force (docs/benchmarks.md)."""
    cfg = load_config(CASES[0])
    summary, rec = run_inprocess(cfg)
    assert summary["status"] == "completed"
    np.testing.assert_array_equal(rec.tgt("actuator", "disp_m"), np.asarray(rec.x)[:, 0])
    j = runtime_criteria(cfg, rec, str(DATA), 1)
    pub = dict(zip(CRITERIA, vrths_model.PUBLISHED_SAMPLE[1], strict=True))
    for name in ("J1", "J2", "J3"):
        assert j[name] == pytest.approx(pub[name], rel=0.05), name
    assert not j.force_limit_hit
    ag, _ = prepare_ground(cfg)
    M, C, K = vrths_model.load_case(1, DATA)
    same_step = vrths_model.run_loop(LeadPi(DT), M, C, K, ag, force_delay_samples=0)
    for name in CRITERIA[3:]:
        assert j[name] == pytest.approx(same_step.j[name], rel=0.05), name
        assert 0.8 * pub[name] < j[name] < 0.91 * pub[name], name


def test_compensators_by_config_are_the_numerics_classes():
    dt = 1e-3
    c = PidConfig(compensator=LeadPiCompensator(), p_gain=2.0, ti_s=2.0 / 95.0)
    tr, ref = Tracker(c, dt), LeadPi(dt, 50.8316, 8570.397, 2.0, 95.0, c.output_limit_m)
    ys = 1e-4 * np.sin(np.arange(200) * 0.05)
    for k, y in enumerate(ys):
        r = 1e-3 * np.sin(k * 0.05 + 0.3)
        assert tr.step(r, y) == ref.step(r, y)  # bit for bit
    assert tr.ff == ref.ff and tr.p + tr.i == ref.fb and tr.d == 0.0
    coeffs = (1.0, 0.025, 1e-4, 3.6e-7)
    tr = Tracker(PidConfig(compensator=ModelFfCompensator(coeffs=coeffs), p_gain=0.5,
                           ti_s=0.025), dt)
    ref = ModelFeedforward(coeffs, dt, 0.5, 20.0, 0.05)
    for k, y in enumerate(ys):
        r = 1e-3 * np.sin(k * 0.05 + 0.3)
        assert tr.step(r, y) == pytest.approx(ref.step(r, y), rel=1e-12, abs=1e-18)
    assert isinstance(Tracker(PidConfig(compensator=FilteredAtsCompensator()), dt).ats,
                      FilteredAts)
    with pytest.raises(ValueError, match="model_ff' needs coeffs"):
        PidConfig(compensator={"kind": "model_ff"})


def test_partitions_must_name_actuator_sites():
    model = {"kind": "shear_building", "masses_kg": [1e5, 1e5],
             "story_stiffness_n_per_m": [2e7, 2e7]}
    with pytest.raises(ConfigError, match=r"model.partitions: ghost not among the sites"):
        validate_config({"model": {**model, "partitions": {"ghost": {"story": 1}}}})
    with pytest.raises(ConfigError, match="site 'table' is a table; a partition stands for"):
        validate_config({"model": {**model, "partitions": {"table": {"story": 1}}}})
    cfg = validate_config({"model": {**model, "partitions": {"actuator": {"dofs": [2]}}}})
    assert "actuator" in cfg.model.partitions  # the canary: an actuator site may have one


@needs_data
def test_identify_proposes_the_model_feedforward(data_env):
    """``rths identify``'s multisine on the site's emulated plant (the benchmark's, with its
    noise) proposes model_coeffs close to the fit of the exact plant's frequency response."""
    from plant_emulators.vrths_plant import VrthsPlantParams
    from rths.identify import model_feedforward
    from rths_core.numerics.compensation import fit_all_pole

    res = model_feedforward(load_config(CASES[0]), "actuator")
    f = np.linspace(0.1, 20.0, 200)
    exact = fit_all_pole(f, VrthsPlantParams().frequency_response(f), order=3)
    c = res["model_coeffs"]
    assert c[0] == pytest.approx(exact[0], rel=0.02) and c[1] == pytest.approx(exact[1], rel=0.05)
    assert c[2] == pytest.approx(exact[2], rel=0.1)


def test_a_partition_site_acts_along_its_vector_like_a_story_site():
    """The master's setup of a site on a partition: the story form routes targets and force
    like the story site it replaces; the DOF form along its weights."""
    from rths_core.config import ActuatorSite, ForceCorrectionConfig
    from rths_master.setup import ActuatorSetup, PartitionSetup

    site = ActuatorSite(story=2, disp_scale=0.5, force_scale=4.0)
    fc = ForceCorrectionConfig(kind="none")
    story = ActuatorSetup("a", site, fc, 0.01)
    part = PartitionSetup("a", site, fc, 0.01, [-1.0, 1.0, 0.0])
    x, v, a = np.array([1e-3, 3e-3, 4e-3]), np.array([0.1, 0.3, 0.2]), np.array([1., 2., 5.])
    t1, t2 = [0.0] * 4, [0.0] * 4
    story.targets(x, v, a, 0.0, 0.0, t1)
    part.targets(x, v, a, 0.0, 0.0, t2)
    assert t1 == t2  # bit for bit
    np.testing.assert_allclose(t1, [0.5 * 2e-3, 0.5 * 0.2, 0.5 * 1.0, 0.0], rtol=1e-12)
    r1, r2 = np.zeros(3), np.zeros(3)
    story.apply(100.0, r1, None)
    part.apply(100.0, r2, None)
    np.testing.assert_array_equal(r1, r2)
    r3 = np.zeros(3)
    PartitionSetup("b", site, fc, 0.01, [0.0, 0.0, 2.0]).apply(10.0, r3, None)
    np.testing.assert_array_equal(r3, [0.0, 0.0, 2.0 * 4.0 * 10.0])
