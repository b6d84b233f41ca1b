"""The delay-tolerant coupling over real Zenoh sessions on loopback (one process per node,
``rths run``): lockstep stays the default; with ``link.coupling = "delay_tolerant"`` in
realtime the master runs on its own schedule without waiting, the slaves on their own clocks
from their playout buffers, and the summary carries the link's figures; the recording holds
the master's per-site link figures over time (``LinkStats`` on ``master/link``), which
``rths info`` and ``rths report`` show. One 8 s run, shared by the tests of this module."""

import json
import math

import numpy as np
import pytest
from harness import rerun_while_stalled, stall_failures
from rths_cli_helpers import rths

from recordings.info import run_info
from recordings.signals import load_signals
from rths.orchestrate import run_distributed
from rths_core.config import load_config

pytestmark = pytest.mark.timing  # realtime

SITES = ("actuator", "table")
END_SKIPS = 5  # skips of a stall in the last steps, after the last answer the master takes
DURATION_S, RATE_HZ = 8.0, 2.0  # link.stats_rate_hz: its default


@pytest.fixture(scope="module")
def dt_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dt")

    def attempt(i: int) -> tuple[int, dict, object]:
        out = tmp / f"a{i}"
        out.mkdir()
        sets = [f"run.duration_s={DURATION_S}", f"run.out_dir='{out}'", "run.name='dt'"]
        # sized for a 20 ms link (on a loopback of ~0.2 ms: the summary must say it does not
        # fit)
        cfg = load_config(None, [*sets, 'link.coupling="delay_tolerant"',
                                 "link.default.forward_ms=20", "link.default.playout_ms=6"])
        assert cfg.link.stats_rate_hz == RATE_HZ
        code, s = run_distributed(cfg, pace="realtime", out=out / "dt.mcap",
                                  summary=out / "dt.json", quiet=True, insecure=True)
        return code, s, out / "dt.mcap"

    # a run this machine's stalls made invalid (a clean clone's actuator once skipped 998 of
    # 4000 seqs behind them) or stopped is rerun, as a lab reruns an invalid test
    return rerun_while_stalled(attempt)


def test_delay_tolerant_realtime_run_completes_with_its_link_figures(dt_run):
    code, s, _ = dt_run
    stall_failures(code, s)
    assert s["steps"] == 4000
    link = s["link"]
    assert link["coupling"] == "delay_tolerant"
    for site in SITES:
        fig = link["sites"][site]
        assert fig["compensation"] == "stiffness"
        # it ran without waiting: the newest feedback a few steps old, never beyond the sizing
        # (on loopback, sized for 20 ms one way, the slaves run ahead of the master's step:
        # an age of 0, their answer of a seq before its target was sent, is taken)
        assert 0 <= fig["age_p50_ms"] <= 10.0 and fig["steps_over_sizing"] == 0
        assert fig["age_max_ms"] <= fig["age_assumed_max_ms"]
        assert fig["return_lag_p50_ms"] < 5.0
        # the forward path as the slave measured it (its last Status), beside the return
        for k in ("forward_lag_p50_ms", "forward_lag_p999_ms", "forward_jitter_ms"):
            assert math.isfinite(fig[k]) and fig[k] >= 0, k
        assert fig["forward_lag_p50_ms"] <= fig["forward_lag_p999_ms"]
        assert 0 <= fig["forward_loss"] < 0.01
        assert all(isinstance(fig[k], int) and fig[k] >= 0
                   for k in ("bridged", "held", "skipped"))
    # sized for 20 ms one way on a loopback of ~0.2 ms: the slaves answer seqs before the master
    # sent them, and the summary says the sizing does not fit the link (the multi-host runs,
    # sized to their links, say nothing: tests/test_multihost_distant.py)
    assert [h.split(":")[0] for h in link["sizing"]] == list(SITES), link["sizing"]
    assert all(link["sites"][x]["answered_ahead"] > 0.1 * 3750 for x in SITES)
    assert "size forward_ms to the link" in link["sizing"][0]
    # the actuator tracked what it was sent, by feedback seq (not the model's newest row)
    assert 0.05 < s["tracking"]["actuator"]["J2"] < 0.5
    assert s["recording"]["confirmed"] and not s["recording"]["missing"]
    # every step after the warm-up (250) answered but those the slave itself skipped behind a
    # stall of its own (the master's gaps in its answers are the slave's skipped count); a
    # slave ahead of its targets answers a seq before the master sent it on a link faster
    # than its sizing, and the master takes it. A stall in the run's last steps skips seqs
    # whose next answer comes after the master's last step (a clean clone: 210 skipped, 209
    # gaps): those few the master cannot see as gaps (END_SKIPS, as the -5 below)
    rec = s["recording"]
    for site in SITES:
        unanswered = rec["unanswered"].get(f"{site}/feedback", 0)
        skipped = link["sites"][site]["skipped"]
        assert 0 <= skipped - unanswered <= END_SKIPS, (site, rec, link["sites"][site])
        assert rec["sent"][f"{site}/feedback"] + unanswered >= 4000 - 250 - 5, (site, rec)
        assert unanswered < 0.1 * 4000, (site, rec)  # a slave that mostly keeps up
    # a seq a slave skipped is unanswered, not lost by the recording
    assert rec["lost"] == 0, rec


def test_the_recording_holds_each_sites_link_figures_at_the_rate(dt_run):
    code, s, path = dt_run
    stall_failures(code, s)
    sig = load_signals(path)
    assert sig.link_sites() == list(SITES)
    n_total = 0
    for site in SITES:
        d = sig.link_stats(site)
        n = len(d["seq"])
        n_total += n
        # one per 1/rate over the run, plus the last one after the end
        assert DURATION_S * RATE_HZ - 2 <= n <= DURATION_S * RATE_HZ + 2, n
        gaps_s = np.diff(d["t_ns"][:-1]) * 1e-9
        assert np.median(gaps_s) == pytest.approx(1 / RATE_HZ, rel=0.1)
        assert np.all(np.diff(d["seq"]) >= 0) and d["seq"][-1] == s["steps"]
        for k in ("fwd_lag_p50_ns", "fwd_lag_p999_ns", "fwd_jitter_ns", "fwd_loss",
                  "ret_lag_p50_ns", "ret_lag_p999_ns", "ret_jitter_ns", "ret_loss"):
            assert np.all(np.isfinite(d[k]) & (d[k] >= 0)), k
        # the forward figures are the slave's own (its Status): once it ran targets it has
        # measured them (a quantile is a 100 us bin's upper edge: > 0), as has the master
        ran = d["status_seq"] > 0
        assert ran[-1] and np.all(d["fwd_lag_p50_ns"][ran] > 0)
        assert d["ret_lag_p50_ns"][-1] > 0
        fig = s["link"]["sites"][site]
        assert np.all(d["age_assumed_ns"] == fig["age_assumed_max_ms"] * 1e6)
        assert np.all(d["age_max_ns"] <= d["age_assumed_ns"])
        assert d["age_max_ns"].max() * 1e-6 == pytest.approx(fig["age_max_ms"])
        assert np.all(d["stiffness"] > 0)
        # the slave's counts only grow; the last sample, after the end, is the summary's
        for k in ("bridged", "held", "skipped", "late"):
            assert np.all(np.diff(d[k]) >= 0), k
        assert [int(d[k][-1]) for k in ("bridged", "held", "skipped")] == [
            fig["bridged"], fig["held"], fig["skipped"]]
        assert int(d["late"][-1]) == s["late_targets"][site]
        assert d["fwd_lag_p999_ns"][-1] * 1e-6 == pytest.approx(fig["forward_lag_p999_ms"])
    # counted on both sides: the recording is confirmed with them
    assert s["recording"]["sent"]["master/link"] == n_total
    assert s["recording"]["written"]["master/link"] == n_total


def test_rths_info_and_report_show_the_link(dt_run, tmp_path):
    code, s, path = dt_run
    stall_failures(code, s)
    d = run_info(path)
    assert d["status"] == "completed" and set(d["link"]) == set(SITES)
    for site in SITES:
        row, fig = d["link"][site], s["link"]["sites"][site]
        assert row["forward_lag_p999_ms"] == pytest.approx(fig["forward_lag_p999_ms"])
        assert row["age_max_ms"] == pytest.approx(fig["age_max_ms"])
        assert row["age_assumed_ms"] == pytest.approx(fig["age_assumed_max_ms"])
        assert row["late"] == s["late_targets"][site]
    p = rths("info", path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    at = lines.index("Link (delay-tolerant; lag above the fastest delay, at the end):")
    assert "fwd lag p50/p99.9 [ms]" in lines[at + 1] and "age max/assumed [ms]" in lines[at + 1]
    assert [ln.split()[0] for ln in lines[at + 2:at + 4]] == list(SITES)
    assert json.loads(rths("info", path, "--json").stdout)["link"] == json.loads(
        json.dumps(d["link"]))
    out = tmp_path / "fig"
    p = rths("report", path, "--no-numerical", "--out", out)
    assert p.returncode == 0, p.stderr
    for site in SITES:
        png = out / f"link_{site}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        assert png.name in (out / "index.html").read_text()


def test_the_printed_summary_shows_each_sites_link_and_the_sizing_hint(dt_run, capsys,
                                                                      monkeypatch):
    from rths.cli import _print_summary

    _code, s, _ = dt_run
    monkeypatch.setenv("COLUMNS", "2000")  # rich wraps long cells at the terminal's width
    _print_summary(s)
    err = " ".join(capsys.readouterr().err.split())
    for site in SITES:
        assert f"{site} link" in err and "sized for" in err, err
    assert "link sizing" in err and "faster than its sizing" in err, err
    assert "steps no slave answered" in err or not any(s["recording"]["unanswered"].values())
