"""The check before a run that the processed ground motion is still the record (its peak
acceleration and velocity); pure numerics.
"""

from __future__ import annotations

import numpy as np

from rths_core.ground.kinematics import GroundKinematics, cumulative_trapezoid
from rths_core.ground.record import GroundMotion, RecordError

__all__ = ["GroundCheckError", "check_processed"]


class GroundCheckError(RecordError):
    """The processed ground motion is not the record (peak acceleration or velocity)."""


def check_processed(gm: GroundMotion, kin: GroundKinematics, tolerance: float = 0.10) -> None:
    """Stop before a run whose processed input is not the record: the peak |a| and the peak
    |v| (v the trapezoidal integral of the record, from rest) of ``kin`` must be within
    ``tolerance`` (relative, 10 %: a deliberate 1 s taper of El Centro moves its peak velocity
    by 5.8 %; the return in two steps that made a 6.45e6 m/s^2 pulse is far beyond) of the
    record's; the message says by how much and where to look (``ground_motion.return_s``,
    ``taper_s``, ``highpass_hz``)."""
    rec_v = cumulative_trapezoid(np.asarray(gm.accel_mps2, float), dx=gm.dt_s, initial=0.0)
    pairs = (("peak acceleration", gm.pga_mps2, float(np.max(np.abs(kin.accel_mps2))),
              "m/s2"),
             ("peak velocity", float(np.max(np.abs(rec_v))),
              float(np.max(np.abs(kin.vel_mps))), "m/s"))
    for what, rec, got, unit in pairs:
        if rec > 0 and abs(got - rec) > tolerance * rec:
            raise GroundCheckError(
                f"{gm.name}: the processed ground motion's {what} is {got:.4g} {unit}, the "
                f"record's {rec:.4g} {unit} ({100 * (got / rec - 1):+.1f} %, more than "
                f"{100 * tolerance:g} %): the processing changed the input (a short "
                f"ground_motion.return_s or taper_s, or the legacy high-pass); the test "
                f"would not be of this record")
