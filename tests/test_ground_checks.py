"""The processed ground motion against its record: the "none" processing (the samples as
given) and the pre-run check of peak acceleration and velocity."""

from __future__ import annotations

import numpy as np
import pytest

from rths_core.ground.checks import GroundCheckError, check_processed
from rths_core.ground.processing import baseline_kinematics, ground_kinematics
from rths_core.ground.record import GroundMotion

DT = 0.002
T = np.arange(5001) * DT
BURST = np.sin(2 * np.pi * 2.0 * T) * np.sin(np.pi * T / T[-1]) ** 2  # starts and ends at rest


def test_none_processing_is_the_record_after_the_lead_in():
    gm = GroundMotion("b", 0.01, BURST[::5])
    kin = ground_kinematics(gm, DT, "none", pad_s=1.0)
    n_pad = 500
    assert kin.start_s == pytest.approx(-1.0)
    np.testing.assert_array_equal(kin.accel_mps2[:n_pad], 0.0)
    np.testing.assert_allclose(kin.accel_mps2[n_pad:], gm.resampled(DT).accel_mps2, rtol=0,
                               atol=0)
    v = np.cumsum(np.r_[0.0, (kin.accel_mps2[1:] + kin.accel_mps2[:-1]) * DT / 2])
    np.testing.assert_allclose(kin.vel_mps, v, atol=1e-12)


def test_check_processed_passes_a_faithful_processing():
    gm = GroundMotion("b", DT, BURST)
    check_processed(gm, baseline_kinematics(gm, DT, pad_s=1.0))  # the canary: no error
    check_processed(gm, ground_kinematics(gm, DT, "none"))


def test_check_processed_stops_a_processing_that_changed_the_record():
    """A record with a zero-line offset: its velocity drifts to 0.05 m/s2 x 10 s; the baseline
    processing removes the offset, the peak velocity is no longer the record's."""
    gm = GroundMotion("drift", DT, BURST + 0.05)
    kin = baseline_kinematics(gm, DT, pad_s=1.0)
    with pytest.raises(GroundCheckError, match=r"drift: the processed ground motion's peak "
                                               r"velocity is .* more than 10 %"):
        check_processed(gm, kin)
    with pytest.raises(GroundCheckError, match="peak acceleration"):
        check_processed(GroundMotion("b", DT, BURST),
                        ground_kinematics(GroundMotion("b", DT, 0.5 * BURST), DT, "none"))


def test_a_run_stops_before_it_starts_when_the_processing_changed_the_record():
    from rths_core.config import validate_config
    from rths_master.ground import prepare_ground_motion

    cfg = validate_config({"ground_motion": {"record": "elcentro", "taper_s": 5.0}})
    with pytest.raises(GroundCheckError, match="elcentro: the processed ground motion's peak"):
        prepare_ground_motion(cfg)
    ok = validate_config({"ground_motion": {"record": "elcentro", "taper_s": 1.0}})
    assert prepare_ground_motion(ok)[0].size > 0  # the canary: a 1 s taper passes
