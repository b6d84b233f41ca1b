"""The delay margin of the coupled loop (rths_core.numerics.delay_margin) against the
continuous closed form of a delayed spring, and the compensation's delay independence."""

import math

import pytest

from rths_core.numerics.delay_margin import delay_margin_ms, spectral_radius


def _continuous_round_trip_s(f_hz: float, zeta: float) -> float:
    """m s^2 + c s + k e^(-s tau) = 0 (the whole stiffness delayed): the first crossing."""
    wn = 2 * math.pi * f_hz
    x = wn * wn * (-2 * zeta * zeta + math.sqrt(4 * zeta ** 4 + 1))  # omega^2
    w = math.sqrt(x)
    return math.atan2(2 * zeta * wn * w, x) / w


@pytest.mark.parametrize("f_hz", [1.0, 2.0, 5.0])
def test_uncompensated_margin_matches_the_continuous_delayed_spring(f_hz):
    tau = _continuous_round_trip_s(f_hz, 0.05)
    d_ms = delay_margin_ms("none", share=1.0, f_hz=f_hz, dt_s=0.0005, max_ms=50)
    # the first unstable one-way delay on a 0.5 ms grid, round trip = 2 x one way
    assert tau * 1e3 <= 2 * d_ms <= tau * 1e3 + 2 * 0.5 + 0.1


def test_exact_stiffness_is_delay_independent_and_errors_bound_it():
    for n in (0, 5, 25, 50):
        assert spectral_radius("stiffness", n, n, share=1.0, f_hz=2.0) < 1.0
        assert spectral_radius("stiffness_hold", n, n, share=1.0, f_hz=2.0) < 1.0
    # an underestimated stiffness leaves a delayed spring of 10 % k_e: a finite margin, far
    # beyond the uncompensated one
    none = delay_margin_ms("none", share=1.0, f_hz=5.0)
    comp = delay_margin_ms("stiffness_hold", share=1.0, f_hz=5.0, eps=-0.1)
    assert none < 5.0 < 4 * none < comp < math.inf
    with pytest.raises(ValueError, match="variant"):
        spectral_radius("magic", 1, 1, share=1.0, f_hz=1.0)
