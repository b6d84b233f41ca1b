"""The link numerics of the delay-tolerant coupling (rths_core.numerics.link) and the slave's
playout buffer (rths_slave.playout): each against a closed form, and allocation-free."""

import math
import random
import tracemalloc

import pytest

from rths_core.numerics.link import (
    AgeCompensator,
    LinkDelayEstimator,
    LinkMonitor,
    TangentStiffness,
    TargetExtrapolator,
    playout_steps,
)
from rths_slave.playout import (
    EXTRAPOLATED,
    HAVE,
    MISSING,
    OK,
    OVERFLOW,
    STALE,
    PlayoutBuffer,
)

MS = 1_000_000  # ns


def test_estimator_measures_lag_and_jitter_without_synchronised_clocks():
    """A receiver clock 3.7 s ahead, 25 ms +- 20 % one way: the floor is offset + the fastest
    delay, the lag its excess, the 99 % quantile near the jitter's span (10 ms)."""
    rng = random.Random(3)
    est = LinkDelayEstimator(window=2000, bin_ns=MS // 10)
    offset = 3_700_000_000
    delays = []
    for s in range(1, 5001):
        d = int(25 * MS * (1 + rng.uniform(-0.2, 0.2)))
        delays.append(d)
        t_send = s * 2 * MS
        est.update(s, t_send, t_send + offset + d)
    window = delays[-2000:]
    assert est.floor_ns == offset + min(window)
    assert est.floor_all_ns == offset + min(delays)
    assert est.lag_ns == delays[-1] - min(window)
    q = est.lag_quantile_ns(0.99)
    exact = sorted(d - min(window) for d in window)[math.ceil(0.99 * 2000) - 1]
    assert exact < q <= exact + MS // 10  # the upper edge of its bin
    assert 9.5 * MS < q <= 10.1 * MS
    # uniform +-5 ms: E|d_i - d_j| = 10/3 ms (RFC 3550 estimator, gain 1/16)
    assert 2.5 * MS < est.jitter_ns < 4.2 * MS
    assert est.lost == 0 and est.loss == 0.0


def test_estimator_counts_loss_and_adopts_a_slower_route_within_a_window():
    est = LinkDelayEstimator(window=100, blocks=10)
    for s in range(1, 201):
        if s % 50 == 0:
            continue  # lost
        est.update(s, s * MS, s * MS + 5 * MS)
    assert est.lost == 3 and est.loss == pytest.approx(3 / 199)  # seqs 1..199 seen
    for s in range(201, 320):  # the route is now 10 ms slower
        est.update(s, s * MS, s * MS + 15 * MS)
    assert est.floor_ns == 15 * MS and est.lag_ns == 0
    assert est.floor_all_ns == 5 * MS


def test_estimator_rejects_bad_parameters():
    with pytest.raises(ValueError):
        LinkDelayEstimator(window=5, blocks=10)
    with pytest.raises(ValueError):
        LinkDelayEstimator().lag_quantile_ns(0.0)


def test_playout_steps():
    assert playout_steps(0.020, 0.010, 0.002, 0.002) == 16
    assert playout_steps(0.0, 0.0, 0.002) == 1
    with pytest.raises(ValueError):
        playout_steps(0.01, -1.0, 0.002)


def test_extrapolator_is_exact_on_a_polynomial_of_its_order():
    ex = TargetExtrapolator(2, 0.002, 2)
    f = [lambda s: 1 + 0.5 * s - 0.01 * s * s, lambda s: -3.0]
    for s in range(10, 13):
        ex.push(s, [f[0](s), f[1](s)])
    out = [0.0, 0.0]
    ex.predict(7, out)
    assert out == pytest.approx([f[0](19), -3.0])
    ex.push(20, [5.0, 5.0])  # a gap restarts the differences: hold
    ex.predict(3, out)
    assert out == [5.0, 5.0]
    lin = TargetExtrapolator(1, 0.002, 1)
    for s in range(3):
        lin.push(s, [2.0 * s])
    lin.predict(4, out)
    assert out[0] == pytest.approx(12.0)


def test_tangent_stiffness_converges_and_is_clamped():
    ts = TangentStiffness(10e6, lam=0.98, min_du=1e-7)
    for k in range(400):
        u = 0.01 * math.sin(0.05 * k)
        ts.update(u, 8e6 * u + 100.0)  # an offset does not matter: increments
    assert ts.k == pytest.approx(8e6, rel=1e-6)
    ts.update_increment(1e-3, 1e6 * 1e-3)
    for _ in range(200):
        ts.update_increment(1e-3, -1e9 * 1e-3)  # a negative slope: clamped
    assert ts.k == ts.k_min == pytest.approx(0.05 * 10e6)
    before = ts.k
    ts.update_increment(1e-9, 1.0)  # below min_du: skipped
    assert ts.k == before


def test_age_compensators_on_a_linear_spring():
    """f = k u: the stiffness prediction is exact at any age once K is learnt; the lead is
    exact on a ramp; none holds."""
    k = 12.5e6
    comps = {kind: AgeCompensator(kind, dt_s=0.002, k0=0.7 * k, lam=0.99, min_du=1e-9)
             for kind in AgeCompensator.KINDS}
    age = 30
    for j in range(1, 2000):
        u_j = 0.004 * math.sin(2 * math.pi * 2.0 * j * 0.002)
        for c in comps.values():
            c.observe(j, u_j, k * u_j)
            c.predict(0.0, age)  # the age it is used at (the chord's span)
    u_next = 0.004 * math.sin(2 * math.pi * 2.0 * (j + age) * 0.002)
    assert comps["stiffness"].predict(u_next, age) == pytest.approx(k * u_next, rel=1e-6)
    assert comps["none"].predict(u_next, age) == k * u_j
    lead = AgeCompensator("lead", dt_s=0.002, span=5)
    for j in range(1, 20):
        lead.observe(j, 0.0, 3.0 * j)
    assert lead.predict(0.0, 10) == pytest.approx(3.0 * 29)
    with pytest.raises(ValueError, match="compensation kind"):
        AgeCompensator("magic", dt_s=0.002)


def test_playout_buffer_stale_overflow_extrapolated_missing():
    b = PlayoutBuffer(8, 2, 0.002, order=1, max_extrapolate=2)
    out = [0.0, 0.0]
    assert b.next_due_ns() is None
    for s in (1, 2, 3):
        assert b.push(s, s * 2 * MS + 50 * MS, [s * 1.0, 0.0]) == OK
    assert b.depth == 3 and b.next_due_ns() == 52 * MS
    for s in (1, 2, 3):
        assert b.take(out) == HAVE and out[0] == s
    assert b.push(2, 0, [9.0, 9.0]) == STALE  # arrived after its execution time: dropped
    assert b.push(3 + 9, 0, [9.0, 9.0]) == OVERFLOW  # beyond the bound
    assert b.next_due_ns() == 58 * MS  # seq 4 missing: one dt after seq 3
    assert b.take(out) == EXTRAPOLATED and out[0] == pytest.approx(4.0)
    assert b.take(out) == EXTRAPOLATED and out[0] == pytest.approx(5.0)
    assert b.take(out) == MISSING and out[0] == pytest.approx(5.0)  # held
    assert b.push(6, 0, [6.0, 0.0]) == STALE
    assert b.push(7, 66 * MS, [7.0, 0.0]) == OK
    assert b.take(out) == HAVE and out[0] == 7.0 and b.gap == 0
    assert (b.stale, b.overflow, b.extrapolated, b.missing) == (2, 1, 2, 1)
    with pytest.raises(ValueError):
        PlayoutBuffer(0, 4, 0.002)


def test_link_numerics_do_not_grow():
    est = LinkDelayEstimator(window=500)
    buf = PlayoutBuffer(16, 4, 0.002)
    comp = AgeCompensator("stiffness", dt_s=0.002, k0=1e7, min_du=1e-9)
    lead = AgeCompensator("lead", dt_s=0.002, order=2)
    mon = LinkMonitor("actuator", 0.002, 50, window=500)
    vals = [0.0, 0.0, 0.0, 0.0]
    out = [0.0, 0.0, 0.0, 0.0]

    def step(i):
        s = i + 1
        est.update(s, s * 2 * MS, s * 2 * MS + 25 * MS + (s * 7919) % (5 * MS))
        vals[0] = math.sin(0.01 * s)
        if s % 97:
            buf.push(s, s * 2 * MS, vals)
        buf.take(out)
        buf.next_due_ns()
        for c in (comp, lead):
            c.observe(s, vals[0], 1e7 * vals[0])
            c.predict(vals[0], 30)
        mon.feedback(s, s * 2 * MS, s * 2 * MS + 20 * MS + (s * 7919) % (3 * MS))
        mon.step(s + 12)

    # traced from before the warm-up: the rings replace objects made in it (a ring of
    # per-step values untraced at the start would read as growth of its size)
    tracemalloc.start()
    for i in range(2000):
        step(i)
    snap0 = tracemalloc.take_snapshot()
    for i in range(2000, 12000):
        step(i)
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    assert sum(d.size_diff for d in snap1.compare_to(snap0, "filename")) < 2048
    assert buf.extrapolated > 0 and comp.stiff.updates > 0


def test_link_monitor_ages_and_aborts_naming_the_site_and_the_delay():
    """Feedback of step k - 6 arrives by step k (a 12 ms round trip at 2 ms), then the link is
    cut: the age grows and the monitor stops the test once beyond its sizing (10 steps)."""
    mon = LinkMonitor("actuator", 0.002, 10)
    for k in range(1, 400):
        j = k - 6
        if j >= 1:
            assert mon.feedback(j, j * 2 * MS + 7 * MS + 555, k * 2 * MS)
        assert mon.step(k) is None, k
    assert not mon.feedback(300, 0, 400 * 2 * MS)  # an old one is not the one to use
    reason = None
    k = 400
    while reason is None:  # cut
        k += 1
        reason = mon.step(k)
    assert k == 393 + 11
    assert reason.startswith("actuator: feedback 22 ms old at step 404, beyond the 20 ms the "
                             "compensation was sized for")
    s = mon.summary()
    assert s["age_p50_ms"] == 12.0 and s["age_max_ms"] == 22.0 and s["steps_over_sizing"] == 1
    assert s["age_assumed_max_ms"] == 20.0 and s["return_loss"] == 0.0
    # before the first feedback the age counts from the slave's warm-up, and aborts too
    fresh = LinkMonitor("table", 0.002, 3, start_steps=10)
    assert [fresh.step(k) is None for k in (1, 12, 13, 14)] == [True, True, True, False]


def test_slave_link_runs_on_its_own_clock_ahead_and_bridges_a_gap():
    """25 ms +- 5 ms forward, the slave's clock 1 s off: after its warm-up (250 targets) seq s
    runs once its due time (t_send + floor + playout) has come, extrapolated 3 steps ahead;
    a retransmitted target holds up the stream: the ones behind it arrive after their time
    (stale), bridged for 10 steps, then held."""
    from rths_slave.distant import SlaveLink

    dt = 2 * MS
    link = SlaveLink(0.002, playout_ms=10.0, ahead_steps=3, n_values=1, order=1,
                     max_extrapolate=10)
    rng = random.Random(5)
    skew = 1_000_000_000
    arrivals = []
    last = 0
    for s in range(1, 401):
        t = s * dt + int(25 * MS * (1 + rng.uniform(-0.2, 0.2)))
        if s == 300:
            t += 50 * MS  # retransmitted one round trip later
        last = max(last, t)
        arrivals.append((last, s))
    out = [0.0]
    ran = {}
    i = 0
    for k in range(1, 414):  # to the last target's due time (seq 400: k = 416)
        t_local = k * dt + skew
        while i < len(arrivals) and arrivals[i][0] + skew <= t_local:
            t_rx, s = arrivals[i]
            link.receive(s, s * dt, t_rx + skew, [float(s)])  # the value of a target: its seq
            i += 1
        e = link.tick(t_local, out)
        if e:
            ran[e] = (k, out[0])
    assert link.offset_ns - skew == link.est.floor_all_ns - skew < 21 * MS  # the fastest
    # one seq per tick, in order, none skipped after the start
    seqs = sorted(ran)
    assert seqs == list(range(seqs[0], seqs[-1] + 1)) and link.skipped == 0
    ks = [ran[s][0] for s in seqs]
    assert ks == list(range(ks[0], ks[0] + len(ks)))
    # in steady state a target runs (d_min + playout) / dt = 15.2 -> 16 steps after its
    # send, 3 ahead: the value of seq s is s (a ramp, exact ahead)
    assert ran[290][0] - (290 - 3) == 16 and ran[290][1] == pytest.approx(290)
    b = link.buf
    assert b.stale > 10 and b.extrapolated == 10 and b.extrapolated + b.missing == b.stale
    assert ran[303 + 9][1] == pytest.approx(312)  # bridged: still exact on a ramp
    assert ran[303 + 10][1] == pytest.approx(312)  # then held
    # the stale ones were still history: right after the gap the extrapolation is exact again
    assert ran[321 + 3][1] == pytest.approx(324)


def test_slave_link_and_master_coupling_do_not_grow():
    """The per-step paths of both ends: SlaveLink.receive + tick, DistantCoupling.feedback +
    rows + check over the step core."""
    import numpy as np

    from rths_core.config import Config
    from rths_master.core import N_FB, StepCore
    from rths_master.distant import DistantCoupling
    from rths_slave.distant import SlaveLink

    cfg = Config()
    n = 13_000
    t = np.arange(n + 10) * cfg.run.dt_s
    ag = 0.5 * np.sin(2 * math.pi * 2 * t)
    core = StepCore(cfg, ag, -ag / (2 * math.pi * 2) ** 2, force_correction=False)
    cpl = DistantCoupling(cfg, core, compensation="stiffness", max_age_steps=100)
    link = SlaveLink(0.002, 4.0, 5, 4, warmup=10)
    out = [0.0] * 4
    fb = [0.0] * (N_FB - 1) + [0]

    def step(i):
        seq = core.predict()
        link.receive(seq, seq * 2 * MS, seq * 2 * MS + 7 * MS + (seq * 7919) % MS, core.targets[0])
        e = link.tick(seq * 2 * MS + 12 * MS, out)
        if e:
            fb[0] = out[0]
            fb[3] = 1e7 * out[0]
            cpl.feedback(0, e, fb, out[0], seq * 2 * MS, seq * 2 * MS + 5 * MS)
            cpl.feedback(1, e, fb, out[3], seq * 2 * MS, seq * 2 * MS + 5 * MS)
        core.correct(cpl.rows())
        cpl.check()

    tracemalloc.start()
    for i in range(2000):
        step(i)
    snap0 = tracemalloc.take_snapshot()
    for i in range(2000, 12000):
        step(i)
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    assert sum(d.size_diff for d in snap1.compare_to(snap0, "filename")) < 2048
    assert cpl.newest[0] > 11_000 and link.buf.stale == 0
