"""Replay a recording: re-run the numerical substructure against the recorded measurements.

The config is read from the recording's metadata and the ground input from its
``ground_motion.npy`` attachment (older recordings: the record is loaded again, from
``records_dir``); the one driver (``rths_master.driver``) steps a fresh step core over the
recording's sites (``RecordedSites``): every step's measured response is the force of every
site the master used (``State.force_meas_n``: specimen forces f_m, AMD reactions q_m), held
feedback included (the core's correct holds nothing: every row is the one used); the
replayed states must equal the recorded
ones bit for bit (same code, same inputs, IEEE arithmetic). A mismatch means the recording
and this code disagree (another version, a different config, a corrupted file).
A ``simulate`` recording has no measurements to re-run against: ``verified`` is False and
``note`` says "nothing to verify". A slice (``rths slice``) first runs the steps before its
window from its attached measured forces (``replay_prefix.npy``), then checks the window.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.codec import STATE_I, decode
from protocol.messages import FEEDBACK_VALUES
from recordings.mcap_format import RecordingError
from recordings.mcap_reader import read_messages, read_metadata
from recordings.meta import attached_ground
from recordings.native import require_native
from recordings.slice import attached_prefix
from rths_core.config import validate_config
from rths_master.core import N_FB, StepCore
from rths_master.driver import Driver, FreeRun
from rths_master.ground import prepare_ground

_SEQ, _X, _V, _A, _FM = (STATE_I[k] for k in ("seq", "disp_m", "vel_mps", "accel_mps2",
                                               "force_meas_n"))
_F = FEEDBACK_VALUES.index("force_n")


@dataclass
class ReplayReport:
    steps: int
    mismatches: int
    first_mismatch: int | None
    max_abs_diff_m: float
    verified: bool = True
    note: str = ""
    first_step: int = 1  # a slice: its first step (the steps before it run from its prefix)


class RecordedSites:
    """A recording's sites, replayed (a ``rths_master.site.Sites`` for the one driver): step
    seq's measured response is the force per site the master used then (``State.
    force_meas_n``; a slice's steps before its window from its ``replay_prefix.npy``), and
    once the core corrected it, its states are compared with the recorded ones. The input's
    end ends the run (``finish``: the driver's)."""

    def __init__(self, path: Path, core: StepCore, prefix: np.ndarray,
                 finish: Callable[[], None]) -> None:
        self.path = path
        self.integ = core.integ
        self.prefix = prefix
        self.finish = finish
        self.states = (decode(m.payload) for m in read_messages(path) if m.msg_type == "State")
        self.rows = [[0.0] * (N_FB - 1) + [0] for _ in range(core.n_sites)]
        self.j = 0  # the prefix rows taken
        self.expect: list | None = None  # the State of the step in progress (None: prefix)
        self.mismatches, self.first, self.worst, self.steps = 0, None, 0.0, 0
        self.next = self._read()

    def _read(self) -> tuple[int, list, list | None] | None:
        """The next step's (seq, forces, State or None for a prefix row), None at the end."""
        if self.j < len(self.prefix):
            row = self.prefix[self.j]
            self.j += 1
            return int(row[0]), row[1:].tolist(), None
        st = next(self.states, None)
        return None if st is None else (st[_SEQ], st[_FM], st)

    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        want, forces, st = self.next
        if want != seq:
            raise RecordingError(self.path, (f"replay prefix: step {want} out of order"
                                             if st is None else
                                             f"state seq {want} where {seq} was expected "
                                             "(gap in the recording?)"))
        for row, f in zip(self.rows, forces, strict=True):
            row[_F] = f
        self.expect = st
        return 0

    def get_daq_response(self, seq: int) -> tuple[list, None]:
        return self.rows, None

    def after_step(self, seq: int) -> None:
        st = self.expect
        if st is not None:
            integ = self.integ
            self.steps = seq
            self.worst = max(self.worst, float(np.max(np.abs(integ.x - np.asarray(st[_X])))))
            if integ.x.tolist() != st[_X] or integ.v.tolist() != st[_V] \
                    or integ.a.tolist() != st[_A]:
                self.mismatches += 1
                if self.first is None:
                    self.first = seq
        self.next = self._read()
        if self.next is None:
            self.finish()

    def check(self) -> str | None:
        return None

    def wake(self) -> None:
        pass


def replay(path: Path, records_dir: str | None = None) -> ReplayReport:
    """Re-run ``path``'s model on its recorded measured forces (the one driver over
    ``RecordedSites``) and compare every state with the recorded one."""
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
    # the replay re-runs the model only: the integrity monitors judge measured responses,
    # which it does not have (its rows carry the forces alone)
    data.setdefault("acceptance", {})["enabled"] = False
    cfg = validate_config(data, f"{path} (metadata)")
    ground = attached_ground(path)
    ag, zg = ground if ground is not None else prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    driver = Driver(core)
    prefix = _prefix(path)
    sites = RecordedSites(path, core, prefix, driver.finish)
    if sites.next is None:
        return _nothing()
    reason = driver.run(sites, FreeRun())
    if sites.steps == 0:
        return _nothing()
    rep = ReplayReport(sites.steps, sites.mismatches, sites.first, sites.worst,
                       first_step=len(prefix) + 1)
    if reason is not None and sites.next is not None:  # this code stopped where it did not
        rep.mismatches += 1
        rep.first_mismatch = rep.first_mismatch or sites.steps + 1
        rep.note = (f"the replayed model stopped after step {sites.steps} ({reason}); the "
                    "recording goes on")
    return rep


def _nothing() -> ReplayReport:
    return ReplayReport(0, 0, None, 0.0, verified=False,
                        note="no master state in the recording (a slice without "
                             "master/state?): nothing to verify")


def _prefix(path: Path) -> np.ndarray:
    a = attached_prefix(path)
    return np.zeros((0, 1)) if a is None else a
