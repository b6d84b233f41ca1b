"""Clock-offset estimation and one-way latency from the four time stamps of an exchange.

For one exchange between the master and a slave (int ns, each on its own node's clock):

    t1  master sends the target          (master clock)   Target.t_ns
    t2  slave receives it                (slave clock)    Feedback.t_rx_ns
    t3  slave sends the feedback         (slave clock)    Feedback.t_tx_ns
    t4  master receives the feedback     (master clock)

    round trip   rtt  = t4 - t1                         (includes the slave's processing)
    processing   p    = t3 - t2
    offset       th_i = ((t2 - t1) + (t3 - t4)) / 2     (slave clock minus master clock)

``th_i`` is exact when both one-way delays are equal; queueing makes them unequal, and it
shows up as a longer network time ``rtt - p``. So, as NTP does, the offset is estimated from
the exchanges with the smallest network time only (the median of their ``th_i``); its error
is at most half the asymmetry of those fastest exchanges. With it, per exchange,

    up   = t2 - t1 - th        (master -> slave)
    down = t4 - t3 + th        (slave -> master)

Pure functions over arrays, used after a run (nothing here runs per step).
"""

from __future__ import annotations

import numpy as np


def estimate_offset_ns(t1: np.ndarray, t2: np.ndarray, t3: np.ndarray, t4: np.ndarray,
                       best_fraction: float = 0.1, min_samples: int = 5) -> float:
    """Slave-minus-master clock offset [ns] from the minimum-network-time exchanges.

    Parameters
    ----------
    t1, t2, t3, t4 : int64 arrays of equal length, the time stamps above [ns]; only
        exchanges that completed should be passed.
    best_fraction : the fraction (0, 1] of exchanges with the smallest ``rtt - p`` used.
    min_samples : use at least this many exchanges (all if fewer exist).

    Returns ``nan`` when there is no exchange.
    """
    t1, t2, t3, t4 = (np.asarray(a, dtype=np.int64) for a in (t1, t2, t3, t4))
    if t1.size == 0:
        return float("nan")
    net = (t4 - t1) - (t3 - t2)
    k = min(t1.size, max(min_samples, int(np.ceil(best_fraction * t1.size))))
    best = np.argpartition(net, k - 1)[:k]
    # difference first (int64, exact), then halve: no float loss on epoch-sized stamps
    th = ((t2[best] - t1[best]) + (t3[best] - t4[best])) / 2.0
    return float(np.median(th))


def _pct_ms(x_ns: np.ndarray, prefix: str) -> dict[str, float]:
    if x_ns.size == 0:
        return {f"{prefix}_p50_ms": 0.0, f"{prefix}_p99_ms": 0.0, f"{prefix}_max_ms": 0.0}
    p50, p99 = np.percentile(x_ns, [50, 99]) * 1e-6
    return {f"{prefix}_p50_ms": float(p50), f"{prefix}_p99_ms": float(p99),
            f"{prefix}_max_ms": float(x_ns.max() * 1e-6)}


def exchange_stats(t1: np.ndarray, t2: np.ndarray, t3: np.ndarray, t4: np.ndarray) -> dict:
    """Per-slave latency section: RTT, processing, one-way estimates [ms] and the offset.

    Keys: ``rtt_p50_ms, rtt_p99_ms, rtt_p999_ms, rtt_max_ms, processing_p50_ms,
    processing_p99_ms, processing_max_ms, one_way_up_p50_ms, ..., one_way_down_p50_ms, ...,
    clock_offset_ms, exchanges``.
    """
    t1, t2, t3, t4 = (np.asarray(a, dtype=np.int64) for a in (t1, t2, t3, t4))
    rtt = t4 - t1
    out: dict = {"exchanges": int(t1.size)}
    if t1.size:
        p50, p99, p999 = np.percentile(rtt, [50, 99, 99.9]) * 1e-6
        out |= {"rtt_p50_ms": float(p50), "rtt_p99_ms": float(p99), "rtt_p999_ms": float(p999),
                "rtt_max_ms": float(rtt.max() * 1e-6)}
    else:
        out |= {"rtt_p50_ms": 0.0, "rtt_p99_ms": 0.0, "rtt_p999_ms": 0.0, "rtt_max_ms": 0.0}
    out |= _pct_ms(t3 - t2, "processing")
    th = estimate_offset_ns(t1, t2, t3, t4)
    if t1.size:
        out |= _pct_ms((t2 - t1) - th, "one_way_up")
        out |= _pct_ms((t4 - t3) + th, "one_way_down")
        out["clock_offset_ms"] = th * 1e-6
    else:
        out |= _pct_ms(t1, "one_way_up") | _pct_ms(t1, "one_way_down")
        out["clock_offset_ms"] = 0.0
    return out
