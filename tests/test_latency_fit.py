"""``rths latency``'s step fit (``rths.latency.step_fit_ms``): the shortest step whose budget
(the same fraction of it) the measured round trips meet within the allowed miss rate, and the
failed check's reason that names it. Pure: synthetic round trips, no network."""

import numpy as np
import pytest

from rths.latency import _Pongs, _result, step_fit_ms

FRACTION = 0.85


def _misses(rtt_ms: np.ndarray, n: int, budget_ms: float) -> int:
    """As ``_result`` counts them: the unanswered plus the answers over the budget."""
    return (n - rtt_ms.size) + int((rtt_ms > budget_ms).sum())


def test_the_fit_covers_all_but_the_allowed_misses():
    rtt = np.array([1.0] * 990 + [3.0] * 10)
    # 0.5 % of 1,000 may miss: 5 of the ten slow ones cannot, so the step must cover 3 ms
    assert step_fit_ms(rtt, 1000, FRACTION, 0.005) == pytest.approx(3.6)  # 3 / 0.85 = 3.53
    # 1 %: all ten may miss, the step covers 1 ms
    assert step_fit_ms(rtt, 1000, FRACTION, 0.01) == pytest.approx(1.2)  # 1 / 0.85 = 1.18
    # unanswered pings use the allowance first: 5 lost of 1,000 at 0.5 %, none may be slow
    assert step_fit_ms(rtt[5:], 1000, FRACTION, 0.005) == pytest.approx(3.6)
    assert step_fit_ms(np.full(995, 1.0), 1000, FRACTION, 0.005) == pytest.approx(1.2)
    # more lost than allowed: no step fits
    assert step_fit_ms(np.full(994, 1.0), 1000, FRACTION, 0.005) == float("inf")


@pytest.mark.parametrize("seed", range(6))
def test_the_fit_is_the_shortest_step_that_passes(seed):
    rng = np.random.default_rng(seed)
    n = 5000
    lost = int(rng.integers(0, 10))
    rtt = 0.4 + rng.lognormal(-0.5, 0.6, n - lost)  # a long right tail, as a loaded VM's
    allowed = int(0.005 * n)
    fit = step_fit_ms(rtt, n, FRACTION, 0.005)
    assert np.isfinite(fit)
    # at the fit the check passes; a tenth of a millisecond shorter it fails (the canary)
    assert _misses(rtt, n, FRACTION * fit) <= allowed
    assert _misses(rtt, n, FRACTION * (fit - 0.1)) > allowed


def _pongs(rtt_ms: np.ndarray, dt_ns: int) -> tuple[_Pongs, np.ndarray]:
    n = rtt_ms.size
    p = _Pongs(1, n)
    p.names["actuator"] = 0
    t_tx = 1_000_000_000 + np.arange(n, dtype=np.int64) * dt_ns
    t_rx = t_tx + (rtt_ms * 1e6).astype(np.int64)
    p.t_rx[0] = t_rx
    p.t_sl[0, 0] = t_tx + (rtt_ms * 0.4e6).astype(np.int64)  # the responder's receive
    p.t_sl[1, 0] = t_tx + (rtt_ms * 0.5e6).astype(np.int64)  # and send times
    return p, t_tx


def test_a_failed_check_names_the_step_the_link_fits():
    # the multi-host router path of tests/test_multihost.py: p50 ~1.73 ms at 500 Hz
    rng = np.random.default_rng(1)
    rtt = 1.73 + rng.exponential(0.25, 5000) - 0.25
    dt_ns = 2_000_000
    p, t_tx = _pongs(rtt, dt_ns)
    r = _result(p, t_tx, 500.0, dt_ns, 1.7, 0.005)
    assert not r.ok
    want = step_fit_ms(rtt, 5000, 0.85, 0.005)
    assert 2.0 < want < 5.0
    assert r.step_fit_ms == want == r.per_responder["actuator"]["step_fit_ms"]
    assert f"fit a step of {want:.1f} ms or longer" in r.reason
    # the same round trips at that step (the same fraction of it) pass
    ok = _result(p, t_tx, 1e3 / want, dt_ns, 0.85 * want, 0.005)
    assert ok.ok, ok.reason
    assert "fit a step" not in ok.reason


def test_a_link_that_lost_too_much_fits_no_step():
    rtt = np.full(1000, 0.5)
    dt_ns = 2_000_000
    p, t_tx = _pongs(rtt, dt_ns)
    p.t_rx[0, :20] = -1  # 2 % unanswered
    r = _result(p, t_tx, 500.0, dt_ns, 1.7, 0.005)
    assert not r.ok and r.step_fit_ms == float("inf")
    assert "no step fits" in r.reason
