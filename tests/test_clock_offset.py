"""protocol.clock: the NTP-style offset estimate recovers a known injected clock offset."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.clock import estimate_offset_ns, exchange_stats

OFFSET_NS = 3_217_654_321  # slave clock ahead of the master by 3.2 s


def _exchanges(n: int, offset: int, seed: int = 1):
    """Synthetic exchanges: symmetric 100 us floor, exponential queueing one way or the other."""
    rng = np.random.default_rng(seed)
    t1 = 1_765_600_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_000_000
    up = 100_000 + rng.exponential(300_000, n).astype(np.int64) * (rng.random(n) < 0.5)
    down = 100_000 + rng.exponential(300_000, n).astype(np.int64) * (rng.random(n) < 0.5)
    proc = 20_000 + rng.integers(0, 30_000, n)
    t2 = t1 + up + offset
    t3 = t2 + proc
    t4 = t3 - offset + down
    return t1, t2, t3, t4, up, down, proc


def test_offset_from_minimum_rtt_samples_is_exact_for_symmetric_floor():
    t1, t2, t3, t4, *_ = _exchanges(5000, OFFSET_NS)
    assert estimate_offset_ns(t1, t2, t3, t4) == pytest.approx(OFFSET_NS, abs=1)


@pytest.mark.parametrize("offset", [0, -OFFSET_NS, 12_345])
def test_offset_sign_and_one_way_estimates(offset):
    t1, t2, t3, t4, up, down, proc = _exchanges(2000, offset, seed=7)
    s = exchange_stats(t1, t2, t3, t4)
    assert s["clock_offset_ms"] == pytest.approx(offset * 1e-6, abs=1e-6)
    assert s["one_way_up_p50_ms"] == pytest.approx(np.median(up) * 1e-6, abs=1e-6)
    assert s["one_way_down_p50_ms"] == pytest.approx(np.median(down) * 1e-6, abs=1e-6)
    assert s["processing_p50_ms"] == pytest.approx(np.median(proc) * 1e-6)
    assert s["rtt_p50_ms"] == pytest.approx(np.median(t4 - t1) * 1e-6)
    assert s["exchanges"] == 2000


def test_naive_mean_is_biased_but_the_estimate_is_not():
    """All queueing on the uplink: the mean of all samples is off by half the mean queueing."""
    n = 1000
    rng = np.random.default_rng(3)
    t1 = np.arange(n, dtype=np.int64) * 2_000_000
    up = 100_000 + (rng.random(n) < 0.7) * rng.integers(100_000, 2_000_000, n)
    t2 = t1 + up + OFFSET_NS
    t3 = t2 + 10_000
    t4 = t3 - OFFSET_NS + 100_000
    naive = np.mean(((t2 - t1) + (t3 - t4)) / 2)
    assert abs(naive - OFFSET_NS) > 100_000
    assert estimate_offset_ns(t1, t2, t3, t4) == pytest.approx(OFFSET_NS, abs=1)


def test_no_exchanges():
    e = np.zeros(0, dtype=np.int64)
    assert np.isnan(estimate_offset_ns(e, e, e, e))
    assert exchange_stats(e, e, e, e)["exchanges"] == 0
