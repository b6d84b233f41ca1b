"""What the master does with the sites' feedback: the AMD's velocity feedback u = -G x'
(``[amd_control]``) and the correction of the measured force (``[force_correction]``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rths_core.config.base import NonNeg, Positive, _Frozen


class AmdControlConfig(_Frozen):
    enabled: bool = Field(True, description="velocity feedback u = -G x' through the AMD")
    gain_n_s_per_m: NonNeg = Field(120_000.0, description="G [N s/m], on the model")
    abort_on_limit_sensor: bool = Field(
        False, description="abort the test when the AMD limit sensor cuts the motor; else go on "
        "with the motor off (the device protects itself) and report it")


class ForceCorrectionConfig(_Frozen):
    kind: Literal["none", "hpf", "phase_lead"] = Field(
        "hpf", description="correction of the measured force: none, the paper's HPF, or a "
        "DC-preserving lead-lag (1 + a tau s) / (1 + tau s)")
    cutoff_hz: Positive = Field(0.2, description="HPF(s) = s / (s + 2 pi f_c) corner [Hz]")
    lead_s: Positive = Field(
        0.008, description="phase_lead: low-frequency time lead (a - 1) tau [s]")
    lead_ratio: float = Field(
        4.0, gt=1.0, description="phase_lead: a = zero/pole time-constant ratio (HF gain) [-]")
