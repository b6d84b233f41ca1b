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

from protocol.codec import FEEDBACK_I, STATE_I, TARGET_I, decode
from recordings.mcap_io import read_messages, read_metadata
from rths.metrics import loop_area


@dataclass
class RunSeries:
    """Per-step series of a recording, indexed by step (seq)."""

    state: dict[str, np.ndarray]
    target: dict[str, dict[str, np.ndarray]]  # slave -> field -> series
    feedback: dict[str, dict[str, np.ndarray]]


def load_series(path: Path) -> RunSeries:
    rows: dict[str, dict[int, list]] = {"State": {}, "actuator/target": {}, "table/target": {},
                                        "actuator/feedback": {}, "table/feedback": {}}
    for m in read_messages(path):
        if m.msg_type not in ("State", "Target", "Feedback", "Targets"):
            continue
        d = decode(m.payload)
        if m.msg_type == "State":
            rows["State"][d[2]] = d
        elif m.msg_type == "Targets":  # both slaves' targets in one message
            rows["actuator/target"][d[2]] = d[:4] + d[4:8]
            rows["table/target"][d[2]] = d[:4] + d[8:12]
        else:
            slave, stream = m.topic.split("/")[-2:]
            rows[f"{slave}/{stream}"][d[2]] = d
    seqs = sorted(rows["State"])
    if not seqs:
        raise ValueError(f"{path}: no State messages")
    n = seqs[-1] + 1

    def series(src: dict[int, list], index: dict[str, int]) -> dict[str, np.ndarray]:
        out = {k: np.full(n, np.nan) for k in index}
        for seq, d in src.items():
            if 0 <= seq < n:
                for k, i in index.items():
                    out[k][seq] = d[i]
        return out

    return RunSeries(
        state=series(rows["State"], STATE_I),
        target={s: series(rows[f"{s}/target"], TARGET_I) for s in ("actuator", "table")},
        feedback={s: series(rows[f"{s}/feedback"], FEEDBACK_I) for s in ("actuator", "table")},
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
    disp_scale = cfg.get("coupling", {}).get("disp_scale", 0.5)
    n = len(s.state["disp_m"])
    t = np.arange(n) * dt
    st, fa, ta = s.state, s.feedback["actuator"], s.target["actuator"]
    fb_t, tt = s.feedback["table"], s.target["table"]
    files = []

    fig, ax = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    ax[0].plot(t, st["disp_m"] * 1e3, lw=0.8)
    ax[0].set_ylabel("drift x [mm]")
    ax[1].plot(t, st["accel_mps2"] + st["ground_accel_mps2"], lw=0.8, label="floor (abs.)")
    ax[1].plot(t, st["ground_accel_mps2"], lw=0.6, alpha=0.7, label="ground z''")
    ax[1].set_ylabel("accel. [m/s²]")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, st["restoring_n"] / 1e3, lw=0.8)
    ax[2].set_ylabel("R [kN]")
    ax[3].plot(t, st["amd_cmd_n"] / 1e3, lw=0.8, label="desired u = -G x'")
    ax[3].plot(t, st["amd_force_n"] / 1e3, lw=0.6, label="measured (scaled)")
    ax[3].set_ylabel("AMD force on model [kN]")
    ax[3].set_xlabel("t [s]")
    ax[3].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{Path(path).name}: response")
    fig.tight_layout()
    files.append(out_dir / "response.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(t, ta["disp_m"] * 1e3, lw=0.8, label="desired δ_d")
    ax[0].plot(t, fa["disp_m"] * 1e3, lw=0.8, label="measured δ_m")
    ax[0].plot(t, (fa["disp_m"] - ta["disp_m"]) * 1e3, lw=0.6, label="error")
    ax[0].set_ylabel("specimen [mm]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, tt["disp_m"] * 1e3, lw=0.8, label="desired y = x + z")
    ax[1].plot(t, fb_t["disp_m"] * 1e3, lw=0.8, label="measured")
    ax[1].plot(t, (fb_t["disp_m"] - tt["disp_m"]) * 1e3, lw=0.6, label="error")
    ax[1].set_ylabel("table [mm]")
    ax[1].set_xlabel("t [s]")
    ax[1].legend(loc="upper right", fontsize=8)
    fig.suptitle("tracking")
    fig.tight_layout()
    files.append(out_dir / "tracking.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    ok = np.isfinite(fa["disp_m"]) & np.isfinite(st["force_meas_n"])
    x_m = fa["disp_m"][ok] * 1e3
    x_r = st["disp_m"][ok] * disp_scale * 1e3
    f_m = st["force_meas_n"][ok] / 1e3
    f_c = st["force_corr_n"][ok] / 1e3
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    for a, (xx, ff, title) in zip(ax, ((x_m, f_m, "f_m vs x_m (true)"),
                                       (x_r, f_m, "f_m vs x_r (uncorrected)"),
                                       (x_r, f_c, "f~_m vs x_r (corrected)")), strict=True):
        a.plot(xx, ff, lw=0.5)
        area = loop_area(xx * 1e-3, ff * 1e3) if len(xx) > 3 else 0.0
        a.set_title(f"{title}\nloop area {area:+.1f} J")
        a.set_xlabel("deformation [mm]")
        a.grid(alpha=0.3)
    ax[0].set_ylabel("specimen force [kN]")
    fig.tight_layout()
    files.append(out_dir / "hysteresis.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for key, label in (("rtt_actuator_ns", "actuator"), ("rtt_table_ns", "table")):
        r = st[key]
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
