"""The run summary (the JSON contract scripts rely on) from the master's per-step records."""

from __future__ import annotations

import numpy as np

from rths.config import Config
from rths.metrics import delay_xcorr, tracking_errors

BUDGET_MS = 2.0
# the per-step records (index = seq) every driver keeps and ``build_summary`` reads
REC_KEYS = ("x", "v", "a", "a_abs", "delta_d", "delta_m", "f_m", "f_corr", "y_d", "y_m",
            "a_table_m", "q_d", "q_m", "amd_stroke", "u")


def tracking(desired_m: np.ndarray, measured_m: np.ndarray, dt_s: float) -> dict:
    """J1 [mm], J2, J3 and the cross-correlation delay [s] of measured vs desired."""
    if len(desired_m) < 10 or not np.any(desired_m):
        return {"J1_mm": 0.0, "J2": 0.0, "J3": 0.0, "delay_s": 0.0}
    j = tracking_errors(desired_m, measured_m)
    return {"J1_mm": float(j["J1"] * 1e3), "J2": float(j["J2"]), "J3": float(j["J3"]),
            "delay_s": float(delay_xcorr(desired_m, measured_m, dt_s))}


def latency(rtt_ns: np.ndarray, misses: int, budget_ms: float = BUDGET_MS) -> dict:
    """RTT percentiles over steps where both slaves answered (the step's slower exchange)."""
    ok = (rtt_ns >= 0).all(axis=0)
    r = rtt_ns.max(axis=0)[ok] * 1e-6
    if r.size == 0:
        p = {"rtt_p50_ms": 0.0, "rtt_p99_ms": 0.0, "rtt_p999_ms": 0.0, "rtt_max_ms": 0.0}
    else:
        p = {"rtt_p50_ms": float(np.percentile(r, 50)), "rtt_p99_ms": float(np.percentile(r, 99)),
             "rtt_p999_ms": float(np.percentile(r, 99.9)), "rtt_max_ms": float(r.max())}
    return {"budget_ms": budget_ms, **p, "deadline_misses": int(misses),
            "over_budget": int((r > budget_ms).sum())}


def build_summary(cfg: Config, pace: str, status: str, abort_reason: str | None, steps: int,
                  rec: dict[str, np.ndarray], rtt_ns: np.ndarray | None, misses: int,
                  wall_s: float) -> dict:
    n = steps + 1
    dt = cfg.run.dt_s
    x = rec["x"][:n]
    a_abs = rec["a_abs"][:n]
    s: dict = {
        "status": status,
        "abort_reason": abort_reason,
        "steps": int(steps),
        "dt_s": dt,
        "pace": pace,
        "case": cfg.run.name,
        "record": cfg.ground_motion.record,
        "scale": cfg.ground_motion.scale,
        "amd_control": cfg.amd_control.enabled,
        "force_correction": cfg.force_correction.kind,
        "peak_drift_m": float(np.abs(x).max()) if n else 0.0,
        "peak_abs_floor_accel_mps2": float(np.abs(a_abs).max()) if n else 0.0,
        "peak_specimen_force_n": float(np.abs(rec["f_m"][:n]).max()) if n else 0.0,
        "peak_amd_stroke_m": float(np.abs(rec["amd_stroke"][:n]).max()) if n else 0.0,
        "tracking": {
            "actuator": tracking(rec["delta_d"][1:n], rec["delta_m"][1:n], dt),
            "table": tracking(rec["y_d"][1:n], rec["y_m"][1:n], dt),
        },
        "wall_s": wall_s,
        "realtime_factor": (steps * dt / wall_s) if wall_s > 0 else 0.0,
    }
    if rtt_ns is not None:
        s["latency"] = latency(rtt_ns[:, 1:n], misses)
    return s
