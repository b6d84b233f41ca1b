"""The emulated plants behind a site's inner loop and their specimens: the hydraulic
actuator (FOPDT or the vRTHS benchmark's), the RC column, the shaking table, the AMD; a
servo plant may be a lab controller over UDP instead.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from protocol.udp_frame import parse_udp_address
from rths_core.config.base import NonNeg, Positive, _Frozen


class VrthsPlantConfig(_Frozen):
    """The vRTHS benchmark's plant (``plant_emulators.vrths_plant``): the nominal values, or a
    perturbed plant's a3, b1, b2, ke; its sensors' noise and 18-bit A/D."""

    a3: float = Field(3.3, description="actuator a3 [1/s] (sigma 1.3)")
    b1: NonNeg = Field(425.0, description="servo-valve b1 [1/s] (sigma 3.3)")
    b2: Positive = Field(9.9976e4, description="servo-valve b2 [1/s^2] (sigma 3.3e3)")
    ke_n_per_m: Positive = Field(1.19e6, description="specimen stiffness ke [N/m] (sigma 5e4)")
    noise: bool = Field(True, description="sensor noise 0.002 V RMS (16 um, 2.2 N)")
    quantize: bool = Field(True, description="18-bit A/D and D/A over +-3.8 V")


def _check_tf(num: tuple[float, ...], den: tuple[float, ...]) -> None:
    """tf_num and tf_den: both empty (built-in model) or a proper rational TF."""
    if bool(num) != bool(den):
        raise ValueError("give both tf_num and tf_den (or neither)")
    if den and (den[0] == 0.0 or len(num) > len(den)):
        raise ValueError("tf_den[0] must be non-zero and deg tf_num <= deg tf_den")


class _ServoPlantConfig(_Frozen):
    """What every emulated servo plant accepts besides its built-in model."""

    tf_num: tuple[float, ...] = Field(
        (), description="custom plant N(s), highest power first; () = the built-in model")
    tf_den: tuple[float, ...] = Field(
        (), description="custom plant D(s), highest power first; dead_time_s still applies")
    substeps: int = Field(
        1, ge=1, le=64, description="inner-loop sub-steps per master step (rate substeps/dt); "
        "the reference is interpolated linearly between targets")
    # the plant behind the inner loop: this process's emulator, or a lab controller over UDP
    # (one command and one measurement frame per inner step, docs/udp_frame.md)
    kind: Literal["emulator", "udp"] = Field(
        "emulator", description="emulator: the plant_emulators model in the slave; udp: a lab "
        "controller (or `rths controller-emulator`) at address")
    address: str = Field("", description="udp: the controller's address, udp/HOST:PORT")
    timeout_s: Positive | None = Field(
        None, description="udp: wait for each measurement frame at most this long [s]; "
        "None = half the inner step dt / substeps")
    max_consecutive_misses: int = Field(
        10, ge=1, description="udp: this many inner steps in a row without a valid measurement "
        "(held values) make the slave go safe")
    safe_tolerance_m: Positive = Field(
        5e-5, description="udp: the safe ramp ends once its command is 0 and the measured "
        "displacement is within this of 0 [m] (a few sensor-noise sigma: 10 x 5 um)")
    safe_settle_s: Positive = Field(
        1.0, description="udp: ... or at the latest this long after the command reached 0, the "
        "reading then named in the log (an offset or a broken sensor) [s]")

    @model_validator(mode="after")
    def _tf(self):
        _check_tf(self.tf_num, self.tf_den)
        if self.kind == "udp":
            parse_udp_address(self.address)  # ValueError names the address
        return self


class HydraulicPlantConfig(_ServoPlantConfig):
    """G(s) = alpha e^(-L s) / (T s + 1), or tf_num / tf_den with the same dead time."""
    lag_s: Positive = Field(0.030, description="first-order lag T [s]")
    dead_time_s: NonNeg = Field(0.014, description="dead time L [s]")
    gain: Positive = Field(1.0, description="steady gain alpha [-]")
    stroke_m: Positive = Field(0.05, description="actuator stroke limit [m]")
    # target limits checked by the slave before each step: a target beyond one is refused and
    # held (FLAG_REFUSED + the limit's flag in the feedback); see rths_slave.runtime
    max_velocity_mps: Positive = Field(0.5, description="refuse targets faster than this [m/s]")
    max_step_m: Positive = Field(
        0.005, description="refuse a target this far from the previous one (per-step jump) [m]")
    max_force_n: Positive = Field(
        500_000.0, description="actuator force capacity: a measured force beyond it is flagged "
        "(FLAG_FORCE) [N]")
    noise_std_m: NonNeg = Field(0.0, description="displacement sensor noise [m]")
    quantization_m: NonNeg = Field(0.0, description="ADC step [m]")
    model: Literal["fopdt", "vrths"] = Field(
        "fopdt", description="emulated plant: fopdt = lag_s, dead_time_s, gain (or tf_num / "
        "tf_den) deforming the specimen; vrths = the vRTHS benchmark's actuator coupled to its "
        "linear specimen (plant.vrths; the force is the plant's, the specimen section unused)")
    vrths: VrthsPlantConfig = VrthsPlantConfig()


class RCColumnConfig(_Frozen):
    model: Literal["rc_column", "linear"] = Field(
        "rc_column", description="emulated specimen: degrading RC hysteresis, or linear: "
        "f = k delta + c delta' + m delta'' (stiffness, damping and mass)"
    )
    k0_n_per_m: Positive = Field(12.5e6, description="initial stiffness k [N/m]")
    damping_n_s_per_m: NonNeg = Field(0.0, description="linear specimen: damping c [N s/m]")
    mass_kg: NonNeg = Field(0.0, description="linear specimen: mass m [kg] (its inertia force)")
    force_noise_std_n: NonNeg = Field(0.0, description="load cell noise [N]")

    @model_validator(mode="after")
    def _linear_only(self) -> RCColumnConfig:
        if self.model != "linear" and (self.damping_n_s_per_m or self.mass_kg):
            raise ValueError("damping_n_s_per_m and mass_kg are for model = 'linear' (the RC "
                             "column's damping and mass are in its hysteresis calibration)")
        return self


class TablePlantConfig(_ServoPlantConfig):
    """Y/U = alpha w^2 e^(-L s) / (s^2 + 2 zeta w s + w^2), or tf_num / tf_den."""

    natural_freq_hz: Positive = Field(10.0, description="table servo bandwidth [Hz] (assumed)")
    damping_ratio: float = Field(0.7, gt=0, le=10)
    dead_time_s: NonNeg = Field(0.010, description="[s] (assumed)")
    gain: Positive = 1.0
    stroke_m: Positive = Field(
        0.25, description="table stroke limit [m] (assumed; the paper gives none): El Centro "
        "at 80 % as recorded moves the ground 170 mm")
    # target limits (see HydraulicPlantConfig)
    max_velocity_mps: Positive = Field(1.0, description="refuse targets faster than this [m/s]")
    max_accel_mps2: Positive = Field(
        20.0, description="refuse targets with a larger acceleration [m/s^2]")
    max_step_m: Positive = Field(
        0.01, description="refuse a target this far from the previous one (per-step jump) [m]")
    noise_std_mps2: NonNeg = Field(0.0, description="accelerometer noise [m/s^2]")
    disp_noise_std_m: NonNeg = Field(0.0, description="table displacement sensor noise [m]")
    quantization_m: NonNeg = Field(0.0, description="table displacement ADC step [m]")


class AmdPlantConfig(_Frozen):
    """Table 1 of the paper."""

    moving_mass_kg: Positive = 52.1
    stopper_m: Positive = 0.408
    limit_sensor_m: Positive = 0.395
    max_force_n: Positive = 1500.0
    max_velocity_mps: Positive = 1.5
    drive_n_per_v: Positive = 260.0
    friction_coulomb_n: NonNeg = 10.0
    friction_viscous_n_s_per_m: NonNeg = 20.0
    centering_freq_hz: NonNeg = Field(
        0.3, description="stroke-centering loop of the AMD's own controller [Hz]; 0 = off"
    )
    centering_damping_ratio: NonNeg = 1.0

    @model_validator(mode="after")
    def _limits(self) -> AmdPlantConfig:
        if self.limit_sensor_m >= self.stopper_m:
            raise ValueError("limit_sensor_m must lie inside the stoppers (< stopper_m)")
        return self
