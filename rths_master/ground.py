"""Ground input of a run: the record, scaled, processed at the step dt, with lead-in and tail."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rths_core.config import Config
from rths_core.ground.checks import check_processed
from rths_core.ground.named import load_record
from rths_core.ground.processing import ground_kinematics


def records_dir(cfg: Config) -> Path | None:
    d = cfg.ground_motion.records_dir or os.environ.get("RTHS_RECORDS", "")
    return Path(d) if d else None


def prepare_ground_motion(cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground acceleration z'' [m/s^2], velocity z' [m/s] and displacement z [m] at k dt.

    Sample 0 is the start of the lead-in (``ground_motion.pad_s`` before the record, ground
    at rest). The run ends ``run.tail_s`` after the record (``baseline``: at least
    ``ground_motion.return_s``, so the ground is back at rest), or at ``run.duration_s`` if
    that is set; past the processed samples z is held, z' = z'' = 0. The processed peak
    acceleration and velocity must be within 10 % of the record's (``check_processed``; not
    for ``legacy``, which high-passes the record on purpose).
    """
    gmc = cfg.ground_motion
    gm = load_record(gmc.record, records_dir(cfg)).scaled(gmc.scale)
    dt = cfg.run.dt_s
    kin = ground_kinematics(gm, dt, gmc.processing, taper_s=gmc.taper_s, pad_s=gmc.pad_s,
                            return_s=gmc.return_s, highpass_hz=gmc.highpass_hz)
    if gmc.processing != "legacy":  # (legacy high-passes the record on purpose)
        check_processed(gm, kin)  # peak a and v within 10 % of the record's, or a clear stop
    tail_s = cfg.run.tail_s
    if gmc.processing == "baseline":
        tail_s = max(tail_s, gmc.return_s)
    # keep the lead-in whole and the tail of the processed samples (legacy: its zero pad,
    # where the high-pass correction still moves z; baseline: the return to rest)
    t = kin.time_s
    keep = t <= gm.duration_s + tail_s + 1e-9
    ag = np.asarray(kin.accel_mps2, dtype=float)[keep]
    vg = np.asarray(kin.vel_mps, dtype=float)[keep]
    zg = np.asarray(kin.disp_m, dtype=float)[keep]
    n_tail = int(round((gm.duration_s + tail_s - t[keep][-1]) / dt))
    if n_tail > 0:
        ag = np.concatenate([ag, np.zeros(n_tail)])
        vg = np.concatenate([vg, np.zeros(n_tail)])
        zg = np.concatenate([zg, np.full(n_tail, zg[-1])])
    if cfg.run.duration_s > 0:
        n = int(round(cfg.run.duration_s / dt)) + 1
        if n < len(ag):
            ag, vg, zg = ag[:n], vg[:n], zg[:n]
        else:
            ag = np.concatenate([ag, np.zeros(n - len(ag))])
            vg = np.concatenate([vg, np.zeros(n - len(vg))])
            zg = np.concatenate([zg, np.full(n - len(zg), zg[-1])])
    return ag, vg, zg


def prepare_ground(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Ground acceleration z'' [m/s^2] and displacement z [m] at k dt, k = 0..n.

    See :func:`prepare_ground_motion` (which also gives the velocity).
    """
    ag, _, zg = prepare_ground_motion(cfg)
    return ag, zg
