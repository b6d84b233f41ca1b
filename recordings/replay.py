"""Replay a recording: re-run the numerical substructure against the recorded measurements.

The config is read from the recording's metadata and the ground input from its
``ground_motion.npy`` attachment (older recordings: the record is loaded again, from
``records_dir``); for every step the measured force of every site the master used
(``State.force_meas_n``: specimen forces f_m, AMD reactions q_m) is fed to a fresh step core
(``rths_master.core.StepCore.correct_forces``); the replayed states must equal the recorded
ones bit for bit (same code, same inputs, IEEE arithmetic). A mismatch means the recording
and this code disagree (another version, a different config, a corrupted file).
A ``simulate`` recording has no measurements to re-run against: ``verified`` is False and
``note`` says "nothing to verify". A slice (``rths slice``) first runs the steps before its
window from its attached measured forces (``replay_prefix.npy``), then checks the window.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.codec import STATE_I, decode
from recordings.mcap_format import RecordingError
from recordings.mcap_reader import read_messages, read_metadata
from recordings.meta import attached_ground
from recordings.native import require_native
from recordings.slice import attached_prefix
from rths_core.config import validate_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground


@dataclass
class ReplayReport:
    steps: int
    mismatches: int
    first_mismatch: int | None
    max_abs_diff_m: float
    verified: bool = True
    note: str = ""
    first_step: int = 1  # a slice: its first step (the steps before it run from its prefix)


def replay(path: Path, records_dir: str | None = None) -> ReplayReport:


    require_native(path, "replay")
    meta = read_metadata(path)
    if meta.get("run", {}).get("pace") == "simulate":
        return ReplayReport(0, 0, None, 0.0, verified=False,
                            note="a simulate recording (ideal actuators, no measurements): "
                                 "nothing to verify")
    data = json.loads(meta["config"]["json"])
    # a recording made before ground_motion.processing existed used the legacy processing
    data.setdefault("ground_motion", {}).setdefault("processing", "legacy")
    if records_dir:
        data["ground_motion"]["records_dir"] = records_dir
    cfg = validate_config(data, f"{path} (metadata)")
    ground = attached_ground(path)
    ag, zg = ground if ground is not None else prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    i_seq, i_x, i_v, i_a = (STATE_I[k] for k in ("seq", "disp_m", "vel_mps", "accel_mps2"))
    i_f = STATE_I["force_meas_n"]
    mismatches, first, worst, steps = 0, None, 0.0, 0
    integ = core.integ
    prefix = _prefix(path)
    for row in prefix:  # a slice: the steps before its window, from their measured forces
        if core.predict() != int(row[0]):
            raise RecordingError(path, f"replay prefix: step {int(row[0])} out of order")
        core.correct_forces(row[1:].tolist())
    for m in read_messages(path):
        if m.msg_type != "State":
            continue
        st = decode(m.payload)
        seq = core.predict()
        if seq != st[i_seq]:
            raise RecordingError(path, f"state seq {st[i_seq]} where {seq} was expected "
                                       f"(gap in the recording?)")
        core.correct_forces(st[i_f])
        steps = seq
        x = integ.x.tolist()
        worst = max(worst, float(np.max(np.abs(integ.x - np.asarray(st[i_x])))))
        if x != st[i_x] or integ.v.tolist() != st[i_v] or integ.a.tolist() != st[i_a]:
            mismatches += 1
            if first is None:
                first = seq
    if steps == 0:
        return ReplayReport(0, 0, None, 0.0, verified=False,
                            note="no master state in the recording (a slice without "
                                 "master/state?): nothing to verify")
    return ReplayReport(steps, mismatches, first, worst, first_step=len(prefix) + 1)


def _prefix(path: Path) -> np.ndarray:
    a = attached_prefix(path)
    return np.zeros((0, 1)) if a is None else a
