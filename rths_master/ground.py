"""Ground input of a run: the record, scaled, baseline-corrected, at the step dt, with tail."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rths.config import Config
from rths.ground_motion import ground_kinematics, load_record


def records_dir(cfg: Config) -> Path | None:
    d = cfg.ground_motion.records_dir or os.environ.get("RTHS_RECORDS", "")
    return Path(d) if d else None


def prepare_ground(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Ground acceleration z'' [m/s^2] and displacement z [m] at k dt, k = 0..n."""
    gm = load_record(cfg.ground_motion.record, records_dir(cfg)).scaled(cfg.ground_motion.scale)
    dt = cfg.run.dt_s
    kin = ground_kinematics(gm, dt, highpass_hz=cfg.ground_motion.highpass_hz,
                            pad_s=cfg.ground_motion.pad_s)
    # the kinematics are zero-padded before and after so that the table starts and ends at
    # rest; keep the lead-in whole (the baseline correction ramps z slowly from 0 there) and
    # the configured tail of the padding
    t = kin.time_s
    keep = t <= gm.duration_s + cfg.run.tail_s + 1e-9
    ag = np.asarray(kin.accel_mps2, dtype=float)[keep]
    zg = np.asarray(kin.disp_m, dtype=float)[keep]
    n_tail = int(round((gm.duration_s + cfg.run.tail_s - t[keep][-1]) / dt))
    if n_tail > 0:
        ag = np.concatenate([ag, np.zeros(n_tail)])
        zg = np.concatenate([zg, np.full(n_tail, zg[-1])])
    if cfg.run.duration_s > 0:
        n = int(round(cfg.run.duration_s / dt)) + 1
        if n < len(ag):
            ag, zg = ag[:n], zg[:n]
        else:
            ag = np.concatenate([ag, np.zeros(n - len(ag))])
            zg = np.concatenate([zg, np.full(n - len(zg), zg[-1])])
    return ag, zg
