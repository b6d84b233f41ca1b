"""Force-correction filters measured on the discrete filter with a sine, not by formula."""

import math

import numpy as np
import pytest

from rths_core.config import load_config
from rths_core.metrics import delay_xcorr
from rths_core.numerics.filters import (
    HighPass1,
    LeadLag1,
    Passthrough,
    lead_lag_time_lead_s,
    make_force_correction,
    time_lead_s,
)

DT = 0.002


def _measure(filt, freq_hz: float) -> tuple[float, float]:
    """(time lead [s], gain) of a filter on a steady sine, by cross-correlation."""
    n_settle = int(20.0 / DT)
    n = int(round(10.0 / freq_hz / DT))
    t = np.arange(n_settle + n) * DT
    u = np.sin(2 * math.pi * freq_hz * t)
    y = np.array([filt.step(float(v)) for v in u])
    us, ys = u[n_settle:], y[n_settle:]
    return -delay_xcorr(us, ys, DT), float(np.std(ys) / np.std(us))


@pytest.mark.parametrize("fc", [0.2, 0.5])
def test_hpf_time_lead_at_2hz(fc):
    lead, gain = _measure(HighPass1(fc, DT), 2.0)
    expect = math.atan(fc / 2.0) / (2 * math.pi * 2.0)  # ~0.008 s and ~0.020 s
    assert lead == pytest.approx(expect, rel=0.05)
    assert gain == pytest.approx(2.0 / math.hypot(2.0, fc), rel=0.01)
    assert time_lead_s(fc, 2.0) == pytest.approx(expect)


def test_hpf_blocks_dc_and_phase_lead_keeps_it():
    h, lead = HighPass1(0.2, DT), LeadLag1(0.008, 4.0, DT)
    for _ in range(5000):
        yh, yl = h.step(1.0), lead.step(1.0)
    assert abs(yh) < 1e-5  # exp(-2 pi 0.2 Hz 10 s) = 3.5e-6
    assert yl == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("lead_s,ratio", [(0.008, 4.0), (0.014, 8.0)])
def test_phase_lead_time_lead_at_2hz(lead_s, ratio):
    lead, gain = _measure(LeadLag1(lead_s, ratio, DT), 2.0)
    assert lead == pytest.approx(lead_lag_time_lead_s(lead_s, ratio, 2.0), rel=0.05)
    assert lead == pytest.approx(lead_s, rel=0.05)
    assert 1.0 < gain < 1.05


def test_factory_follows_config():
    for kind, cls in (("none", Passthrough), ("hpf", HighPass1), ("phase_lead", LeadLag1)):
        cfg = load_config(None, [f'force_correction.kind="{kind}"'])
        assert isinstance(make_force_correction(cfg.force_correction, DT), cls)
