"""What is specific to a hydraulic-actuator site: the emulated plant (the actuator deforming
the RC column specimen, measured by its displacement sensor and load cell), its ideal
counterpart for ``rths simulate``, and the kind's safe-ramp rate. The servo loop itself is
``rths_slave.servo.ServoLoop``; ``rths_slave.kinds`` registers this kind.
"""

from __future__ import annotations

import random

from plant_emulators.emulated_plant import EmulatedPlant
from plant_emulators.hydraulic_actuator import HydraulicActuator, HydraulicActuatorParams
from plant_emulators.rc_column import RCColumn, RCColumnParams
from plant_emulators.transfer_function import TransferFunctionParams
from protocol.slave_out import CMD, CTRL_FF, DISP, FORCE, VEL, new_out
from protocol.udp_frame import ST_STROKE
from rths_core.config import ActuatorSlaveConfig

SAFE_RAMP_MPS = 0.01  # the safe ramp drives the command to zero at this rate [m/s]
REST_DISP_M = 1e-6  # the emulated ramp ends once the command is 0 and |y| is below this [m]


class LinearSpring:
    """Linear specimen f = k delta + c delta' + m delta'' [N], called once per step of dt_s;
    delta' and delta'' are backward differences of the deformations it is given
    (delta'_k = (delta_k - delta_{k-1}) / dt, delta''_k likewise of delta'): with c = m = 0 it
    is the pure spring of the closed-form checks."""

    __slots__ = ("k", "c", "m", "inv_dt", "_d", "_v")

    def __init__(self, k_n_per_m: float, c_n_s_per_m: float = 0.0, m_kg: float = 0.0,
                 dt_s: float = 1.0) -> None:
        self.k = k_n_per_m
        self.c = c_n_s_per_m
        self.m = m_kg
        self.inv_dt = 1.0 / dt_s
        self._d = 0.0
        self._v = 0.0

    def force(self, delta_m: float) -> float:
        v = (delta_m - self._d) * self.inv_dt
        a = (v - self._v) * self.inv_dt
        self._d = delta_m
        self._v = v
        return self.k * delta_m + self.c * v + self.m * a

    def reset(self) -> None:
        self._d = 0.0
        self._v = 0.0


def make_specimen(cfg: ActuatorSlaveConfig, dt_s: float = 1.0) -> RCColumn | LinearSpring:
    """The emulated specimen; ``dt_s``: the interval between its force() calls (a linear
    specimen with damping or mass differentiates its deformation)."""
    sp = cfg.specimen
    if sp.model == "linear":
        return LinearSpring(sp.k0_n_per_m, sp.damping_n_s_per_m, sp.mass_kg, dt_s)
    return RCColumn(RCColumnParams(k0_n_per_m=sp.k0_n_per_m))


def make_actuator(cfg: ActuatorSlaveConfig, dt_s: float, seed: int) -> HydraulicActuator:
    """The emulated actuator at the step ``dt_s`` (the inner step when sub-stepping)."""
    p = cfg.plant
    tf = (TransferFunctionParams(num=tuple(p.tf_num), den=tuple(p.tf_den),
                                 dead_time_s=p.dead_time_s) if p.tf_den else None)
    return HydraulicActuator(HydraulicActuatorParams(
        lag_s=p.lag_s, dead_time_s=p.dead_time_s, gain=p.gain, stroke_m=p.stroke_m,
        noise_std_m=p.noise_std_m, quantization_m=p.quantization_m, seed=seed, tf=tf), dt_s)


class ActuatorEmulator(EmulatedPlant):
    """The emulated actuator + specimen as a ``rths_slave.plant.Plant``: ``exchange`` advances
    the actuator one inner step of ``inner_dt_s``; ``end_step`` (once per step of
    ``step_dt_s``) measures the specimen force (+ load-cell noise, seed + 1) and the velocity
    by a backward difference over ``step_dt_s``."""

    def __init__(self, cfg: ActuatorSlaveConfig, inner_dt_s: float, step_dt_s: float,
                 seed: int) -> None:
        super().__init__()
        self.act = make_actuator(cfg, inner_dt_s, seed)
        self.specimen = make_specimen(cfg, step_dt_s)
        self.step_dt_s = step_dt_s
        self.force_noise = cfg.specimen.force_noise_std_n
        self._rng = random.Random(seed + 1)
        self._stroke = cfg.plant.stroke_m
        self._y_prev = 0.0

    def exchange(self, disp_cmd_m: float, force_cmd_n: float, flags: int) -> bool:
        self.disp_m = self.act.step(disp_cmd_m)
        return True

    def end_step(self) -> None:
        y = self.disp_m
        f = self.specimen.force(self.act.true_disp_m)
        if self.force_noise > 0.0:
            f += self._rng.gauss(0.0, self.force_noise)
        self.force_n = f
        self.vel_mps = (y - self._y_prev) / self.step_dt_s
        self._y_prev = y
        self.status = ST_STROKE if (y >= self._stroke or y <= -self._stroke) else 0

    def safe_step(self, u_m: float, substeps: int) -> bool:
        """``substeps`` inner steps at the command ``u_m``; the force is measured noise-free.
        True once the command is 0 and the actuator at rest near 0."""
        act = self.act
        y = self.disp_m
        for _ in range(substeps):
            y = act.step(u_m)
        self.disp_m = y
        self.force_n = self.specimen.force(act.true_disp_m)
        return u_m == 0.0 and abs(y) < REST_DISP_M


class IdealActuator:
    """For ``rths simulate``: the specimen deformed exactly to the target."""

    def __init__(self, site: ActuatorSlaveConfig, dt_s: float) -> None:
        self.specimen = make_specimen(site, dt_s)
        self.out: list = new_out()

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        out = self.out
        out[DISP] = disp_m
        out[VEL] = vel_mps
        out[FORCE] = self.specimen.force(disp_m)
        out[CMD] = out[CTRL_FF] = disp_m


def actuator_limits(cfg: ActuatorSlaveConfig, output_limit_m: float) -> dict:
    """The limits a slave reports in its Hello."""
    p = cfg.plant
    return {"stroke_m": p.stroke_m, "output_limit_m": output_limit_m,
            "max_velocity_mps": p.max_velocity_mps, "max_step_m": p.max_step_m,
            "max_force_n": p.max_force_n}
