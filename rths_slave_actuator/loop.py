"""Hydraulic-actuator slave: PID + TSC displacement loop driving the actuator that deforms the
RC column specimen; measures specimen deformation and force (load cell).

Per target (one dt):  r_hat = TSC(r);  u = PID(r_hat - y_m);  y_m = plant(u);  f_m = column(y).
The plant is an adapter: here the emulators of ``plant_emulators``; in a lab, hardware I/O
with the same ``step``.
"""

from __future__ import annotations

import random

from plant_emulators.hydraulic_actuator import HydraulicActuator, HydraulicActuatorParams
from plant_emulators.rc_column import RCColumn, RCColumnParams
from protocol.messages import FLAG_SAFE, FLAG_SATURATED, FLAG_STROKE
from rths.config import ActuatorSlaveConfig
from rths.numerics.control import Pid, Tsc


class LinearSpring:
    """Linear specimen f = k delta (for closed-form checks)."""

    __slots__ = ("k",)

    def __init__(self, k_n_per_m: float) -> None:
        self.k = k_n_per_m

    def force(self, delta_m: float) -> float:
        return self.k * delta_m

    def reset(self) -> None:
        pass


def make_specimen(cfg: ActuatorSlaveConfig) -> RCColumn | LinearSpring:
    if cfg.specimen.model == "linear":
        return LinearSpring(cfg.specimen.k0_n_per_m)
    return RCColumn(RCColumnParams(k0_n_per_m=cfg.specimen.k0_n_per_m))


def make_actuator(cfg: ActuatorSlaveConfig, dt_s: float, seed: int) -> HydraulicActuator:
    p = cfg.plant
    return HydraulicActuator(HydraulicActuatorParams(
        lag_s=p.lag_s, dead_time_s=p.dead_time_s, gain=p.gain, stroke_m=p.stroke_m,
        noise_std_m=p.noise_std_m, quantization_m=p.quantization_m, seed=seed), dt_s)


class ActuatorLoop:
    """Implements ``rths.slave_runtime.SlaveLoop``."""

    def __init__(self, cfg: ActuatorSlaveConfig, dt_s: float, seed: int = 0) -> None:
        c = cfg.controller
        self.cfg = cfg
        self.dt = dt_s
        self.tsc = Tsc(c.tsc_order, c.tsc_tau_s, dt_s)
        self.pid = Pid(c.p_gain, c.ti_s, c.td_s, c.derivative_filter_s, dt_s,
                       c.output_limit_m, enabled=c.enabled)
        self.plant = make_actuator(cfg, dt_s, seed)
        self.specimen = make_specimen(cfg)
        self.force_noise = cfg.specimen.force_noise_std_n
        self._rng = random.Random(seed + 1)
        self.y_m = 0.0
        self._stroke = cfg.plant.stroke_m
        # disp, vel, accel, force, cmd, p, i, d, ff, amd_stroke, amd_vel, flags
        self.out: list = [0.0] * 11 + [0]
        self._y_prev = 0.0

    def limits(self) -> dict:
        return {"stroke_m": self._stroke, "output_limit_m": self.pid.limit}

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        r_hat = self.tsc.step(disp_m)
        pid = self.pid
        u = pid.step(r_hat - self.y_m) if pid.enabled else pid.step(0.0, r_hat)
        y = self.plant.step(u)
        self.y_m = y
        f = self.specimen.force(self.plant.true_disp_m)
        if self.force_noise > 0.0:
            f += self._rng.gauss(0.0, self.force_noise)
        out = self.out
        out[0] = y
        out[1] = (y - self._y_prev) / self.dt
        self._y_prev = y
        out[3] = f
        out[4] = u
        out[5] = pid.p
        out[6] = pid.i
        out[7] = pid.d
        out[8] = r_hat
        flags = 0
        if u >= pid.limit or u <= -pid.limit:
            flags |= FLAG_SATURATED
        if y >= self._stroke or y <= -self._stroke:
            flags |= FLAG_STROKE
        out[11] = flags

    def safe_step(self) -> bool:
        """Ramp the command to zero at <= 10 mm/s, then hold; force stays measured."""
        u = self.out[4]
        du = 0.01 * self.dt
        u = 0.0 if abs(u) <= du else (u - du if u > 0 else u + du)
        self.out[4] = u
        y = self.plant.step(u)
        self.out[0] = y
        self.out[3] = self.specimen.force(self.plant.true_disp_m)
        self.out[11] = FLAG_SAFE
        return u == 0.0 and abs(y) < 1e-6
