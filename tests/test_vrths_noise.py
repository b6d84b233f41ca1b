"""Compensators under the vRTHS benchmark's sensor noise (sigma ~ 16 um, 18-bit A/D): today's
ATS collapses, the filtered ATS and the model-based feedforward keep J2 near their noise-free
values. Case 1, the first 15 s of El Centro x 0.4 (5 s at rest, then the strong motion)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from plant_emulators.vrths_plant import VrthsPlantParams
from rths import vrths_model
from rths_core.numerics.compensation import fit_all_pole, identify_all_pole

DATA = Path(os.environ.get(vrths_model.DATA_ENV, "/work/shared/benchmarks/vrths"))
DT = vrths_model.DT_S

pytestmark = pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(),
                                reason=f"the benchmark's files are not in {DATA}")


@pytest.fixture(scope="module")
def case1():
    M, C, K = vrths_model.load_case(1, DATA)
    dt_rec, accel = vrths_model.load_record(DATA)
    ag = vrths_model.ground_at(dt_rec, accel, DT)[: int(15.0 / DT)]
    return M, C, K, ag, vrths_model.reference_response(M, C, K, ag, DT)


class _Probe:
    """The ATS as a controller, keeping a1 [s] (the lead coefficient) at every step."""

    def __init__(self, name: str) -> None:
        self.c = vrths_model.make_controller(name)
        self.a1: list[float] = []

    def step(self, r: float, y_m: float) -> float:
        u = self.c.step(r, y_m)
        self.a1.append(self.c.ats.a1)
        return u


def _run(case1, controller, noise: bool):
    M, C, K, ag, x_r = case1
    return vrths_model.run_loop(controller, M, C, K, ag, noise=noise, quantize=noise, x_r=x_r)


def test_filtered_ats_keeps_its_lead_coefficient_where_ats_collapses(case1):
    """Noise-free both fit a1 ~ 25 ms (the plant's lag). With noise, the unfiltered fit of
    central differences at 4096 Hz (noise ~ sigma / dt^2 on y'') pulls a1 towards 0 and J2
    goes up several-fold; on the filtered regressors a1 stays within 20 % of its noise-free
    value and J2 stays under 3 %."""
    out = {}
    for name in ("ats", "ats_filtered"):
        for noise in (False, True):
            p = _Probe(name)
            res = _run(case1, p, noise)
            strong = np.asarray(p.a1[int(8.0 / DT):])  # after the first seconds of motion
            out[name, noise] = (res.j, float(np.median(strong)))
    (j_clean, a1_clean), (j_noisy, a1_noisy) = out["ats", False], out["ats", True]
    assert 0.02 < a1_clean < 0.03 and j_clean["J2"] < 3.0  # the canary: ATS works noise-free
    assert a1_noisy < 0.5 * a1_clean and j_noisy["J2"] > 3 * j_clean["J2"]  # ... and collapses
    (f_clean, b1_clean), (f_noisy, b1_noisy) = out["ats_filtered", False], \
        out["ats_filtered", True]
    assert 0.02 < b1_clean < 0.03
    assert abs(b1_noisy - b1_clean) <= 0.2 * b1_clean
    assert f_noisy["J2"] <= 3.0 and f_noisy["J1"] <= 1.0
    print(f"[figure] ATS a1 {a1_clean * 1e3:.2f} -> {a1_noisy * 1e3:.2f} ms, J2 "
          f"{j_clean['J2']:.1f} -> {j_noisy['J2']:.1f} %; filtered a1 {b1_clean * 1e3:.2f} -> "
          f"{b1_noisy * 1e3:.2f} ms, J2 {f_clean['J2']:.1f} -> {f_noisy['J2']:.1f} %")


def test_model_feedforward_identified_from_a_noisy_record(case1):
    """The inverse third-order model identified from a noisy multisine record agrees with the
    least-squares fit of the exact plant, and the feedforward + PI tracks to J2 <= 3 %."""
    p = VrthsPlantParams()
    f = np.linspace(0.1, 20.0, 200)
    exact = fit_all_pole(f, p.frequency_response(f), order=3)
    u, y = vrths_model.identification_record(p)
    ident = identify_all_pole(u, y, DT, order=3)
    assert ident[0] == pytest.approx(exact[0], rel=0.02)  # static gain
    assert ident[1] == pytest.approx(exact[1], rel=0.05)  # the lag ~ 25 ms
    assert ident[2] == pytest.approx(exact[2], rel=0.1)
    res = _run(case1, vrths_model.make_controller("model_ff", model_coeffs=ident), noise=True)
    assert res.j["J1"] <= 1.0 and res.j["J2"] <= 3.0
    assert not res.j.force_limit_hit
