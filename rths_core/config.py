"""Run configuration: frozen, validated data loaded from TOML (or JSON) and passed explicitly.

Every field carries its unit in its name or in its description. ``load_config`` reads a file,
applies ``--set dotted.key=value`` overrides and validates once; errors name the file and the
field. ``config_hash`` fingerprints what every node must agree on (the handshake compares it).
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from protocol.udp_frame import parse_udp_address
from rths_core.acceptance import AcceptanceConfig
from rths_core.compensator_config import (
    Compensator,
    TscCompensator,
    legacy_keys_checked,
    upgrade_controller,
)
from rths_core.site_kinds import SPECS as SITE_KIND_SPECS
from rths_core.site_kinds import spec as site_kind_spec

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Frozen(BaseModel):
    # allow_inf_nan=False: every float field (tuples included) must be finite; an inf mass or
    # timeout once hung the master while the table held its position (issue 7)
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class RunConfig(_Frozen):
    name: str = Field("rths", description="run name; used in key expressions and file names")
    pace: Literal["afap", "realtime"] = Field(
        "afap", description="afap: lockstep, deterministic; realtime: absolute clock t0 + k*dt"
    )
    dt_s: float = Field(0.002, ge=1e-6, le=1.0,
                        description="integration and communication step [s], 1 us .. 1 s")
    duration_s: NonNeg = Field(0.0, description="simulated duration [s] from the start of the "
                               "lead-in (ground_motion.pad_s at rest before the record: 20 s "
                               "with the default 5 s lead-in is 15 s of the record); 0 = the "
                               "whole record + tail")
    tail_s: NonNeg = Field(2.0, description="free vibration after the record ends [s]")
    seed: int = Field(0, description="seed for sensor noise")
    out_dir: str = Field("runs", description="folder for recordings and summaries")

    @field_validator("name")
    @classmethod
    def _key_safe(cls, v: str) -> str:
        bad = set(v) & set("/*$#?@ \t")
        if not v or bad:
            raise ValueError(f"must be non-empty and free of {sorted(bad) or 'key characters'}")
        return v


MIN_RETURN_S = 1.0  # ground_motion.return_s minimum [s]
MIN_TAPER_S = 0.1  # ground_motion.taper_s minimum when not 0 [s]


class GroundMotionConfig(_Frozen):
    record: str = Field("elcentro", description="built-in name, file path, or name in records_dir")
    scale: float = Field(0.2, gt=0, le=10.0,
                         description="amplitude scale factor on the acceleration [-], <= 10")
    records_dir: str = Field("", description="where named records are looked up (or RTHS_RECORDS)")
    processing: Literal["baseline", "legacy", "none"] = Field(
        "baseline", description="baseline: the record as recorded (zero-line offset removed, "
        "ground at rest before it, return to rest after it); legacy: the first processing "
        "(detrend, taper, zero-phase high-pass), kept to reproduce earlier runs; none: the "
        "samples as given (resampled linearly), for records that start and end at rest")
    taper_s: NonNeg | None = Field(
        None, description="half-cosine taper at each end of the record [s]; unset = 0 for "
        "baseline, 1 for legacy")
    return_s: Positive = Field(
        5.0, description="baseline: the ground returns to rest within return_s after the "
        "record; the run's tail lasts at least this long [s]")
    highpass_hz: Positive = Field(
        0.1, description="legacy: baseline-correction high-pass corner [Hz]")
    pad_s: Positive = Field(
        5.0, description="lead-in at rest before the record (legacy: also the zero padding of "
        "the high-pass filter) [s]")

    @model_validator(mode="after")
    def _windows(self) -> GroundMotionConfig:
        # the return to rest over P moves the record's end displacement d back with an
        # acceleration ~ 2 pi d / P^2: at P = 0.49 ms it was a 6.45e6 m/s^2 pulse, blamed on the
        # specimen as an unstable test; a structure's periods are ~0.05..5 s
        if self.return_s < MIN_RETURN_S:
            raise ValueError(f"return_s = {self.return_s:g} s: the ground's return to rest needs "
                             f"at least {MIN_RETURN_S:g} s (over P it takes an acceleration ~ "
                             f"2 pi d / P^2 to bring the record's end displacement d back; a "
                             f"shorter window is a pulse that shakes the structure)")
        if self.taper_s is not None and 0 < self.taper_s < MIN_TAPER_S:
            raise ValueError(f"taper_s = {self.taper_s:g} s: a taper is 0 (none) or at least "
                             f"{MIN_TAPER_S:g} s (a shorter half-cosine is a step in the record's "
                             f"first and last samples, not a taper)")
        return self


class _FrozenFinite(_Frozen):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class DampingConfig(_FrozenFinite):
    """Damping of a shear building: story dampers, Rayleigh C = a0 M + a1 K, or modal."""

    kind: Literal["story", "rayleigh", "modal"] = "rayleigh"
    story_damping_n_s_per_m: tuple[NonNeg, ...] = Field(
        (), description="story: one damper per story [N s/m]")
    ratios: tuple[NonNeg, ...] = Field(
        (0.05, 0.05), description="rayleigh: ratios at the two modes; modal: one per mode (or "
        "one for all) [-]")
    modes: tuple[int, int] = Field((1, 2), description="rayleigh: the two modes (1-based)")


class SpringConfig(_FrozenFinite):
    """Numerical story spring for a story that is not tested; k0 = the story's stiffness."""

    kind: Literal["linear", "bilinear", "bouc_wen"] = "bilinear"
    fy_n: Positive | None = Field(None, description="bilinear, bouc_wen: yield force [N]")
    post_yield_ratio: float = Field(0.0, ge=0, lt=1, description="post-yield / initial stiffness")
    n: Positive = Field(2.0, description="bouc_wen: transition exponent [-]")
    beta: float = Field(0.5, description="bouc_wen: beta [-]")
    gamma: float = Field(0.5, description="bouc_wen: gamma [-]")

    @model_validator(mode="after")
    def _fy(self) -> SpringConfig:
        if self.kind != "linear" and self.fy_n is None:
            raise ValueError(f"{self.kind} spring needs fy_n")
        if self.kind == "bouc_wen" and not (self.beta + self.gamma > 0
                                            and self.gamma - self.beta <= 1):
            raise ValueError("bouc_wen needs beta + gamma > 0 and gamma - beta <= 1")
        return self


class PartitionConfig(_FrozenFinite):
    """The part of the model a site's specimen stands in for (substructuring as data): the
    site acts along b (a story's drift operator, or weights on DOFs) and the numerical model
    keeps M - mass b b^T, C - damping b b^T, K - stiffness b b^T; the ground loads the full M.
    vRTHS benchmark: dofs = [1], mass 29.13 kg, damping 114.2 N s/m, stiffness 1.19e6 N/m."""

    story: int = Field(0, ge=0, description="sdof / shear_building shorthand: the 1-based story "
                       "whose drift the specimen follows (0 = give dofs)")
    dofs: tuple[Annotated[int, Field(ge=1)], ...] = Field(
        (), description="the 1-based DOFs the site acts on (any model)")
    weights: tuple[float, ...] = Field(
        (), description="entries of b on dofs (default 1 each; a story between DOFs i < j: "
        "[-1, 1])")
    mass_kg: NonNeg = Field(0.0, description="experimental mass me taken out of M [kg]")
    damping_n_s_per_m: NonNeg = Field(0.0, description="experimental damping ce [N s/m]")
    stiffness_n_per_m: NonNeg = Field(0.0, description="experimental stiffness ke [N/m]")

    @model_validator(mode="after")
    def _one_form(self) -> PartitionConfig:
        if bool(self.story) == bool(self.dofs):
            raise ValueError("give story (a shear building's story) or dofs, not both or neither")
        if self.weights and len(self.weights) != len(self.dofs):
            raise ValueError(f"weights: {len(self.weights)} values for {len(self.dofs)} dofs")
        if len(set(self.dofs)) != len(self.dofs):
            raise ValueError(f"dofs {list(self.dofs)} repeat a DOF")
        return self


class OpenSeesConfig(_FrozenFinite):
    """An OpenSeesPy script as the numerical substructure (``rths_core.opensees_model``; see
    docs/opensees.md): the master integrates the DOFs named here, OpenSees returns the
    restoring force at them for imposed displacements (static condensation of the rest)."""

    script: str = Field("", description="OpenSeesPy script that builds the model with ops.* "
                        "(path relative to the config file); no specimen in it")
    dofs: tuple[tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]], ...] = Field(
        (), description="the model's DOFs, [node tag, 1-based DOF] each (model DOF i = entry i, "
        "as model.partitions.<site>.dofs counts them); each carries mass, all other DOFs none")
    tolerance_m: Positive = Field(1e-12, description="Newton's test on the displacement "
                                  "increment of the condensed DOFs [m]")
    max_iterations: int = Field(50, ge=1, description="Newton iterations per step at most")


class ModelConfig(_FrozenFinite):
    """Numerical model M x'' + C x' + R(x) = -M iota z'' + F: an SDOF (Table 3 of the paper), an
    N-story shear building, M, C, K from a file (.npz / .json / .toml) or an OpenSeesPy script."""

    kind: Literal["sdof", "shear_building", "matrices", "opensees"] = "sdof"
    mass_kg: Positive = Field(160_000.0, description="sdof: floor mass [kg]")
    stiffness_n_per_m: Positive = Field(
        25_000_000.0, description="sdof: initial story stiffness K = 2k [N/m]")
    damping_n_s_per_m: NonNeg = Field(200_000.0, description="sdof: damping [N s/m]")
    masses_kg: tuple[Positive, ...] = Field(
        (), description="shear_building: floor masses, first floor first [kg]")
    story_stiffness_n_per_m: tuple[Positive, ...] = Field(
        (), description="shear_building: initial story stiffnesses, first story first [N/m]")
    damping: DampingConfig = DampingConfig()
    matrices_file: str = Field("", description="matrices: file with M, C, K (and iota)")
    n_dof: int | None = Field(
        None, ge=1, description="matrices: the DOF count of matrices_file, read from the file "
        "by load_config (validation reads no file); a config built in code may give it, else "
        "the site checks that need it wait for the model's build. Other kinds: their own "
        "count (set, it must agree)")
    integrator: Literal["chen-ricles", "newmark-explicit", "newmark-implicit"] = "chen-ricles"
    story_springs: dict[str, SpringConfig] = Field(
        default_factory=dict, description="nonlinear springs of untested stories, keyed by the "
        "1-based story number as a string (\"2\"); other untested stories are linear")
    ground_influence: tuple[float, ...] = Field(
        (), description="ground influence vector iota, one entry per DOF (default: the file's "
        "iota, or ones)")
    partitions: dict[str, PartitionConfig] = Field(
        default_factory=dict, description="per experimental site (by name): the part of the "
        "model its specimen stands in for, subtracted from the numerical model")
    opensees: OpenSeesConfig = OpenSeesConfig()

    @property
    def n_stories(self) -> int:
        """Stories of an sdof / shear building; 0 for general matrices and OpenSees."""
        return {"sdof": 1, "shear_building": len(self.masses_kg)}.get(self.kind, 0)

    @property
    def own_n_dof(self) -> int | None:
        """The DOFs the model section itself says (sdof, shear building, OpenSees DOFs)."""
        return {"sdof": 1, "shear_building": len(self.masses_kg),
                "opensees": len(self.opensees.dofs)}.get(self.kind)

    @property
    def known_n_dof(self) -> int | None:
        """The DOFs known without reading a file: its own, or ``n_dof`` (matrices, filled by
        load_config); None for matrices whose file was not read."""
        own = self.own_n_dof
        return own if own is not None else self.n_dof

    @model_validator(mode="after")
    def _consistent(self) -> ModelConfig:
        if self.kind == "shear_building":
            n = len(self.masses_kg)
            if n == 0 or n != len(self.story_stiffness_n_per_m):
                raise ValueError(f"shear_building needs masses_kg and story_stiffness_n_per_m of "
                                 f"equal length >= 1 (got {n} and "
                                 f"{len(self.story_stiffness_n_per_m)})")
            d = self.damping
            if d.kind == "story" and len(d.story_damping_n_s_per_m) != n:
                raise ValueError(f"damping.story_damping_n_s_per_m: {n} values needed")
            if d.kind == "rayleigh" and (len(d.ratios) != 2 or d.modes[0] == d.modes[1]
                                         or not all(1 <= m <= n for m in d.modes)):
                raise ValueError(f"rayleigh damping needs 2 ratios and two distinct modes in "
                                 f"1..{n}")
            if d.kind == "modal" and len(d.ratios) not in (1, n):
                raise ValueError(f"modal damping needs 1 or {n} ratios")
        if self.kind == "matrices" and not self.matrices_file:
            raise ValueError("kind = 'matrices' needs matrices_file")
        if self.kind == "opensees":
            _check_opensees(self)
        own = self.own_n_dof
        if own is not None and self.n_dof is not None and self.n_dof != own:
            raise ValueError(f"n_dof = {self.n_dof}: this {self.kind} model has {own} DOF(s)")
        n_dof = self.known_n_dof
        if n_dof is not None and self.ground_influence and len(self.ground_influence) != n_dof:
            raise ValueError(f"ground_influence: {len(self.ground_influence)} values for "
                             f"{n_dof} DOF(s)")
        for name, part in self.partitions.items():
            if part.story and part.story > self.n_stories:
                raise ValueError(f"partitions.{name}.story = {part.story}: the model has "
                                 f"{self.n_stories} stor{'y' if self.n_stories == 1 else 'ies'}"
                                 + (" (general matrices: give dofs)" if not self.n_stories
                                    else ""))
            if n_dof is not None and part.dofs and max(part.dofs) > n_dof:
                raise ValueError(f"partitions.{name}.dofs = {list(part.dofs)}: the model has "
                                 f"{n_dof} DOF(s)")
        for key in self.story_springs:
            if not key.isdigit() or not 1 <= int(key) <= self.n_stories:
                raise ValueError(f"story_springs: {key!r} is not a story number in "
                                 f"1..{self.n_stories}" if self.n_stories else
                                 "story_springs need a model with stories (sdof or "
                                 "shear_building)")
        return self


def _check_opensees(m: ModelConfig) -> None:
    o = m.opensees
    if not o.script or not o.dofs:
        raise ValueError("kind = 'opensees' needs opensees.script and opensees.dofs "
                         "([[node, dof], ...])")
    if len(set(o.dofs)) != len(o.dofs):
        raise ValueError(f"opensees.dofs {[list(d) for d in o.dofs]} repeat a DOF")
    for name, part in m.partitions.items():
        if part.mass_kg or part.damping_n_s_per_m:
            raise ValueError(f"partitions.{name}: an OpenSees model's script leaves the specimen "
                             "out; give only stiffness_n_per_m (the integrator's estimate)")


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


class TimingConfig(_Frozen):
    deadline_fraction: float = Field(
        0.85, gt=0, lt=1, description="realtime: feedback deadline as a fraction of dt after send"
    )
    max_consecutive_misses: int = Field(
        250, ge=1, description="abort after N deadline misses of a site in a row (250: 0.5 s "
        "at 2 ms, measured to ride out a shared 2-core VM's stalls; docs/faults.md)")
    # always "hold" (a missed step holds the last feedback); kept so that the configs stored in
    # older recordings still load (replay, report)
    miss_policy: Literal["hold"] = "hold"
    afap_timeout_s: float = Field(5.0, gt=0, le=3600,
                                  description="afap: a slave silent this long aborts [s]")
    handshake_timeout_s: float = Field(30.0, gt=0, le=3600,
                                       description="wait for all nodes before arming [s]")
    spin_s: NonNeg = Field(0.0002, description="realtime: short spin before each tick [s]")
    combined_targets: bool = Field(
        True, description="send both slaves' targets in one put (rths/<run>/slaves/target) "
        "instead of one put per slave")
    nice: int | None = Field(
        None, ge=-20, le=19, description="optional nice value of the master and slaves' threads "
        "(< 0 needs root); also env RTHS_NICE")
    cpus: list[int] | None = Field(
        None, description="optional CPU affinity of the master and slaves (isolated cores on a "
        "lab machine); also env RTHS_CPUS=0,1")


def default_endpoints(nodes: list[str]) -> dict[str, str]:
    """Loopback endpoints on consecutive ports from 7447, in node order."""
    return {n: f"tcp/127.0.0.1:{7447 + i}" for i, n in enumerate(nodes)}


class SecurityConfig(_Frozen):
    """Zenoh's own mechanisms: mutual TLS and access control by certificate common name."""

    tls_dir: str = Field(
        "", description="folder made by `rths certs init` (ca.pem, <node>.pem, <node>.key); "
        "set: every endpoint becomes tls/host:port, mutual TLS, only the master may move a "
        "slave, each slave may only publish its own feedback and status. Relative to the "
        "working directory")
    auth_file: str = Field(
        "", description="optional Zenoh user/password dictionary (lines user:password) on top "
        "of TLS; each node authenticates as its node name")

    @model_validator(mode="after")
    def _auth_needs_tls(self) -> SecurityConfig:
        if self.auth_file and not self.tls_dir:
            raise ValueError("auth_file needs tls_dir: a password over plain TCP is readable")
        return self


class NetworkConfig(_Frozen):
    """Zenoh, multicast scouting off: peer mode over explicit endpoints (one LAN), or client
    mode through routers (``rths router``; labs on different networks, NAT)."""

    mode: Literal["peer", "client"] = Field(
        "peer", description="peer: each node listens on its endpoint and connects to the others; "
        "client: each node connects to the routers in `connect` and listens on nothing")
    connect: list[str] = Field(
        default_factory=list, description="client mode: router endpoints, e.g. "
        "[\"tcp/router.lab:7447\"] (the first that answers is used)")

    endpoints: dict[str, str] = Field(
        default_factory=lambda: default_endpoints(["master", "actuator", "table", "recorder"]),
        description="listen endpoint per node (master, every site, recorder); each node "
        "connects to all the others. Default: loopback ports from 7447 in the order master, "
        "sites, recorder")
    security: SecurityConfig = SecurityConfig()

    @field_validator("endpoints")
    @classmethod
    def _form(cls, v: dict[str, str]) -> dict[str, str]:
        for node, ep in v.items():
            if "/" not in ep:
                raise ValueError(f"{node}: endpoint {ep!r} is not of the form proto/host:port")
        return v

    @model_validator(mode="after")
    def _client_needs_router(self) -> NetworkConfig:
        if self.mode == "client" and not self.connect:
            raise ValueError("mode = \"client\" needs the router endpoints in network.connect")
        for ep in self.connect:
            if "/" not in ep:
                raise ValueError(f"connect: endpoint {ep!r} is not of the form proto/host:port")
        return self


class RecordingConfig(_Frozen):
    mode: Literal["bundle", "all"] = Field(
        "bundle", description="bundle: the master forwards each step's targets and feedbacks "
        "(wire bytes) in one message after the exchange and the recorder subscribes to "
        "rths/<run>/master/** only, keeping it off the hot streams; all: the recorder subscribes "
        "to rths/<run>/** (every message anyone publishes, at some cost in latency)")
    required: bool = Field(
        True, description="the recording is part of the test: the recorder's death (or a write "
        "error that ends it) aborts the test safely; false: the test goes on unrecorded")
    confirm_timeout_s: float = Field(
        30.0, gt=0, le=3600, description="after its end/abort the master waits up to this long "
        "for the recorder's receipt (file drained, closed and fsynced, written counts); a test "
        "without it is not completed [s]")


class SafetyConfig(_Frozen):
    """The slaves' supervisor (rths_slave.runtime), always on and independent of the master."""

    watchdog_steps: int = Field(
        250, ge=1, le=100_000, description="realtime: a running slave with no valid target for "
        "this many dt goes safe at once (late targets are not valid; afap: after "
        "timing.afap_timeout_s; both paces: at once when the master's liveliness is lost)")
    fresh_steps: float = Field(
        1.0, gt=0, le=1000, description="realtime: a target older than this many dt on arrival "
        "(its send time, through the estimated clock offset) is late: dropped, never executed, "
        "the previous command held for that dt and counted; the run goes on")
    status_rate_hz: float = Field(
        10.0, gt=0, le=1000, description="rate of the slaves' Status messages (plus one on "
        "every state change) [Hz]")


class LinkSiteConfig(_Frozen):
    """One site's link in the delay-tolerant coupling (docs/distributed.md: sizing)."""

    forward_ms: NonNeg = Field(
        0.0, description="the fastest one-way delay master -> site, measured (rths latency: "
        "half the minimum round trip on a symmetric link) [ms]")
    playout_ms: NonNeg = Field(
        0.0, description="the lag above the fastest forward delay a target may take and still "
        "run on time (the link's jitter quantile plus a margin); later ones are stale [ms]")
    max_age_ms: Positive | None = Field(
        None, description="the master aborts when this site's newest feedback is older [ms] "
        "(default: 3 forward + playout + 20 steps: the return, one TCP retransmission, margin; "
        "at least timing.max_consecutive_misses steps, lockstep's tolerance of stalls)")

    def ahead_steps(self, dt_s: float) -> int:
        """Steps between a target's send and its execution, which the slave runs ahead."""
        return max(1, math.ceil((self.forward_ms + self.playout_ms) * 1e-3 / dt_s - 1e-9))

    def max_age_steps(self, dt_s: float) -> int:
        """The feedback age [steps] the compensation is sized for."""
        if self.max_age_ms is not None:
            return max(1, math.floor(self.max_age_ms * 1e-3 / dt_s + 1e-9))
        return math.ceil((3 * self.forward_ms + self.playout_ms) * 1e-3 / dt_s - 1e-9) + 20


class LinkConfig(_Frozen):
    """How the master and the sites are coupled: ``lockstep`` (every step waits for every
    site's feedback, the default) or ``delay_tolerant`` (labs far apart: the master on its own
    clock compensating the feedback's age, each slave on its own from a playout buffer;
    docs/distributed.md)."""

    coupling: Literal["lockstep", "delay_tolerant"] = "lockstep"
    compensation: Literal["none", "stiffness", "lead"] = Field(
        "stiffness", description="the master's compensation of the feedback's age: none "
        "(hold), stiffness (on-line chord stiffness prediction, chosen by measurement), lead")
    stiffness_forgetting: float = Field(
        0.99, gt=0, le=1, description="forgetting factor of the on-line stiffness (memory "
        "~ 1/(1 - lambda) feedbacks)")
    extrapolate: bool = Field(
        True, description="the slave runs its targets ahead over the forward delay and "
        "playout, extrapolated (the TSC idea applied to the link)")
    extrapolation_order: int = Field(2, ge=0, le=2, description="order of that extrapolation")
    max_extrapolate_steps: int = Field(
        10, ge=0, le=10_000, description="a gap in the target stream (a loss, a stall) is "
        "bridged by extrapolation for at most this many steps, then the command is held")
    buffer_steps: int = Field(
        256, ge=1, le=100_000, description="the playout buffer's bound: targets more than this "
        "many steps ahead of the last executed are dropped")
    stats_rate_hz: float = Field(
        2.0, gt=0, le=1000, description="delay-tolerant: the master's per-site link figures "
        "(LinkStats on rths/<run>/master/link, both directions, the feedback's age) per second "
        "[Hz]")
    default: LinkSiteConfig = LinkSiteConfig()
    sites: dict[str, LinkSiteConfig] = Field(
        default_factory=dict, description="per-site links (by site name) instead of default")

    def site(self, name: str) -> LinkSiteConfig:
        return self.sites.get(name, self.default)


def _default_sites() -> dict[str, Any]:
    return {"actuator": ActuatorSite(), "table": TableSite()}


def upgrade_legacy(data: dict[str, Any], *, endpoints: bool = True) -> dict[str, Any]:
    """Map the one-story, one-actuator-one-table form (sections ``structure``, ``actuator``,
    ``table``, ``coupling``) onto ``model`` and ``sites``; the result has no legacy keys. A file
    may mix both forms: legacy sections merge into the sites of the same name (so
    ``--set actuator.plant.stroke_m=...`` still works). A site's controller of the flat
    compensator form (``compensator = "ats"``, ``tsc_tau_s``, ...) gets its compensator as a
    table (``compensator_config.upgrade_controller``)."""
    if not isinstance(data, dict):
        return data
    legacy = {k: data[k] for k in ("actuator", "table", "coupling", "structure") if k in data}
    out = {k: v for k, v in data.items() if k not in legacy}
    st = legacy.get("structure")
    if isinstance(st, dict):  # the one-story model: [structure] = an sdof [model]
        model = out.get("model")
        model = dict(model) if isinstance(model, dict) else {"kind": "sdof"}
        model.update(st)
        out["model"] = model
    sites = out.get("sites")
    if sites is None:
        sites = {"actuator": {"kind": "actuator"}, "table": {"kind": "table"}}
    elif not isinstance(sites, dict):
        return out  # pydantic reports the type error
    sites = {name: (dict(s) if isinstance(s, dict) else s) for name, s in sites.items()}
    for name in ("actuator", "table"):
        if name in legacy:
            base = sites.setdefault(name, {"kind": name})
            if isinstance(base, dict) and isinstance(legacy[name], dict):
                base.update(legacy[name])
    c = legacy.get("coupling")
    if isinstance(c, dict):
        for key, site in (("disp_scale", "actuator"), ("force_scale", "actuator"),
                          ("amd_force_scale", "table")):
            if key in c and isinstance(sites.get(site), dict):
                sites[site][key] = c[key]
    for name, s in sites.items():
        if isinstance(s, dict) and "kind" not in s and name in SITE_KINDS:
            s["kind"] = name  # a site called "actuator" or "table" is of that kind
        if isinstance(s, dict) and "controller" in s:
            s["controller"] = upgrade_controller(s["controller"])
    out["sites"] = sites
    net = out.get("network")
    if endpoints and (not isinstance(net, dict) or "endpoints" not in net):
        net = dict(net) if isinstance(net, dict) else {}
        net["endpoints"] = default_endpoints(["master", *sites, "recorder"])
        out["network"] = net
    return out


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


class Config(_Frozen):
    run: RunConfig = RunConfig()
    ground_motion: GroundMotionConfig = GroundMotionConfig()
    model: ModelConfig = Field(
        ModelConfig(), description="the numerical substructure (default: the paper's SDOF, "
        "Table 3)")
    amd_control: AmdControlConfig = AmdControlConfig()
    force_correction: ForceCorrectionConfig = ForceCorrectionConfig()
    sites: dict[str, SiteConfig] = Field(
        default_factory=_default_sites,
        description="the slaves of the test by name (node name and key segment "
        "rths/<run>/<site>/...), each of a kind with its own setup, controller, plant, limits")
    timing: TimingConfig = TimingConfig()
    network: NetworkConfig = NetworkConfig()
    recording: RecordingConfig = RecordingConfig()
    safety: SafetyConfig = SafetyConfig()
    link: LinkConfig = LinkConfig()
    acceptance: AcceptanceConfig = Field(
        AcceptanceConfig(), description="the criteria the test is judged by, the Quality "
        "channel's rate, the abort rules (rths_core.acceptance, docs/monitors.md)")

    @model_validator(mode="before")
    @classmethod
    def _legacy(cls, data: Any) -> Any:
        return upgrade_legacy(data)

    @model_validator(mode="after")
    def _sites(self) -> Config:
        if not self.sites:
            raise ValueError("sites: a test needs at least one site")
        for name, site in self.sites.items():
            bad = set(name) & set("/*$#?@ \t.")
            if not name or bad or name in RESERVED_NODE_NAMES:
                raise ValueError(f"sites: {name!r} is not a usable site name (key-safe, not "
                                 f"{', '.join(RESERVED_NODE_NAMES)})")
            sk = site_kind_spec(site.kind)
            n_dof = self.model.known_n_dof
            if name in self.model.partitions:  # it acts where its partition says
                if sk.location != "story":  # a kind whose specimen is part of the model
                    raise ValueError(f"model.partitions.{name}: site {name!r} is a "
                                     f"{site.kind}; a partition stands for a specimen "
                                     f"(an actuator site)")
            elif n_dof is not None or sk.location == "story":  # else matrices whose file
                # was not read: the build checks it (build_model), validation reads no file
                bad = sk.beyond(name, site, self.n_stories, n_dof or 0)
                if bad:
                    raise ValueError(bad)
        unknown = sorted(set(self.model.partitions) - set(self.sites))
        if unknown:
            raise ValueError(f"model.partitions: {', '.join(unknown)} not among the sites "
                             f"({', '.join(self.sites)})")
        for sk in SITE_KIND_SPECS.values():
            at = [sk.where(self.sites[n]) for n in self.site_names(sk.kind)
                  if n not in self.model.partitions]
            dup = {w for w in at if at.count(w) > 1} if sk.exclusive else set()
            if dup:
                raise ValueError(f"sites: more than one {sk.kind} site on {sk.location} "
                                 f"{sorted(dup)}")
        missing = [n for n in ("master", *self.sites, "recorder")
                   if n not in self.network.endpoints]
        if missing:
            raise ValueError(f"network.endpoints: no endpoint for {', '.join(missing)}")
        return self

    @model_validator(mode="after")
    def _link(self) -> Config:
        unknown = sorted(set(self.link.sites) - set(self.sites))
        if unknown:
            verb = "is" if len(unknown) == 1 else "are"
            raise ValueError(f"link.sites: {', '.join(unknown)} {verb} not a site of the test "
                             f"({', '.join(self.sites)})")
        if self.link.coupling == "delay_tolerant":
            for name in self.sites:
                ls = self.link.site(name)
                if ls.playout_ms < self.run.dt_s * 1e3:
                    raise ValueError(f"link: playout_ms of site {name!r} is "
                                     f"{ls.playout_ms:g} ms, less than one step "
                                     f"({self.run.dt_s * 1e3:g} ms): the slave takes its "
                                     f"targets once per tick, so the playout must cover a tick "
                                     f"plus the link's jitter (docs/distributed.md). Size "
                                     f"it from the link: e.g. `--set link.default."
                                     f"playout_ms={3 * self.run.dt_s * 1e3:g}` to start; the "
                                     f"master measures the link at the handshake and proposes "
                                     f"forward_ms and playout_ms (its log, the summary's "
                                     f"link_sizing)")
                if ls.max_age_steps(self.run.dt_s) < ls.ahead_steps(self.run.dt_s):
                    raise ValueError(f"link: max_age_ms of site {name!r} is shorter than its "
                                     f"forward_ms + playout_ms")
        return self

    @property
    def n_dof(self) -> int:
        """Model DOFs (floors), from the model section (``model.n_dof`` for general matrices,
        which load_config reads from the file); a matrices config built in code without it
        reads the file here, at use, never during validation."""
        n = self.model.known_n_dof
        if n is not None:
            return n
        from rths_core.numerics.structure import from_matrices
        return from_matrices(self.model.matrices_file).n_dof

    @property
    def n_stories(self) -> int:
        return self.model.n_stories

    def with_site(self, name: str, site: ActuatorSite | TableSite) -> Config:
        """A copy with site ``name`` replaced by ``site`` (same position)."""
        sites = dict(self.sites)
        sites[name] = site
        return self.model_copy(update={"sites": sites})

    def site_names(self, kind: str | None = None) -> list[str]:
        """Site names in config order (the order of per-site lists on the wire)."""
        return [n for n, s in self.sites.items() if kind is None or s.kind == kind]


class ConfigError(ValueError):
    """A config file or override that cannot be used; the message names the file and field."""


def _parse_value(text: str) -> Any:
    """Parse an override's value as TOML (numbers, booleans, strings, arrays), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str], source: str) -> dict[str, Any]:
    """Return a copy of ``data`` with ``dotted.key=value`` overrides applied."""
    out = json.loads(json.dumps(data))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected dotted.key=value")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {item!r}: {p!r} is not a section")
            node = nxt
        node[parts[-1]] = _parse_value(text.strip())
    return out


def _got(e: Any) -> str:
    """' (got value)' for a scalar input; nothing for a section (a dict or list: its keys are
    in the message, printing it dumped the whole model section)."""
    if "input" not in e or isinstance(e["input"], (dict, list, tuple)):
        return ""
    text = repr(e["input"])
    return f" (got {text if len(text) <= 80 else text[:77] + '...'})"


def _format_errors(err: ValidationError, source: str, overrides: list[str] = ()) -> str:
    """One line per error; an error in a value an override set names that ``--set``."""
    sets = {item.split("=", 1)[0].strip(): item for item in overrides}
    lines = [f"{source}: invalid configuration"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        if not loc:  # a check across sections: its message names the keys, not the whole input
            msg = e["msg"].removeprefix("Value error, ")
            culprit = next((item for key, item in sets.items() if key in msg), None)
            lines.append(f"  {msg}" + (f" — from --set {culprit}" if culprit else ""))
            continue
        culprit = next((item for key, item in sets.items()
                        if loc == key or loc.startswith(key + ".") or key.startswith(loc + ".")),
                       None)
        lines.append(f"  {loc}: {e['msg'].removeprefix('Value error, ')}" + _got(e)
                     + (f" — from --set {culprit}" if culprit else ""))
    return "\n".join(lines)


def read_config_data(path: Path) -> dict[str, Any]:
    """Read a TOML or JSON file into a dict; errors name the file."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from exc
    try:
        if path.suffix == ".json":
            return json.loads(raw)
        return tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid {path.suffix.lstrip('.') or 'TOML'}: {exc}") from exc


def validate_config(data: dict[str, Any], source: str = "<config>",
                    overrides: list[str] = ()) -> Config:
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_errors(exc, source, overrides)) from None


PATH_KEYS = (("model", "matrices_file"), ("ground_motion", "record"),
             ("ground_motion", "records_dir"))


def _expand_paths(data: dict[str, Any], source: str) -> None:
    """``$VAR`` / ``${VAR}`` in the path keys (e.g. ``${RTHS_VRTHS}/Case_1.mat``): an unset
    variable is an error that names the key."""
    import os
    import re

    for section, key in PATH_KEYS:
        sec = data.get(section)
        if not isinstance(sec, dict) or not isinstance(sec.get(key), str):
            continue
        value = sec[key]
        for var in re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?", value):
            if not os.environ.get(var):
                raise ConfigError(f"{source}: {section}.{key} = {value!r} names ${var}, which "
                                  f"is not set (export it, or --set {section}.{key}=...)")
        sec[key] = os.path.expandvars(value)


def load_config(path: str | Path | None, overrides: list[str] | None = None) -> Config:
    """Load ``path`` (TOML/JSON; None = defaults), apply overrides, validate once."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        p = Path(path)
        data = read_config_data(p)
        source = str(p)
        _expand_paths(data, source)
        m = data.get("model")
        if isinstance(m, dict) and isinstance(m.get("matrices_file"), str) and m["matrices_file"]:
            f = Path(m["matrices_file"])  # relative to the config file, not the working dir
            if not f.is_absolute():
                m["matrices_file"] = str((p.parent / f).resolve())
        o = m.get("opensees") if isinstance(m, dict) else None
        if isinstance(o, dict) and isinstance(o.get("script"), str) and o["script"]:
            f = Path(o["script"])  # likewise the OpenSees script
            if not f.is_absolute():
                o["script"] = str((p.parent / f).resolve())
    # sites explicit first, so that --set sites.<name>.... edits a default site
    data = apply_overrides(upgrade_legacy(data, endpoints=False), overrides or [], source)
    _read_matrices_n_dof(data, source)
    return validate_config(data, source, overrides or [])


def _read_matrices_n_dof(data: dict, source: str) -> None:
    """``model.n_dof`` of a matrices model from its file, unless given (load_config is the
    I/O edge: validation reads no file). A file that cannot be read is the config's error,
    naming it."""
    m = data.get("model")
    if not (isinstance(m, dict) and m.get("kind") == "matrices" and m.get("n_dof") is None
            and isinstance(m.get("matrices_file"), str) and m["matrices_file"]):
        return
    from rths_core.numerics.structure import from_matrices

    try:
        m["n_dof"] = from_matrices(m["matrices_file"]).n_dof
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{source}: model.matrices_file: {exc}") from exc


def config_hash(cfg: Config) -> str:
    """SHA-256 (16 hex) of what all nodes must agree on: everything but network and out_dir."""
    d = cfg.model_dump(mode="json")
    d.pop("network", None)
    d["run"].pop("out_dir", None)
    d["run"].pop("pace", None)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_schema() -> dict[str, Any]:
    return Config.model_json_schema()
