"""The realtime tests' rerun rule (``tests/harness.py``: ``stall_failures``, ``stalled``): a
run judged invalid by this machine's stalls alone (its timing criteria, the due steps a
delay-tolerant slave skipped, a site's saturation where its slave skipped seqs), or stopped
by them (a miss streak, a site at its limits whose slave skipped), is rerun; any other failed
criterion fails the test at once. Checked on verdicts built by the product's own
``rths_core.acceptance``."""

from __future__ import annotations

import pytest
from harness import stall_failures

from rths.verdict import EXIT_INVALID, exit_code
from rths_core.acceptance import AcceptanceConfig, judge, verdict

ACC = AcceptanceConfig()


def _summary(*figures: tuple[str, str | None, float], skipped: dict[str, int]) -> dict:
    v = verdict([judge(ACC, name, value, site) for name, site, value in figures])
    return {"status": "completed", "verdict": v,
            "link": {"sites": {site: {"skipped": n} for site, n in skipped.items()}}}


def test_a_run_invalid_by_its_stalls_alone_is_rerun():
    s = _summary(("skipped", "actuator", 0.10), ("misses", "table", 0.0),
                 ("stall", None, 0.25), skipped={"actuator": 400, "table": 0})
    code = exit_code(s)
    assert code == EXIT_INVALID  # the product's word on it: invalid
    assert stall_failures(code, s) == [("skipped", "actuator"), ("stall", None)]
    # a saturation where the site's slave skipped seqs (its target jumped) is a stall's too
    s = _summary(("saturation", "actuator", 1), skipped={"actuator": 3, "table": 0})
    assert stall_failures(exit_code(s), s) == [("saturation", "actuator")]


def test_a_valid_run_is_not_rerun():
    s = _summary(("skipped", "actuator", 0.0), ("stall", None, 0.002),
                 skipped={"actuator": 0, "table": 0})
    assert exit_code(s) == 0 and stall_failures(0, s) == []


@pytest.mark.parametrize("figures, skipped", [
    ((("energy_error", "actuator", 0.9),), {"actuator": 0}),
    ((("saturation", "table", 2),), {"table": 0}),  # a limit without a skip: the test's
    ((("stall", None, 0.3), ("j2", "actuator", 0.5)), {"actuator": 50}),
])
def test_any_other_failed_criterion_fails_at_once(figures, skipped):
    s = _summary(*figures, skipped=skipped)
    with pytest.raises(AssertionError):
        stall_failures(exit_code(s), s)


def _aborted(why: str, skipped: dict[str, int], *figures: tuple[str, str | None, float]) -> dict:
    s = {"status": "aborted", "abort_reason": why,
         "link": {"sites": {site: {"skipped": n} for site, n in skipped.items()}}}
    if figures:
        s["verdict"] = verdict([judge(ACC, name, value, site) for name, site, value in figures])
    return s


def test_a_run_the_stalls_stopped_is_rerun_and_no_other_abort_is():
    from harness import stalled

    streak = "250 consecutive deadline misses of actuator at step 1184"
    assert stalled(2, _aborted(streak, {})) == streak
    jump = "table at its limits (target refused, per-step jump) at step 3694"
    assert stalled(2, _aborted(jump, {"actuator": 0, "table": 670})).startswith(jump)
    # a limit where the site's slave skipped nothing is the test's, as any other abort
    assert stalled(2, _aborted(jump, {"actuator": 40, "table": 0})) is None
    assert stalled(2, _aborted("acceptance monitor energy_error (actuator) 90.00 % >= fail "
                               "50.00 % at step 900 (abort_on)", {"actuator": 9})) is None
    # completed: valid is not rerun; invalid by the stalls alone is
    ok = _summary(("stall", None, 0.002), skipped={"actuator": 0})
    assert stalled(0, ok) is None
    bad = _summary(("stall", None, 0.3), skipped={"actuator": 0})
    assert "('stall', None)" in stalled(exit_code(bad), bad)


WATCHDOG = ("table went safe: watchdog: no valid target for 500 ms (link cut or master lost; "
            "22 bridged, 241 held, {} stale); 1.0 ms past its bound (at step 762)")


def test_a_watchdog_behind_the_masters_stall_is_rerun_and_no_other_watchdog_is():
    from harness import stalled

    # stale targets came, and the master's own timing failed: the master stalled
    why = WATCHDOG.format(261)
    assert "['stall']" in stalled(2, _aborted(why, {}, ("stall", None, 0.6)))
    # the master's timing valid: the code's (a clean clone's, its Schedule's first stamp)
    assert stalled(2, _aborted(why, {}, ("stall", None, 0.003))) is None
    assert stalled(2, _aborted(why, {})) is None
    # no stale target (a cut link, a lost master): the test's, whatever the master's timing
    assert stalled(2, _aborted(WATCHDOG.format(0), {}, ("stall", None, 0.6))) is None
    assert stalled(2, _aborted("table went safe: watchdog: no valid target for 500 ms (link "
                               "cut or master lost; 0 bridged, 250 held)", {},
                               ("stall", None, 0.6))) is None


def test_rerun_while_stalled_stops_at_the_first_run_the_stalls_left_alone():
    from harness import rerun_while_stalled

    stopped = _aborted("250 consecutive deadline misses of actuator at step 1184", {})
    ok = _summary(("stall", None, 0.002), skipped={"actuator": 0})
    runs = []

    def settle():  # before each rerun, never before the first run nor after the last
        runs.append("settle")
        return "quiet"

    def attempt(i):
        runs.append(i)
        return (2, stopped, i) if i < 2 else (0, ok, i)

    assert rerun_while_stalled(attempt, settle=settle) == (0, ok, 2)
    assert runs == [1, "settle", 2]
    # every attempt stalled: the last one's result, for the test's own asserts to judge
    runs.clear()
    assert rerun_while_stalled(lambda i: runs.append(i) or (2, stopped, i), 3,
                               settle=settle)[2] == 3
    assert runs == [1, "settle", 2, "settle", 3]
    # a failure that is not the stalls' is not rerun (its asserts fail it at once)
    runs.clear()
    other = _aborted("acceptance monitor energy_error (actuator) at step 9 (abort_on)", {})
    assert rerun_while_stalled(lambda i: runs.append(i) or (2, other), settle=settle)[1] is other
    assert runs == [1]


def test_a_rerun_waits_for_the_machines_quiet_within_its_bound():
    from harness import lateness, wait_for_quiet

    found = iter([(0.20, 0.009), (0.05, 0.004), (0.0, 0.0004)])
    probes = []

    def probe():
        probes.append(1)
        return next(found)

    why = wait_for_quiet(10.0, 0.02, probe, poll_s=0.0)
    assert why.startswith("quiet") and len(probes) == 3 and "3 probes" in why
    # never quiet: it gives up at its bound, and says so
    why = wait_for_quiet(0.0, 0.02, lambda: (0.5, 0.02), poll_s=0.0)
    assert why.startswith("still not quiet") and "50.0% of 2 ms sleeps" in why
    # the real probe counts the sleeps past its bound: every one past 0 s, none past 1 s
    assert lateness(20, 0.001, 0.0)[0] == 1.0
    frac, worst = lateness(20, 0.001, 1.0)
    assert frac == 0.0 and 0.0 <= worst < 1.0


def test_rerun_while_stalled_takes_the_tests_own_rule():
    """``judge``: a test that accepts a completed invalid run as it is reruns only aborts."""
    from harness import rerun_while_stalled, stalled

    invalid = _summary(("stall", None, 0.3), skipped={"actuator": 0})
    runs = []
    only_aborts = lambda code, s: stalled(code, s) if code == 2 else None  # noqa: E731
    assert rerun_while_stalled(lambda i: runs.append(i) or (4, invalid), judge=only_aborts)
    assert runs == [1]  # the canary: the default rule reruns it
    assert rerun_while_stalled(lambda i: runs.append(i) or (4, invalid), 2,
                               settle=lambda: "quiet") and runs == [1, 1, 2]
