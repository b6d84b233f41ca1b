"""``bench.distant_bench``'s pieces on short inputs (figures, not performance): the per-step
cost of each end, the in-process afap comparison, the checks, and ``recorded_timing`` on a real
recording (four processes over Zenoh on loopback)."""

import math
import sys
from pathlib import Path

from rths.orchestrate import run_distributed
from rths_core.config import load_config

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # bench/ is not an installed package: from the repository
    sys.path.insert(0, str(ROOT))
from bench.distant_bench import (  # noqa: E402
    UNANSWERED_MAX,
    WARMUP_STEPS,
    evaluate,
    inprocess_afap,
    per_step_cost_us,
)
from bench.run_bench import recorded_timing  # noqa: E402


def test_per_step_cost_of_each_end_is_positive_and_finite():
    r = per_step_cost_us(n=500, reps=2)
    for k in ("slave_link_us", "master_coupling_us", "step_core_us"):
        assert 0.0 < r[k] < 1e5 and math.isfinite(r[k]), (k, r[k])
    assert r["slave_frac_of_dt"] == r["slave_link_us"] / 2000.0
    # the synthetic stream went through both ends: the master took feedbacks of late seqs
    assert r["newest_seq"] > 400


def test_inprocess_afap_runs_both_couplings_to_the_end():
    r = inprocess_afap(6.0)  # the record starts after 5 s at rest (ground_motion.pad_s)
    for k in ("lockstep", "delay_tolerant"):
        assert r[k]["status"] == "completed" and r[k]["steps"] == 3000
        assert r[k]["steps_per_s"] > 0 and r[k]["peak_drift_m"] > 0
    # at 0 ms delay the delay-tolerant numerics follow lockstep closely
    assert abs(r["peak_drift_diff_pct"]) < 5.0


def _result(fbs: int, status: str = "completed") -> dict:
    steps = 7500
    run = {"status": status, "steps": steps, "feedbacks": {"actuator": fbs, "table": steps}}
    return {"per_step": {"slave_link_us": 6.0, "master_coupling_us": 6.0,
                         "slave_frac_of_dt": 0.003, "master_frac_of_dt": 0.003},
            "realtime": {"runs": {"delay_tolerant": [run]}}}


def test_evaluate_fails_a_run_that_left_steps_unanswered_or_aborted():
    due = 7500 - WARMUP_STEPS
    ok = evaluate(_result(due - 10))
    assert all(c["pass"] for c in ok), ok
    few = evaluate(_result(int(due * (1 - UNANSWERED_MAX)) - 50))
    assert [c["target"] for c in few if not c["pass"]] == [
        "delay-tolerant actuator unanswered <= 15% after warm-up"]
    ab = evaluate(_result(due, status="aborted"))
    assert [c["target"] for c in ab if not c["pass"]] == ["delay-tolerant realtime run completed"]


def test_recorded_timing_reads_the_step_period_of_a_real_recording(tmp_path):
    cfg = load_config(None, ["run.duration_s=0.4", "run.tail_s=0", f"run.out_dir='{tmp_path}'",
                             "run.name='rt'"])
    code, s = run_distributed(cfg, pace="afap", quiet=True, insecure=True)
    assert code == 0 and s["steps"] == 200, s.get("abort_reason")
    t = recorded_timing(Path(s["recording"]["path"]), cfg.run.dt_s)
    assert "recording_error" not in t, t
    assert 0.0 <= t["period_dev_p50_ms"] <= t["period_dev_p99_ms"] <= t["period_max_dev_ms"]
    assert t["rtt_with_misses"]["rtt_p50_ms"] > 0  # every step answered (afap)
    for site in ("actuator", "table"):  # Target t_ns, Feedback t_rx/t_tx and the State's RTT
        assert t["slaves"][site]["exchanges"] == 200 and t["slaves"][site]["rtt_p50_ms"] > 0
