"""The delay-tolerant coupling's numerics closed around the paper's test (El Centro x 0.2 with
AMD, the real slave loops: PID + TSC against the emulated plants) over an emulated link of
5-25 ms each way, +-20 % jitter, 0.1 % loss (rths.distant_study): the chosen compensation
(the slave extrapolates its targets over the playout, the master predicts each force with the
on-line tangent stiffness) keeps peak drift within 5 % of lockstep without delay and the
actuator's J2 within 2x; without any compensation the same links amplify the response."""

import pytest

from rths.distant_study import paper_case, run_delayed

DELAYS_MS = (5.0, 10.0, 25.0)


@pytest.fixture(scope="module")
def reference():
    return run_delayed(paper_case(), 0.0, "lockstep")


def _j2(r):
    return r["tracking"]["actuator"]["J2"]


@pytest.mark.parametrize("delay_ms", DELAYS_MS)
def test_compensated_link_matches_lockstep(reference, delay_ms):
    r = run_delayed(paper_case(), delay_ms, "stiffness", ahead=1.0, jitter=0.2, loss=0.001)
    assert r["status"] == "completed", r["abort_reason"]
    assert r["steps"] == reference["steps"] > 20_000
    assert r["peak_drift_m"] == pytest.approx(reference["peak_drift_m"], rel=0.05)
    assert 0.5 * _j2(reference) < _j2(r) < 2.0 * _j2(reference)
    # the link really was that slow, lossy and jittery: the feedback's age, targets that came
    # after their execution time (dropped) and the gaps the slave extrapolated over
    age = min(r["age_steps_p50"].values())
    assert age >= delay_ms * 1e-3 / 0.002 * 0.8 * 0.5 + 1
    assert sum(r["stale"].values()) > 0 and sum(r["extrapolated"].values()) > 0
    # the estimators measured the +-20 % jitter: the lag's median near the middle of its span
    # above the fastest delay (0.2 delay), the 99.9 % quantile the retransmissions (2 delay)
    for lag in (*r["forward_lag_ms"].values(), *r["return_lag_ms"].values()):
        assert 0.15 * delay_ms < lag["q50"] <= 0.3 * delay_ms, lag
        assert lag["q99.9"] > 0.4 * delay_ms + 0.2, lag


@pytest.mark.parametrize("delay_ms", DELAYS_MS)
def test_without_compensation_the_same_links_amplify(reference, delay_ms):
    """The canary the other way: the same link held (no extrapolation, no prediction) runs,
    but its peak drift is far beyond 5 % of lockstep."""
    r = run_delayed(paper_case(), delay_ms, "none", ahead=0.0, jitter=0.2, loss=0.001)
    assert r["steps"] > 0.5 * reference["steps"]
    assert r["peak_drift_m"] > 1.4 * reference["peak_drift_m"], r["peak_drift_m"]


def test_master_aborts_naming_the_site_and_the_delay():
    """A feedback older than the compensation was sized for stops the test (here a 25 ms
    link against a master sized for 10 ms of age)."""
    r = run_delayed(paper_case(), 25.0, "stiffness", max_age_steps=5)
    assert r["status"] == "aborted"
    assert "feedback" in r["abort_reason"] and "ms old" in r["abort_reason"]
    assert r["abort_reason"].split(":")[0] in ("actuator", "table")
    assert "beyond the 10 ms the compensation was sized for" in r["abort_reason"]


def test_master_coupling_predicts_each_force_over_its_age():
    """rths_master.distant.DistantCoupling over the step core: a linear specimen answered
    6 steps late; once the stiffness is learnt the force the model gets is k x the
    deformation the master sends for this step, not the 6-step-old one."""
    import math

    import numpy as np

    from rths_core.config import Config
    from rths_master.core import N_FB, StepCore
    from rths_master.distant import DistantCoupling

    cfg = Config()
    t = np.arange(3101) * cfg.run.dt_s
    ag = 0.5 * np.sin(2 * math.pi * 2 * t)
    core = StepCore(cfg, ag, -ag / (2 * math.pi * 2) ** 2, force_correction=False)
    cpl = DistantCoupling(cfg, core, compensation={"actuator": "stiffness", "table": "none"},
                          max_age_steps=20)
    k = 12.5e6
    sent = {}
    for _ in range(3000):
        seq = core.predict()
        sent[seq] = [list(x) for x in core.targets]
        j = seq - 6
        if j >= 1:
            for i in range(2):
                fb = [0.0] * (N_FB - 1) + [0]
                fb[0] = sent[j][i][0]
                fb[3] = k * sent[j][i][0] if i == 0 else sent[j][i][3]
                cpl.feedback(i, j, fb, sent[j][i][0 if i == 0 else 3], j * 2_000_000,
                             seq * 2_000_000)
        rows = cpl.rows()
        core.correct(rows)
        assert core.check() is None and cpl.check() is None
    assert rows[0][3] == pytest.approx(k * core.targets[0][0], rel=1e-6)
    assert rows[1][3] == sent[seq - 6][1][3]  # none: held
    s = cpl.summary()
    assert s["actuator"]["age_p50_ms"] == 12.0 and s["actuator"]["compensation"] == "stiffness"
    assert s["actuator"]["stiffness_final"] == pytest.approx(k, rel=1e-6)
    reason, steps = None, 0
    while reason is None and steps < 30:  # a cut: no feedback any more; the sizing runs out
        core.predict()
        steps += 1
        reason = cpl.check()
    assert steps == 20 - 6 + 1  # the newest was 6 steps old
    assert reason.startswith(f"actuator: feedback 42 ms old at step {core.k}, beyond the 40 ms")


def test_a_cut_link_aborts_the_master_and_takes_every_slave_safe():
    """Issue 17: a 1 s cut at 25 ms delay: the master aborts naming the site and the age
    within its sizing; every slave goes safe on its own watchdog (the abort cannot reach it)
    within watchdog_steps dt of its last target; no stale target is ever executed."""
    cfg = paper_case()
    r = run_delayed(cfg, 25.0, "stiffness", cut_s=(15.0, 1.0))
    assert r["status"] == "aborted"
    site = r["abort_reason"].split(":")[0]
    assert site in ("actuator", "table") and "ms old at step" in r["abort_reason"]
    sized_s = max(v["age_assumed_max_ms"] for v in r["link"].values()) * 1e-3
    assert 15.0 < r["abort_t_s"] <= 15.0 + sized_s + 0.002
    bound_s = cfg.safety.watchdog_steps * cfg.run.dt_s
    for name, t_safe in r["safe_at_s"].items():
        assert t_safe is not None, name
        # its last target ran at most playout + one step after the cut began
        assert 15.0 + bound_s <= t_safe <= 15.0 + bound_s + 0.05, (name, t_safe)
        assert t_safe < 16.0  # safe before the link is back
    assert r["stale_executed"] == {"actuator": 0, "table": 0}


def test_the_seed_sweep_reports_each_seed_against_lockstep():
    """``python -m rths.distant_study --seeds N``: the chosen scheme over N seeds of the link's
    jitter and loss (the sizing rule for slow links in docs/distributed.md comes from it)."""
    from rths.distant_study import seed_sweep

    text = seed_sweep(2, 10.0, 0.001, forgetting=0.97)
    lines = text.splitlines()
    assert "forgetting 0.97" in lines[0] and len(lines) == 3
    for ln in lines[1:]:
        pct = float(ln.split(":")[1].split("%")[0])
        assert "(completed)" in ln and abs(pct) < 5.0, ln
