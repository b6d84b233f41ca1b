"""A small golden recording (states of a real 4-process afap run, El Centro 20 % + AMD, 1,250
steps) whose replay must reproduce the recorded states bit for bit: any change to the master's
numerics (integrator, coupling, force correction, ground-motion preparation) shows up here.

If such a change is intended, regenerate the file (and say so in the commit):
    rths run --set run.duration_s=2.5 --set ground_motion.pad_s=1.0 --set run.name=golden \\
        --out /tmp/g.mcap --quiet --no-report
then keep only the State messages (see tests/data/README.md).
"""

from pathlib import Path

import numpy as np

from protocol.codec import decode, to_dict
from recordings.mcap_reader import read_messages
from recordings.replay import replay

GOLDEN = Path(__file__).parent / "data" / "golden_states.mcap"


def test_golden_recording_replays_bit_for_bit():
    rep = replay(GOLDEN)
    assert rep.steps == 1250
    assert rep.mismatches == 0, f"first differing step {rep.first_mismatch}"


def test_golden_recording_is_a_real_response():
    x = np.array([to_dict(decode(m.payload))["disp_m"] for m in read_messages(GOLDEN)])
    assert np.abs(x).max() > 1e-4  # the structure moved: the check is not vacuous


def test_a_replay_that_stops_where_the_recording_goes_on_is_a_mismatch(monkeypatch):
    """Replay is a driver's run over the recording's sites: if this code's safety policy
    stops the model where the recorded run went on, the replay says so and fails (the
    unpatched replay above is the canary)."""
    from rths_master.core import StepCore

    check = StepCore.check
    monkeypatch.setattr(StepCore, "check",
                        lambda self: "a limit" if self.k == 400 else check(self))
    rep = replay(GOLDEN)
    assert rep.steps == 400 and rep.mismatches == 1 and rep.first_mismatch == 401
    assert "stopped after step 400 (a limit)" in rep.note and rep.verified
