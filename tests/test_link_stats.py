"""The master's per-site link figures over time (``rths_master.link_stats``), pure: the step,
the time and the slaves' statuses are passed in; a real DistantCoupling over the step core."""

import math

import numpy as np
import pytest

from protocol.codec import decode, to_model
from protocol.messages import LinkStats, Status
from rths_core.config import Config, ConfigError, load_config
from rths_master.core import N_FB, StepCore
from rths_master.distant import DistantCoupling
from rths_master.link_stats import LinkStatsSampler, forward_summary

MS = 1_000_000
DT_NS = 2 * MS


def _coupling(max_age_steps=50):
    cfg = Config()
    t = np.arange(2000) * cfg.run.dt_s
    ag = 0.5 * np.sin(2 * math.pi * 2 * t)
    core = StepCore(cfg, ag, -ag / (2 * math.pi * 2) ** 2, force_correction=False)
    return cfg, core, DistantCoupling(cfg, core, compensation="stiffness",
                                      max_age_steps=max_age_steps)


def _status(node, seq, **link):
    return Status(seq=seq, t_ns=0, node=node, state="running", late=link.pop("late", 0),
                  **{f"link_{k}": v for k, v in link.items()})


def test_samples_at_the_rate_with_both_directions_and_the_periods_largest_age():
    cfg, core, cpl = _coupling()
    wire: list[bytes] = []
    stats = LinkStatsSampler(cpl, cfg.run.dt_s, 10.0, put=wire.append)  # every 100 ms
    fb = [0.0] * (N_FB - 1) + [0]
    statuses = {}
    samples = []
    for _ in range(600):
        k = core.predict()
        for i in (0, 1):
            # actuator: feedback of k - 3 every step; table: none between 200 and 230 (a gap:
            # its age climbs to 33 steps, then back to 3)
            j = k - 3
            if j >= 1 and not (i == 1 and 200 <= j < 230):
                fb[0] = 1e-4 * math.sin(j * 0.05)
                fb[3] = 1e7 * fb[0]
                cpl.feedback(i, j, fb, fb[0], j * DT_NS,
                             j * DT_NS + 5 * MS + (j * 7919) % MS)  # 5 ms + up to 1 ms
        core.correct(cpl.rows())
        assert cpl.check() is None
        statuses["actuator"] = _status("actuator", k - 1, lag_p50_ns=300_000,
                                       lag_p999_ns=900_000, jitter_ns=120_000, loss=0.001,
                                       bridged=k // 100, held=1, skipped=0, late=2)
        samples += stats.step(k, k * DT_NS, statuses)  # table: no Status yet
    # the first step anchors, then one sample per site every 50 steps: steps 51 .. 551
    per_site = {s: [m for m in samples if m.site == s] for s in ("actuator", "table")}
    assert [m.seq for m in per_site["actuator"]] == list(range(51, 600, 50))
    assert [m.seq for m in per_site["table"]] == list(range(51, 600, 50))
    assert stats.sent == len(wire) == len(samples) == 22
    assert [to_model(decode(b, expect=LinkStats.TYPE_ID)) for b in wire] == samples
    for m in per_site["actuator"]:
        assert m.t_ns == m.seq * DT_NS
        assert (m.fwd_lag_p50_ns, m.fwd_lag_p999_ns, m.fwd_jitter_ns) == (300_000, 900_000,
                                                                         120_000)
        assert m.fwd_loss == 0.001 and m.status_seq == m.seq - 1
        assert (m.bridged, m.held, m.skipped, m.late) == (m.seq // 100, 1, 0, 2)
        assert m.age_ns == m.age_max_ns == 3 * DT_NS  # steady: the age never moved
        assert m.age_assumed_ns == 50 * DT_NS
        # the return path: up to 1 ms above its fastest delay (100 us histogram bins)
        assert 0 < m.ret_lag_p50_ns <= m.ret_lag_p999_ns <= 1.1 * MS
        assert 0 < m.ret_jitter_ns < MS and m.ret_loss == 0.0
        assert m.stiffness > 0
    tab = per_site["table"]
    assert all(m.status_seq == 0 and m.fwd_lag_p999_ns == 0 and m.bridged == 0 for m in tab)
    # the gap (feedback 200..229 missing) peaked at age 33 within the period ending at 251,
    # when the age was back at 3; the periods before and after saw 3 only
    by_seq = {m.seq: m for m in tab}
    assert by_seq[251].age_max_ns == 33 * DT_NS and by_seq[251].age_ns == 3 * DT_NS
    assert by_seq[201].age_max_ns == by_seq[301].age_max_ns == 3 * DT_NS
    assert by_seq[251].ret_loss > 0  # 30 seqs never came back
    assert tab[-1].stiffness == cpl.comps[1].stiff.k


def test_a_stall_gives_one_sample_not_a_burst_and_final_samples_now():
    cfg, core, cpl = _coupling()
    stats = LinkStatsSampler(cpl, cfg.run.dt_s, 2.0)  # every 500 ms, no put
    assert stats.step(1, 0, {}) == []
    assert stats.step(2, 499 * MS, {}) == []
    assert [m.seq for m in stats.step(3, 500 * MS, {})] == [3, 3]
    assert [m.seq for m in stats.step(4, 3000 * MS, {})] == [4, 4]  # 2.5 s late: one
    assert stats.step(5, 3400 * MS, {}) == []
    assert len(stats.step(6, 3500 * MS, {})) == 2
    last = stats.final(7, 3600 * MS, {"actuator": _status("actuator", 7, bridged=9, held=4,
                                                          skipped=1, late=5)})
    assert [(m.site, m.seq, m.bridged, m.held, m.skipped, m.late) for m in last] == [
        ("actuator", 7, 9, 4, 1, 5), ("table", 7, 0, 0, 0, 0)]
    assert stats.sent == 0  # nothing was put without a put
    with pytest.raises(ValueError, match="rate_hz"):
        LinkStatsSampler(cpl, cfg.run.dt_s, 0.0)


def test_forward_summary_from_the_latest_status_and_the_rate_is_validated():
    st = _status("table", 10, lag_p50_ns=1_500_000, lag_p999_ns=4_200_000, jitter_ns=250_000,
                 loss=0.002, bridged=7, held=3, skipped=2)
    assert forward_summary(st) == {
        "forward_lag_p50_ms": 1.5, "forward_lag_p999_ms": 4.2, "forward_jitter_ms": 0.25,
        "forward_loss": 0.002, "bridged": 7, "held": 3, "skipped": 2}
    assert forward_summary(None) == {}
    assert load_config(None, ["link.stats_rate_hz=5"]).link.stats_rate_hz == 5.0
    assert Config().link.stats_rate_hz == 2.0
    with pytest.raises(ConfigError, match="stats_rate_hz"):
        load_config(None, ["link.stats_rate_hz=0"])
