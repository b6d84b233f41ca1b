"""Report figures from a recording: what people would rather look at than read.

``rths report FILE.mcap [--out DIR]`` writes PNGs next to the recording (or into DIR):

* ``response.png``: drift x, absolute floor acceleration, ground acceleration, AMD force;
* ``tracking.png``: desired vs measured specimen deformation and table displacement, with the
  tracking error;
* ``hysteresis.png``: the paper's three loops (Fig. 8 / 11): f_m vs x_m (true), f_m vs x_r
  (what the model would see uncorrected) and f~_m vs x_r (corrected), with loop areas;
* ``latency.png``: round-trip-time histogram against the 2 ms budget, per slave.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.codec import FEEDBACK_I, STATE_I, TARGET_I, TARGETS_I, decode
from recordings.mcap_io import read_messages, read_metadata
from rths.metrics import loop_area


@dataclass
class RunSeries:
    """Per-step series of a recording, indexed by step (seq); list fields of a message (per
    DOF, per site) are 2-D arrays (step, index)."""

    state: dict[str, np.ndarray]
    target: dict[str, dict[str, np.ndarray]]  # site -> field -> series
    feedback: dict[str, dict[str, np.ndarray]]
    sites: dict[str, str]  # site name -> kind, config order


def recording_sites(cfg: dict) -> dict[str, str]:
    """Site name -> kind from a recording's config metadata (config order)."""
    from rths.config import validate_config
    try:
        c = validate_config(cfg, "<recording>")
    except Exception:  # an old or foreign config: the paper's two sites
        return {"actuator": "actuator", "table": "table"}
    return {n: c.sites[n].kind for n in c.site_names()}


def load_series(path: Path) -> RunSeries:
    import json
    cfg = json.loads(read_metadata(path).get("config", {}).get("json", "{}"))
    sites = recording_sites(cfg)
    names = list(sites)
    rows: dict[str, dict[int, list]] = {"State": {}}
    for name in names:
        rows[f"{name}/target"] = {}
        rows[f"{name}/feedback"] = {}
    for m in read_messages(path):
        if m.msg_type not in ("State", "Target", "Feedback", "Targets"):
            continue
        d = decode(m.payload)
        if m.msg_type == "State":
            rows["State"][d[2]] = d
        elif m.msg_type == "Targets":  # every site's targets in one message
            v = d[TARGETS_I["values"]]
            for i, name in enumerate(names):
                rows[f"{name}/target"][d[2]] = d[:4] + v[4 * i:4 * i + 4]
        else:
            site, stream = m.topic.split("/")[-2:]
            if f"{site}/{stream}" in rows:
                rows[f"{site}/{stream}"][d[2]] = d
    seqs = sorted(rows["State"])
    if not seqs:
        raise ValueError(f"{path}: no State messages")
    n = seqs[-1] + 1

    def series(src: dict[int, list], index: dict[str, int]) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        if not src:
            return {k: np.full(n, np.nan) for k in index}
        first = next(iter(src.values()))
        for k, i in index.items():
            w = len(first[i]) if isinstance(first[i], list) else 0
            out[k] = np.full((n, w), np.nan) if w else np.full(n, np.nan)
        for seq, d in src.items():
            if 0 <= seq < n:
                for k, i in index.items():
                    out[k][seq] = d[i]
        return out

    return RunSeries(
        state=series(rows["State"], STATE_I),
        target={s: series(rows[f"{s}/target"], TARGET_I) for s in names},
        feedback={s: series(rows[f"{s}/feedback"], FEEDBACK_I) for s in names},
        sites=sites,
    )


def make_report(path: Path, out_dir: Path | None = None) -> list[Path]:
    """Write the figures; dt and the specimen scale come from the recording's config."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = load_series(Path(path))
    out_dir = Path(out_dir) if out_dir else Path(path).parent
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = json.loads(read_metadata(path).get("config", {}).get("json", "{}"))
    dt = cfg.get("run", {}).get("dt_s", 0.002)
    st = s.state
    n = len(st["disp_m"])
    t = np.arange(n) * dt
    acts = [k for k, v in s.sites.items() if v == "actuator"]
    tabs = [k for k, v in s.sites.items() if v == "table"]
    site_i = {k: i for i, k in enumerate(s.sites)}
    files = []

    fig, ax = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    ndof = st["disp_m"].shape[1]
    for j in range(ndof):
        ax[0].plot(t, st["disp_m"][:, j] * 1e3, lw=0.8, label=f"floor {j + 1}")
        ax[1].plot(t, st["abs_accel_mps2"][:, j], lw=0.8, label=f"floor {j + 1} (abs.)")
        ax[2].plot(t, st["restoring_n"][:, j] / 1e3, lw=0.8, label=f"DOF {j + 1}")
    ax[0].set_ylabel("floor displacement x [mm]")
    ax[1].plot(t, st["ground_accel_mps2"], lw=0.6, alpha=0.7, label="ground z''")
    ax[1].set_ylabel("accel. [m/s²]")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].set_ylabel("R [kN]")
    for name in tabs:
        tt = s.target[name]
        s_amd = cfg.get("sites", {}).get(name, {}).get("amd_force_scale", 20.0)
        ax[3].plot(t, tt["force_n"] * s_amd / 1e3, lw=0.8, label=f"{name}: desired u = -G x'")
        ax[3].plot(t, st["force_meas_n"][:, site_i[name]] * s_amd / 1e3, lw=0.6,
                   label=f"{name}: measured (scaled)")
    ax[3].set_ylabel("AMD force on model [kN]")
    ax[3].set_xlabel("t [s]")
    ax[3].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{Path(path).name}: response")
    fig.tight_layout()
    files.append(out_dir / "response.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    names = list(s.sites)
    fig, ax = plt.subplots(len(names), 1, figsize=(10, 3 * len(names)), sharex=True,
                           squeeze=False)
    for a, name in zip(ax[:, 0], names, strict=True):
        ta, fa = s.target[name], s.feedback[name]
        a.plot(t, ta["disp_m"] * 1e3, lw=0.8, label="desired")
        a.plot(t, fa["disp_m"] * 1e3, lw=0.8, label="measured")
        a.plot(t, (fa["disp_m"] - ta["disp_m"]) * 1e3, lw=0.6, label="error")
        a.set_ylabel(f"{name} [mm]")
        a.legend(loc="upper right", fontsize=8)
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle("tracking")
    fig.tight_layout()
    files.append(out_dir / "tracking.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    for name in acts:
        fa, ta = s.feedback[name], s.target[name]
        i = site_i[name]
        f_meas = st["force_meas_n"][:, i]
        ok = np.isfinite(fa["disp_m"]) & np.isfinite(f_meas)
        x_m = fa["disp_m"][ok] * 1e3
        x_r = ta["disp_m"][ok] * 1e3
        f_m = f_meas[ok] / 1e3
        f_c = st["force_corr_n"][:, i][ok] / 1e3
        fig, ax = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
        for a, (xx, ff, title) in zip(ax, ((x_m, f_m, "f_m vs x_m (true)"),
                                           (x_r, f_m, "f_m vs x_r (uncorrected)"),
                                           (x_r, f_c, "f~_m vs x_r (corrected)")), strict=True):
            a.plot(xx, ff, lw=0.5)
            area = loop_area(xx * 1e-3, ff * 1e3) if len(xx) > 3 else 0.0
            a.set_title(f"{title}\nloop area {area:+.1f} J")
            a.set_xlabel("deformation [mm]")
            a.grid(alpha=0.3)
        ax[0].set_ylabel(f"{name}: specimen force [kN]")
        fig.tight_layout()
        files.append(out_dir / ("hysteresis.png" if len(acts) == 1 else f"hysteresis_{name}.png"))
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for label, i in site_i.items():
        r = st["rtt_ns"][:, i]
        r = r[np.isfinite(r) & (r >= 0)] * 1e-6
        if r.size:
            ax.hist(r, bins=np.linspace(0, max(3.0, float(np.percentile(r, 99.9))), 120),
                    histtype="step", label=f"{label} (p50 {np.median(r):.3f} ms)", log=True)
    ax.axvline(2.0, color="r", ls="--", label="2 ms budget")
    ax.set_xlabel("round-trip time [ms]")
    ax.set_ylabel("steps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.append(out_dir / "latency.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files
