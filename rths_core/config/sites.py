"""The sites of a test (``[sites.<name>]``), one model per kind: an actuator on a story, a
shaking table under a floor with its AMD; each with its setup scales, its controller
(``PidConfig``), its plant and limits. ``check_amd_substep``: the AMD emulator's dt check.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from rths_core.compensator_config import Compensator, TscCompensator, legacy_keys_checked
from rths_core.config.base import NonNeg, Positive, _Frozen
from rths_core.config.errors import ConfigError
from rths_core.config.plants import (
    AmdPlantConfig,
    HydraulicPlantConfig,
    RCColumnConfig,
    TablePlantConfig,
)


class PidConfig(_Frozen):
    """u = P (e + 1/Ti int e dt + Td de/dt) + feed-forward, e = r_hat - y_m."""

    enabled: bool = True
    p_gain: NonNeg = Field(1.93, description="P = 0.9 T / L")
    ti_s: Positive = Field(0.047, description="integral time L / 0.3 [s]")
    td_s: NonNeg = Field(0.0, description="derivative time [s]")
    derivative_filter_s: NonNeg = Field(0.002, description="first-order filter on D [s]")
    output_limit_m: Positive = Field(0.05, description="anti-windup clamp on the command [m]")
    compensator: Compensator = Field(
        TscCompensator(), description="the reference compensator, by kind: tsc = PID on TSC(r) "
        "- y_m; ats = u = ATS(r) (+ PID on r - y_m if enabled); ats_filtered = the ATS fitted on "
        "low-passed signals; lead_pi = PI(Gt r - y_m), the vRTHS sample controller (PI = p_gain, "
        "ti_s); model_ff = sum c_i r^(i) + PI(r - y_m) (rths_core.compensator_config)")

    @model_validator(mode="before")
    @classmethod
    def _flat_keys(cls, data: Any) -> Any:
        return legacy_keys_checked(data)  # upgrade_legacy moved those of the controller's kind


class ActuatorSite(_Frozen):
    """A hydraulic actuator that deforms a specimen standing in for one story of the model.

    Setup (Fig. 4 of the paper): specimen deformation delta = disp_scale * d_s with d_s the
    drift of story ``story`` (x_s - x_{s-1}, x_0 = 0); the story's restoring force on the model
    is force_scale * f~_m (f~_m: the measured force after the force correction)."""

    kind: Literal["actuator"] = "actuator"
    story: int = Field(1, ge=1, description="story of the model the specimen stands in (1-based)")
    disp_scale: Positive = Field(0.5, description="specimen deformation per story drift [-]")
    force_scale: Positive = Field(4.0, description="story restoring force per specimen force [-]")
    controller: PidConfig = PidConfig()
    plant: HydraulicPlantConfig = HydraulicPlantConfig()
    specimen: RCColumnConfig = RCColumnConfig()


ActuatorSlaveConfig = ActuatorSite  # the name before sites (one actuator)


class TableSite(_Frozen):
    """A shaking table that reproduces the absolute motion of one floor, carrying an AMD.

    Setup: table target y = x_f + z (floor ``floor``), its acceleration x''_f + z''; the AMD
    command is the desired reaction q_d = u / amd_force_scale with u = -G x'_f (``amd_control``);
    the measured reaction q_m acts on floor f of the model as amd_force_scale * q_m."""

    kind: Literal["table"] = "table"
    floor: int = Field(1, ge=1, description="floor (model DOF, 1-based) the table reproduces")
    amd_force_scale: Positive = Field(
        20.0, description="force on the model per newton of physical AMD reaction [-]")
    # P and tau from `rths delay --slave table`: about 11 ms left at 2 Hz, like the actuator
    controller: PidConfig = PidConfig(p_gain=1.5, ti_s=0.05, output_limit_m=0.15,
                                      compensator=TscCompensator(tau_s=0.012))
    plant: TablePlantConfig = TablePlantConfig()
    amd: AmdPlantConfig = AmdPlantConfig()


TableSlaveConfig = TableSite  # the name before sites (one table)
SiteConfig = Annotated[ActuatorSite | TableSite, Field(discriminator="kind")]
SITE_KINDS = ("actuator", "table")
RESERVED_NODE_NAMES = ("master", "recorder", "slaves", "console")  # console: rths console


def check_amd_substep(name: str, site: TableSite, dt_s: float) -> None:
    """The emulated AMD integrates its stopper contact at dt_s / (plant.substeps * n_sub): a
    step too long for it is a ``ConfigError`` that says what to change (it was a traceback in
    the table slave). Checked where the emulator is built (``rths run``'s preflight, the table
    loop), not in every config: an actuator-only use of a long dt stays valid."""
    from plant_emulators.amd import _MAX_DAMP_H, _MAX_OMEGA_H, ActiveMassDamperParams

    p = ActiveMassDamperParams()
    m = site.amd.moving_mass_kg
    h_max = min(_MAX_OMEGA_H / math.sqrt(p.stopper_stiffness_n_per_m / m),
                _MAX_DAMP_H * m / p.stopper_damping_n_s_per_m)  # [s]
    n = site.plant.substeps * p.n_sub
    if dt_s / n <= h_max:
        return
    need = math.ceil(dt_s / (h_max * p.n_sub))
    fix = (f"set sites.{name}.plant.substeps >= {need}" if need <= 64 else
           f"run.dt_s <= {64 * p.n_sub * h_max:.3g} s with sites.{name}.plant.substeps = 64")
    raise ConfigError(f"run.dt_s = {dt_s:g} s is too long for the emulated AMD of site "
                      f"{name!r}: its stopper contact needs a sub-step dt_s / (plant.substeps x "
                      f"{p.n_sub}) <= {h_max * 1e3:.3g} ms, got {dt_s / n * 1e3:.3g} ms; {fix}")
