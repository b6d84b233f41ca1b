"""Ground-motion processing, legacy vs baseline: the figures of docs/ground_motion.md.

    RTHS_RECORDS=/work/shared/ground_motions .venv/bin/python -m bench.ground_processing [--runs]

Per record (El Centro 20 %, JMA Kobe 7 %, JR Takatori 10 %) at the config's step (2 ms):
NRMS of the model's input against the scaled, resampled record, the table's ground z during
the lead-in, its peak, its value at the record's end and at the run's end, and the NRMS of
z's second difference against z''. ``--runs`` adds, per record, the default config's
``rths simulate`` and in-process RTHS (``rths.inprocess``): peak drift, table peak y_d and
y_d during the lead-in.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from rths.inprocess import run_inprocess
from rths.simulation import simulate
from rths_core.config import load_config
from rths_core.ground.named import load_record
from rths_master.ground import prepare_ground_motion

CASES = [("elcentro", 0.2), ("kobe", 0.07), ("takatori", 0.1)]


def _nrms(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((x - ref) ** 2) / np.mean(ref**2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", action="store_true", help="also simulate and run in-process")
    args = ap.parse_args()
    records = os.environ.get("RTHS_RECORDS", "")
    for record, scale in CASES:
        for proc in ("legacy", "baseline"):
            cfg = load_config(None, [f"ground_motion.record={record!r}",
                                     f"ground_motion.scale={scale}",
                                     f"ground_motion.processing={proc!r}"])
            dt = cfg.run.dt_s
            ag, vg, zg = prepare_ground_motion(cfg)
            rec = np.asarray(load_record(record, records or None).scaled(scale)
                             .resampled(dt).accel_mps2)
            n0 = int(round(cfg.ground_motion.pad_s / dt))
            cons = _nrms(np.diff(zg, 2) / dt**2, ag[1:-1])
            print(f"{record} {scale:g} {proc:8s} steps {len(ag) - 1}: "
                  f"NRMS {_nrms(ag[n0:n0 + rec.size], rec) * 100:.4f} %, "
                  f"lead-in max|z| {np.max(np.abs(zg[:n0])) * 1e3:.3f} mm, "
                  f"max|z| {np.max(np.abs(zg)) * 1e3:.1f} mm, "
                  f"z(T) {zg[n0 + rec.size - 1] * 1e3:.2f} mm, "
                  f"end z {zg[-1]:.1e} m z' {vg[-1]:.1e} m/s, z'' NRMS {cons * 100:.3f} %")
            if not args.runs:
                continue
            for name, fn in (("simulate", simulate), ("rths-inproc", run_inprocess)):
                s, r = fn(cfg)
                yd = r["y_d"]
                print(f"    {name:11s} {s['status']}: peak drift {s['peak_drift_m'] * 1e3:.2f} mm,"
                      f" table peak |y_d| {np.max(np.abs(yd)) * 1e3:.2f} mm,"
                      f" lead-in max|y_d| {np.max(np.abs(yd[:n0])) * 1e3:.3f} mm")


if __name__ == "__main__":
    main()
