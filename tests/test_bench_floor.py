"""``make bench`` judges the loop against floors measured in two halves, one before and one
after the loop (``bench.run_bench.pool_bare``). A floor whose halves disagree moved while the
loop ran (a slow phase of the VM in one half): a check against it is not passed, whatever its
ratio, so a stalled floor cannot make the loop look good (``bench.run_bench.floor_moved``)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # bench/ is not an installed package: from the repository
    sys.path.insert(0, str(ROOT))
from bench.run_bench import AFAP_FLOOR_MOVED, evaluate, floor_moved, pool_bare  # noqa: E402


def _half(p50: float, p99: float, late: float, rounds: int = 5_000) -> dict:
    return {"rtt_p50_ms": p50, "rtt_p99_ms": p99, "rtt_p999_ms": p99 * 2, "rtt_max_ms": p99 * 3,
            "deadline_frac": late, "late_frac": late, "rounds": rounds, "overruns": 0,
            "period_jitter_ms": 0.1, "period_max_dev_ms": 1.0, "round_trips_per_s": 500.0}


STEADY = pool_bare(_half(0.40, 0.80, 0.002), _half(0.42, 0.85, 0.003))
STALLED = pool_bare(_half(0.80, 7.60, 0.176), _half(0.33, 0.62, 0.002))  # this VM, 19:02


def test_steady_halves_are_one_floor_and_stalled_ones_are_not():
    assert floor_moved(STEADY) is None
    why = floor_moved(STALLED)
    assert why is not None and "before the loop" in why
    # each figure on its own: p50 x1.6, p99 x2.5, a late rate x10 above 1 %
    assert floor_moved(pool_bare(_half(0.4, 0.8, 0.0), _half(0.64, 0.8, 0.0)))
    assert floor_moved(pool_bare(_half(0.4, 0.8, 0.0), _half(0.4, 2.0, 0.0)))
    assert floor_moved(pool_bare(_half(0.4, 0.8, 0.002), _half(0.4, 0.8, 0.02)))
    # a late rate under 1 % in both halves is steady whatever its ratio
    assert floor_moved(pool_bare(_half(0.4, 0.8, 0.0002), _half(0.4, 0.8, 0.005))) is None


def _results(floor: dict) -> dict:
    loop = {"rtt_p50_ms": 0.45, "rtt_p99_ms": 0.9, "miss_rate": 0.001, "status": "completed",
            "rtt_with_misses": {"rtt_p99_ms": 0.9}}
    afap = {"round_trips_per_s": 3000.0}
    return {"loop": {"500Hz": loop}, "fanout": {"500Hz": floor, "afap": afap},
            "fanout_tls": {"500Hz": floor}, "bare": {"500Hz": floor, "afap": afap},
            "afap": {"steps_per_s": 2000.0}, "codec": {"target_us": 1.0, "feedback_us": 2.0}}


def test_a_check_against_a_moved_floor_is_not_passed():
    steady = {c["target"]: c for c in evaluate(_results(STEADY))}
    stalled = {c["target"]: c for c in evaluate(_results(STALLED))}
    p99 = "500Hz p99 <= 1.5x fan-out over TLS"
    # the canary: against the steady floor the same loop passes, judged
    assert steady[p99]["pass"] and steady[p99]["floor_moved"] is None
    # against the stalled floor its ratio is better still, but it is not judged
    assert stalled[p99]["ratio"] < steady[p99]["ratio"]
    assert not stalled[p99]["pass"] and "500Hz fan-out over TLS" in stalled[p99]["floor_moved"]
    # every check against a floor is told; the others (run completed, afap) are not
    for target, c in stalled.items():
        if "fan-out" in target or "bare" in target:
            if not target.startswith("afap"):
                assert c["floor_moved"], target
        assert not (target.endswith("run completed") and c.get("floor_moved"))
    assert stalled["500Hz run completed"]["pass"]


def _afap_half(round_trips_per_s: float) -> dict:
    """One back-to-back half of an afap floor (``bench.pingpong`` at rate 0: no late rate)."""
    p50 = 1e3 / round_trips_per_s
    return {"rate_hz": 0.0, "rounds": int(round_trips_per_s * 2.5), "wall_s": 2.5,
            "round_trips_per_s": round_trips_per_s, "rtt_p50_ms": p50, "rtt_p99_ms": 2 * p50,
            "rtt_p999_ms": 3 * p50, "rtt_max_ms": 4 * p50}


def test_an_afap_check_against_a_collapsed_afap_floor_is_not_passed():
    """afap's floors are measured in halves too (before and after the afap run): this
    stop's one-run floor fell to 1,661 round trips/s from ~3,700 in a stall of the VM and
    passed afap at 0.99x."""
    results = _results(STEADY)
    steady = pool_bare(_afap_half(3000.0), _afap_half(3100.0))
    collapsed = pool_bare(_afap_half(3700.0), _afap_half(1661.0))
    assert floor_moved(steady, AFAP_FLOOR_MOVED) is None
    assert "round_trips_per_s 3700 before the loop, 1661 after" in floor_moved(
        collapsed, AFAP_FLOOR_MOVED)
    # a back-to-back p99 tail in one half (a quick bench: 1.49 against 0.59 ms) is not a
    # moved afap floor: its throughput is steady
    tail = pool_bare(_afap_half(2527.0), _afap_half(3116.0))
    tail["halves"][0]["rtt_p99_ms"] = 1.486
    assert floor_moved(tail, AFAP_FLOOR_MOVED) is None
    target = "afap >= 0.6x fan-out round trips/s"
    results["fanout"]["afap"] = steady
    ok = {c["target"]: c for c in evaluate(results)}[target]
    assert ok["pass"] and ok["floor_moved"] is None  # the canary: 2,000 / 3,050 = 0.66x
    results["fanout"]["afap"] = collapsed
    moved = {c["target"]: c for c in evaluate(results)}[target]
    assert moved["ratio"] > ok["ratio"]  # a better ratio against the collapsed floor
    assert not moved["pass"] and "afap fan-out" in moved["floor_moved"]
