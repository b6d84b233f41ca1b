"""Run configuration: frozen, validated data loaded from TOML (or JSON) and passed explicitly.

Every field carries its unit in its name or in its description. ``load_config`` reads a file,
applies ``--set dotted.key=value`` overrides and validates once; errors name the file and the
field. ``config_hash`` fingerprints what every node must agree on (the handshake compares it).
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class RunConfig(_Frozen):
    name: str = Field("rths", description="run name; used in key expressions and file names")
    pace: Literal["afap", "realtime"] = Field(
        "afap", description="afap: lockstep, deterministic; realtime: absolute clock t0 + k*dt"
    )
    dt_s: Positive = Field(0.002, description="integration and communication step [s]")
    duration_s: NonNeg = Field(0.0, description="simulated duration [s]; 0 = whole record + tail")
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


class GroundMotionConfig(_Frozen):
    record: str = Field("elcentro", description="built-in name, file path, or name in records_dir")
    scale: Positive = Field(0.2, description="amplitude scale factor on the acceleration [-]")
    records_dir: str = Field("", description="where named records are looked up (or RTHS_RECORDS)")
    highpass_hz: Positive = Field(0.1, description="baseline-correction high-pass corner [Hz]")
    pad_s: Positive = Field(
        5.0, description="zero padding before the record for the baseline correction; kept as a "
        "lead-in at rest so the table starts from rest [s]")


class StructureConfig(_Frozen):
    """Numerical substructure: M (x'' + z'') + C x' + R(x) = F_amd (Table 3 of the paper)."""

    mass_kg: Positive = 160_000.0
    stiffness_n_per_m: Positive = Field(
        25_000_000.0, description="initial story stiffness K = 2k, used by the integrator"
    )
    damping_n_s_per_m: NonNeg = 200_000.0
    integrator: Literal["chen-ricles"] = "chen-ricles"


class CouplingConfig(_Frozen):
    """Fig. 4: specimen deformation delta = disp_scale * x, story force R = force_scale * f_m."""

    disp_scale: Positive = Field(0.5, description="specimen deformation per story drift [-]")
    force_scale: Positive = Field(4.0, description="story restoring force per specimen force [-]")
    amd_force_scale: Positive = Field(
        20.0, description="force on the model per newton of physical AMD reaction [-]"
    )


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
    tsc_order: Literal[0, 1, 2] = Field(1, description="time series compensator order")
    tsc_tau_s: NonNeg = Field(0.007, description="TSC lead: r(t+tau) ~ r + r' tau [s]")
    compensator: Literal["tsc", "ats"] = Field(
        "tsc", description="reference compensator: tsc = Taylor series (tsc_order, tsc_tau_s), "
        "PID on TSC(r) - y_m; ats = adaptive time series (Chae et al. 2013), "
        "u = a0 r + a1 r' + a2 r'' (+ PID on r - y_m if enabled)")
    ats_window_s: Positive = Field(1.0, description="ATS least-squares moving window [s]")
    ats_a0_bounds: tuple[float, float] = Field((0.5, 2.0), description="ATS a0 range [-]")
    ats_a1_bounds_s: tuple[float, float] = Field((0.0, 0.1), description="ATS a1 range [s]")
    ats_a2_bounds_s2: tuple[float, float] = Field(
        (0.0, 0.002), description="ATS a2 range [s^2]")
    ats_rate_per_s: tuple[float, float, float] = Field(
        (0.5, 0.05, 0.002), description="ATS max |da0/dt| [1/s], |da1/dt| [-], |da2/dt| [s]")
    ats_min_rms_m: NonNeg = Field(
        1e-4, description="ATS: coefficients update only while RMS(x_m) over the window "
        "exceeds this [m]")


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

    @model_validator(mode="after")
    def _tf(self):
        _check_tf(self.tf_num, self.tf_den)
        return self


class HydraulicPlantConfig(_ServoPlantConfig):
    """G(s) = alpha e^(-L s) / (T s + 1), or tf_num / tf_den with the same dead time."""
    lag_s: Positive = Field(0.030, description="first-order lag T [s]")
    dead_time_s: NonNeg = Field(0.014, description="dead time L [s]")
    gain: Positive = Field(1.0, description="steady gain alpha [-]")
    stroke_m: Positive = Field(0.05, description="actuator stroke limit [m]")
    noise_std_m: NonNeg = Field(0.0, description="displacement sensor noise [m]")
    quantization_m: NonNeg = Field(0.0, description="ADC step [m]")


class RCColumnConfig(_Frozen):
    model: Literal["rc_column", "linear"] = Field(
        "rc_column", description="emulated specimen: degrading RC hysteresis or linear spring"
    )
    k0_n_per_m: Positive = Field(12.5e6, description="initial stiffness k [N/m]")
    force_noise_std_n: NonNeg = Field(0.0, description="load cell noise [N]")


class ActuatorSlaveConfig(_Frozen):
    controller: PidConfig = PidConfig()
    plant: HydraulicPlantConfig = HydraulicPlantConfig()
    specimen: RCColumnConfig = RCColumnConfig()


class TablePlantConfig(_ServoPlantConfig):
    """Y/U = alpha w^2 e^(-L s) / (s^2 + 2 zeta w s + w^2), or tf_num / tf_den."""

    natural_freq_hz: Positive = Field(10.0, description="table servo bandwidth [Hz] (assumed)")
    damping_ratio: Positive = 0.7
    dead_time_s: NonNeg = Field(0.010, description="[s] (assumed)")
    gain: Positive = 1.0
    stroke_m: Positive = Field(0.15, description="table stroke limit [m]")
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


class TableSlaveConfig(_Frozen):
    # P and tau from `rths delay --slave table`: about 11 ms left at 2 Hz, like the actuator
    controller: PidConfig = PidConfig(p_gain=1.5, ti_s=0.05, tsc_tau_s=0.012, output_limit_m=0.15)
    plant: TablePlantConfig = TablePlantConfig()
    amd: AmdPlantConfig = AmdPlantConfig()


class TimingConfig(_Frozen):
    deadline_fraction: float = Field(
        0.85, gt=0, lt=1, description="realtime: feedback deadline as a fraction of dt after send"
    )
    max_consecutive_misses: int = Field(10, ge=1, description="abort after N misses in a row")
    miss_policy: Literal["hold"] = "hold"
    afap_timeout_s: Positive = Field(5.0, description="afap: a slave silent this long aborts")
    handshake_timeout_s: Positive = Field(30.0, description="wait for all nodes before arming")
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


class NetworkConfig(_Frozen):
    """Zenoh peer mode, explicit endpoints, multicast scouting off."""

    endpoints: dict[str, str] = Field(
        default_factory=lambda: {
            "master": "tcp/127.0.0.1:7447",
            "actuator": "tcp/127.0.0.1:7448",
            "table": "tcp/127.0.0.1:7449",
            "recorder": "tcp/127.0.0.1:7450",
        },
        description="listen endpoint per node; each node connects to all the others",
    )

    @field_validator("endpoints")
    @classmethod
    def _roles(cls, v: dict[str, str]) -> dict[str, str]:
        missing = {"master", "actuator", "table", "recorder"} - set(v)
        if missing:
            raise ValueError(f"missing endpoints for {sorted(missing)}")
        for node, ep in v.items():
            if "/" not in ep:
                raise ValueError(f"{node}: endpoint {ep!r} is not of the form proto/host:port")
        return v


class RecordingConfig(_Frozen):
    mode: Literal["bundle", "all"] = Field(
        "bundle", description="bundle: the master forwards each step's targets and feedbacks "
        "(wire bytes) in one message after the exchange and the recorder subscribes to "
        "rths/<run>/master/** only, keeping it off the hot streams; all: the recorder subscribes "
        "to rths/<run>/** (every message anyone publishes, at some cost in latency)")


class Config(_Frozen):
    run: RunConfig = RunConfig()
    ground_motion: GroundMotionConfig = GroundMotionConfig()
    structure: StructureConfig = StructureConfig()
    coupling: CouplingConfig = CouplingConfig()
    amd_control: AmdControlConfig = AmdControlConfig()
    force_correction: ForceCorrectionConfig = ForceCorrectionConfig()
    actuator: ActuatorSlaveConfig = ActuatorSlaveConfig()
    table: TableSlaveConfig = TableSlaveConfig()
    timing: TimingConfig = TimingConfig()
    network: NetworkConfig = NetworkConfig()
    recording: RecordingConfig = RecordingConfig()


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


def _format_errors(err: ValidationError, source: str, overrides: list[str] = ()) -> str:
    """One line per error; an error in a value an override set names that ``--set``."""
    sets = {item.split("=", 1)[0].strip(): item for item in overrides}
    lines = [f"{source}: invalid configuration"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        culprit = next((item for key, item in sets.items()
                        if loc == key or loc.startswith(key + ".") or key.startswith(loc + ".")),
                       None)
        lines.append(f"  {loc}: {e['msg']}" + (f" (got {e['input']!r})" if "input" in e else "")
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


def load_config(path: str | Path | None, overrides: list[str] | None = None) -> Config:
    """Load ``path`` (TOML/JSON; None = defaults), apply overrides, validate once."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        p = Path(path)
        data = read_config_data(p)
        source = str(p)
    data = apply_overrides(data, overrides or [], source)
    return validate_config(data, source, overrides or [])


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
