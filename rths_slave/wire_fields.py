"""Where the slave supervisor finds each field in a decoded message (``protocol.codec.decode``
gives a message as a list in its model's field order): the type ids of Target, Targets,
Control and Feedback, the positions of their fields, and the values per site of a Targets
(disp_m, vel_mps, accel_mps2, force_n). Computed once, at import, from the message models.
"""

from __future__ import annotations

from protocol.codec import CONTROL_I, TARGET_I, TARGETS_I
from protocol.messages import Control, Feedback, Target, Targets
from protocol.slave_out import TARGET_VALUES_PER_SITE

__all__ = [
    "CID",
    "FB",
    "FB_EXEC_D",
    "FB_EXEC_F",
    "FB_FIELD",
    "FB_RX",
    "FB_SEQ",
    "FB_TX",
    "FB_VALUES",
    "FB_VALUES_END",
    "I_CMD",
    "I_CNONCE",
    "I_CSEQ",
    "I_D",
    "I_NONCE",
    "I_REASON",
    "I_SEQ",
    "I_TS_NONCE",
    "I_VALUES",
    "PER_SITE",
    "TID",
    "TSID",
]

TID = Target.TYPE_ID
TSID = Targets.TYPE_ID
CID = Control.TYPE_ID
FB = Feedback.TYPE_ID
I_SEQ = TARGET_I["seq"]
I_D = TARGET_I["disp_m"]  # then vel_mps, accel_mps2, force_n, in that order
I_VALUES = TARGETS_I["values"]
I_NONCE = TARGET_I["nonce"]  # a Target's nonce
I_TS_NONCE = TARGETS_I["nonce"]  # a Targets' nonce
I_CNONCE = CONTROL_I["nonce"]
I_CMD = CONTROL_I["command"]
I_REASON = CONTROL_I["reason"]
I_CSEQ = CONTROL_I["seq"]
FB_FIELD = {name: i for i, name in enumerate(Feedback.model_fields)}  # in an encoded list
FB_SEQ = FB_FIELD["seq"]
FB_RX = FB_FIELD["t_rx_ns"]
FB_TX = FB_FIELD["t_tx_ns"]
FB_VALUES = FB_FIELD["disp_m"]  # then the loop's out, in order, to flags
FB_VALUES_END = FB_FIELD["flags"] + 1
FB_EXEC_D = FB_FIELD["exec_disp_m"]
FB_EXEC_F = FB_FIELD["exec_force_n"]
PER_SITE = TARGET_VALUES_PER_SITE
