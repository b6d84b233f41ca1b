"""The vRTHS benchmark in pure numerics: its plant, J1..J9, the sample controller closing the
loop around the plant and the partitioned model, and reading the benchmark's own files.

The benchmark's data are read from ``$RTHS_VRTHS`` (default: the lab's shared copy)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from plant_emulators.vrths_plant import VRTHS_SIGMAS, VrthsPlant, VrthsPlantParams, perturbed_plants
from rths import vrths_model
from rths.benchmark_criteria import CRITERIA, criteria, tracking_delay_s
from rths_core.config import ConfigError, load_config
from rths_core.ground.readers import read_record
from rths_core.numerics.compensation import LeadPi, Tustin1
from rths_core.numerics.structure import from_matrices

DATA = Path(os.environ.get(vrths_model.DATA_ENV, "/work/shared/benchmarks/vrths"))
DT = vrths_model.DT_S
ROOT = Path(__file__).resolve().parent.parent

needs_data = pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(),
                                reason=f"the benchmark's files are not in {DATA} "
                                       f"(set {vrths_model.DATA_ENV})")


def test_plant_discretisation_matches_the_transfer_function():
    """ZOH-exact: the sampled sine response equals G(j w) up to the hold's half-sample lag."""
    p = VrthsPlantParams()
    pl = VrthsPlant(p, DT, noise=False, quantize=False)
    n = 8192
    t = (np.arange(n) + 1) * DT
    assert abs(p.frequency_response(0.0)) == pytest.approx(1.0075, abs=1e-4)
    for f in (1.0, 5.0, 20.0):
        pl.reset()
        y = np.array([pl.step(1e-3 * math.sin(2 * math.pi * f * k * DT)) for k in range(n)])
        w = 2 * math.pi * f
        A = np.c_[np.sin(w * t[n // 2:]), np.cos(w * t[n // 2:])]
        c = np.linalg.lstsq(A, y[n // 2:], rcond=None)[0]
        g = complex(c[0], c[1]) / 1e-3 * np.exp(1j * w * DT / 2)  # undo the ZOH half sample
        assert abs(g / p.frequency_response(f) - 1) < 2e-3, f
    # about 25 ms of lag at low frequency
    lag = -np.angle(p.frequency_response(1.0)) / (2 * math.pi)
    assert 0.024 < lag < 0.026


def test_plant_sensors_noise_and_adc():
    p = VrthsPlantParams()
    pl = VrthsPlant(p, DT, noise=True, quantize=True, seed=3)
    xs = np.array([pl.step(0.0) for _ in range(20000)])
    fs = []
    for _ in range(20000):
        pl.step(0.0)
        fs.append(pl.force_m)
    assert np.std(xs) == pytest.approx(0.002 * 7.89e-3, rel=0.03)  # sigma ~ 16 um
    assert np.std(fs) == pytest.approx(0.002 * 1096.0, rel=0.03)  # sigma ~ 2.2 N
    q = 7.6 / 2**18 * 7.89e-3
    np.testing.assert_allclose(xs / q, np.round(xs / q), atol=1e-6)  # on the A/D grid
    quiet = VrthsPlant(p, DT, noise=False, quantize=False)
    assert quiet.step(0.0) == 0.0 and quiet.force_m == 0.0  # the canary: no noise when off


def test_perturbed_plants_are_seeded_draws_of_the_protocol():
    a, b = perturbed_plants(200, seed=5), perturbed_plants(200, seed=5)
    assert a == b and perturbed_plants(3, seed=6) != a[:3]
    nominal = VrthsPlantParams()
    for name, sigma in VRTHS_SIGMAS.items():
        vals = np.array([getattr(p, name) for p in a])
        assert abs(vals.mean() - getattr(nominal, name)) < 4 * sigma / math.sqrt(200)
        assert np.std(vals) == pytest.approx(sigma, rel=0.2)
    assert {p.me_kg for p in a} == {nominal.me_kg}  # only a3, b1, b2, ke are uncertain


def test_criteria_on_known_signals():
    t = np.arange(8192) * DT
    y = np.stack([np.sin(2 * np.pi * 2 * t), 2 * np.sin(2 * np.pi * 2 * t),
                  3 * np.sin(2 * np.pi * 2 * t)], axis=1)
    late = np.roll(y[:, 0], 10)
    late[:10] = 0.0
    assert tracking_delay_s(late, y[:, 0], DT) == pytest.approx(10 * DT)
    j = criteria(1.1 * y[:, 0], y, y, DT, force_n=np.full(t.size, 9000.0))
    assert j["J1"] == 0.0
    assert j["J2"] == pytest.approx(10.0) and j["J3"] == pytest.approx(10.0)
    assert j["J6"] == 0.0 and j["J9"] == 0.0
    assert j.force_limit_hit and tuple(j.as_dict()) == CRITERIA


def test_tustin_first_order_matches_the_bilinear_frequency_response():
    h = Tustin1(50.8316, 8570.397, 1.0, 8570.397, DT)
    assert sum(h.step(1.0) for _ in range(1)) == pytest.approx((2 * 50.8316 / DT + 8570.397)
                                                               / (2 / DT + 8570.397))
    h.reset()
    for _ in range(20000):
        y = h.step(1.0)
    assert y == pytest.approx(1.0)  # DC gain 1


@needs_data
def test_benchmark_files_are_read_as_model_and_record(tmp_path, monkeypatch):
    s = from_matrices(DATA / "Case_1.mat")
    assert s.n_dof == 3 and s.M[0, 0] == 1000.0
    gm = read_record(DATA / "ElCentro.mat")
    assert gm.dt_s == pytest.approx(0.02) and gm.n == 2060
    cfg = tmp_path / "c.toml"
    cfg.write_text('[model]\nkind = "matrices"\nmatrices_file = "${RTHS_VRTHS}/Case_1.mat"\n'
                   '[ground_motion]\nrecord = "ElCentro.mat"\nrecords_dir = "$RTHS_VRTHS"\n'
                   '[sites.table]\nkind = "table"\n')  # (an actuator site needs stories)
    monkeypatch.setenv("RTHS_VRTHS", str(DATA))
    c = load_config(cfg)
    assert c.model.matrices_file == str(DATA / "Case_1.mat")
    assert c.ground_motion.records_dir == str(DATA)
    monkeypatch.delenv("RTHS_VRTHS")
    with pytest.raises(ConfigError, match=r"model.matrices_file = .* names \$RTHS_VRTHS, which "
                                          r"is not set"):
        load_config(cfg)


@needs_data
@pytest.mark.parametrize("case", vrths_model.CASES)
def test_sample_controller_reproduces_the_published_row(case):
    """The sample controller (phase lead + PI, Tustin) around the benchmark plant and the
    partitioned case, the benchmark's noise, A/D and loop order (the previous sample's force),
    El Centro x 0.4: J1..J9 within 5 % of the published row (measured: within 3 %; J1 is 19
    samples, 4.64 ms, against the published 4.6). With the same step's force instead (a
    runtime's order, one sample less) the global criteria J4..J9 come out 9..16 % lower: the
    loop order, not the controller, is the difference."""
    M, C, K = vrths_model.load_case(case, DATA)
    dt_rec, accel = vrths_model.load_record(DATA)
    ag = vrths_model.ground_at(dt_rec, accel, DT)
    x_r = vrths_model.reference_response(M, C, K, ag, DT)
    res = vrths_model.run_loop(LeadPi(DT), M, C, K, ag, x_r=x_r)
    pub = dict(zip(CRITERIA, vrths_model.PUBLISHED_SAMPLE[case], strict=True))
    for name in CRITERIA:
        assert res.j[name] == pytest.approx(pub[name], rel=0.05), (name, res.j[name], pub[name])
    assert not res.j.force_limit_hit and 3000 < res.j.peak_force_n < 8900
    same_step = vrths_model.run_loop(LeadPi(DT), M, C, K, ag, x_r=x_r, force_delay_samples=0)
    assert same_step.j["J2"] == pytest.approx(pub["J2"], rel=0.05)  # the tracking is the same
    for name in CRITERIA[3:]:
        assert 0.80 * pub[name] < same_step.j[name] < 0.93 * pub[name], name


def test_benchmark_plant_and_compensators_do_not_allocate_per_step():
    """Configure allocates, step computes: the plant and the new controllers keep no memory."""
    import tracemalloc

    from rths_core.numerics.compensation import ModelFeedforward
    from rths_core.numerics.control import FilteredAts

    pl = VrthsPlant(VrthsPlantParams(), DT, seed=1)
    ctrls = [LeadPi(DT), ModelFeedforward((1.0, 0.025, 1e-4, 3.6e-7), DT, kp=0.5, ki_per_s=20),
             FilteredAts(DT, **vrths_model.ATS)]
    ym = [0.0] * len(ctrls)

    def step(i):
        r = 1e-3 * math.sin(2 * math.pi * 2.0 * i * DT)
        for j, c in enumerate(ctrls):
            ym[j] = pl.step(c.step(r, ym[j]))

    for i in range(6000):  # past the ATS window (1 s)
        step(i)
    tracemalloc.start()
    snap0 = tracemalloc.take_snapshot()
    for i in range(6000, 16000):
        step(i)
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    assert sum(s.size_diff for s in snap1.compare_to(snap0, "filename")) < 2048
    assert abs(pl.x) > 1e-5  # it really ran
