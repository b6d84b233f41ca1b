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
