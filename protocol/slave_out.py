"""Named positions in a slave loop's ``out`` list (the Feedback fields from ``disp_m`` on,
``protocol.messages.FEEDBACK_VALUES`` order) and in a ``Targets`` message's values."""

from __future__ import annotations

from protocol.messages import FEEDBACK_VALUES, TARGET_VALUES

OUT_I = {name: i for i, name in enumerate(FEEDBACK_VALUES)}
DISP = OUT_I["disp_m"]  # measured displacement [m]
VEL = OUT_I["vel_mps"]  # measured velocity [m/s]
ACCEL = OUT_I["accel_mps2"]  # measured acceleration [m/s^2]
FORCE = OUT_I["force_n"]  # measured force [N]
CMD = OUT_I["cmd_m"]  # command sent to the plant [m]
CTRL_P = OUT_I["ctrl_p"]
CTRL_I = OUT_I["ctrl_i"]
CTRL_D = OUT_I["ctrl_d"]
CTRL_FF = OUT_I["ctrl_ff"]
AMD_STROKE = OUT_I["amd_stroke_m"]  # [m]
AMD_VEL = OUT_I["amd_vel_mps"]  # [m/s]
FLAGS = OUT_I["flags"]  # FLAG_* bits (an int)
# a Targets message holds these values per site, in the config's site order
TARGET_VALUES_PER_SITE = len(TARGET_VALUES)


def new_out() -> list:
    """A zeroed ``out`` list: floats, and the int flags last."""
    out: list = [0.0] * len(FEEDBACK_VALUES)
    out[FLAGS] = 0
    return out
