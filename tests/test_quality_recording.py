"""The integrity monitors in the recording (master/quality, issue 21) over real Zenoh sessions
on loopback (four OS processes): every Quality sample equals a recomputation from the
recorded signals (targets, feedbacks, the model's corrected forces), the summary stored in
the file carries the verdict, and ``rths info`` reads it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgpack
import numpy as np
import pytest

from protocol.messages import Quality
from recordings.info import run_info
from recordings.mcap_reader import read_messages
from recordings.signals import load_signals
from rths.orchestrate import run_distributed
from rths_core.config import load_config
from rths_core.monitors import SiteMonitor

pytestmark = pytest.mark.skipif(not Path("/work/shared/ground_motions").is_dir(),
                                reason="ground motions not available")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("quality")
    cfg = load_config(None, ["run.duration_s=6.0", f"run.out_dir='{tmp}'", "run.name='q'",
                             "acceptance.sample_rate_hz=20"])
    code, summary = run_distributed(cfg, pace="afap", out=tmp / "q.mcap",
                                    summary=tmp / "q.json", quiet=True)
    return cfg, code, summary, tmp / "q.mcap"


def _quality(path: Path) -> list[dict]:
    names = list(Quality.model_fields)
    return [dict(zip(names, msgpack.unpackb(m.payload, raw=False)[2:], strict=True))
            for m in read_messages(path) if m.msg_type == "Quality"]


def test_quality_samples_equal_a_recomputation_from_the_recorded_signals(run):
    cfg, code, summary, path = run
    assert code == 0 and summary["status"] == "completed", summary.get("abort_reason")
    qs = _quality(path)
    sig = load_signals(path)
    n = sig.n
    sites = cfg.site_names()
    assert {q["site"] for q in qs} == set(sites)
    assert summary["recording"]["sent"]["master/quality"] == len(qs)  # all recorded
    dt = cfg.run.dt_s
    w = int(round(cfg.acceptance.window_s / dt))
    st = sig.rec.streams
    for i, site in enumerate(sites):
        table = cfg.sites[site].kind == "table"
        tg, fb = st[f"{site}/target"], st[f"{site}/feedback"]
        c = tg.on_grid("accel_mps2" if table else "disp_m", n)
        m = fb.on_grid("accel_mps2" if table else "disp_m", n)
        xc, xm = tg.on_grid("disp_m", n), fb.on_grid("disp_m", n)
        f = fb.on_grid("force_n", n)
        fc = st["master/state"].on_grid(f"force_corr_n[{i}]", n)
        flags = fb.on_grid("flags", n)
        site_cfg = cfg.sites[site]
        scale = (site_cfg.amd_force_scale if table
                 else site_cfg.force_scale / site_cfg.disp_scale)
        mon = SiteMonitor(site, dt, w, scale)
        mine = {q["seq"]: q for q in qs if q["site"] == site}
        assert len(mine) >= 10
        checked = 0
        for k in range(1, n):
            mon.update(c[k], m[k], f[k], fc[k], xc[k], xm[k], int(flags[k]), k,
                       lambda _b: 0.0)
            q = mine.get(k)
            if q is None:
                continue
            checked += 1
            for field, mine_v in (("tracking_indicator", mon.ti), ("energy_error_j", mon.e_err),
                                  ("delay_s", mon.delay_s), ("j1", mon.j1), ("j2", mon.j2),
                                  ("j3", mon.j3), ("tracking_indicator_rate", mon.ti_rate)):
                assert q[field] == pytest.approx(mine_v, rel=1e-9, abs=1e-15), (site, k, field)
            assert q["saturations"] == mon.n_events
        assert checked == len(mine)  # every sample, the final one included
    last = max(qs, key=lambda q: q["seq"])
    assert last["seq"] == summary["steps"]
    assert last["verdict"] == summary["verdict"]["verdict"]
    assert np.isfinite([q["energy_error_ratio"] for q in qs]).all()


def test_the_verdict_is_in_the_recording_and_rths_info(run):
    _cfg, _code, summary, path = run
    d = run_info(path)
    assert d["verdict"]["verdict"] == summary["verdict"]["verdict"]
    assert d["verdict"]["source"] == "summary"
    p = subprocess.run([sys.executable, "-m", "rths.cli", "info", str(path), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["verdict"]["verdict"] == summary["verdict"]["verdict"]
    p = subprocess.run([sys.executable, "-m", "rths.cli", "info", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert "Verdict:" in p.stdout
