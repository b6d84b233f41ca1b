"""The delay-tolerant coupling over real Zenoh sessions on loopback (one process per node,
``rths run``): lockstep stays the default; with ``link.coupling = "delay_tolerant"`` in
realtime the master runs on its own schedule without waiting, the slaves on their own clocks
from their playout buffers, and the summary carries the link's figures."""

import pytest

from rths.orchestrate import run_distributed
from rths_core.config import load_config

pytestmark = [pytest.mark.timing, pytest.mark.distant]  # realtime; `make distant` (issue 17 open)


def test_delay_tolerant_realtime_run_completes_with_its_link_figures(tmp_path):
    sets = ["run.duration_s=8.0", f"run.out_dir='{tmp_path}'", "run.name='dt'"]
    cfg = load_config(None, [*sets, 'link.coupling="delay_tolerant"',
                             "link.default.playout_ms=6"])
    code, s = run_distributed(cfg, pace="realtime", out=tmp_path / "dt.mcap",
                              summary=tmp_path / "dt.json", quiet=True, insecure=True)
    assert code == 0 and s["status"] == "completed", s.get("abort_reason")
    assert s["steps"] == 4000
    link = s["link"]
    assert link["coupling"] == "delay_tolerant"
    for site in ("actuator", "table"):
        fig = link["sites"][site]
        assert fig["compensation"] == "stiffness"
        # it ran without waiting: the newest feedback a few steps old, never beyond the sizing
        # (on loopback, sized for 5 ms one way, the slaves run ahead of the master's step:
        # an age of 0, their answer of a seq before its target was sent, is taken)
        assert 0 <= fig["age_p50_ms"] <= 10.0 and fig["steps_over_sizing"] == 0
        assert fig["age_max_ms"] <= fig["age_assumed_max_ms"]
        assert fig["return_lag_p50_ms"] < 5.0
    # the actuator tracked what it was sent, by feedback seq (not the model's newest row)
    assert 0.05 < s["tracking"]["actuator"]["J2"] < 0.5
    assert s["recording"]["confirmed"] and not s["recording"]["missing"]
    # every step after the warm-up (250) answered: a slave ahead of its targets answers a seq
    # before the master sent it on a link faster than its sizing; the master takes it
    for site in ("actuator", "table"):
        assert s["recording"]["sent"][f"{site}/feedback"] >= 4000 - 250 - 20
    # a seq a slave skipped behind a stall is unanswered, not lost by the recording
    assert s["recording"]["lost"] == 0, s["recording"]
    assert all(n <= 20 for n in s["recording"]["unanswered"].values()), s["recording"]
