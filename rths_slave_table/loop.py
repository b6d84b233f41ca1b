"""Shaking-table + AMD slave: the table reproduces the floor's absolute displacement
y = x + z with a PID + TSC loop; the AMD riding on it is driven in torque (force) mode to
produce the desired reaction on the floor; returns the measured table acceleration and the
AMD reaction force measured by the load table.

AMD drive: the master asks for a reaction q_d on the floor (q_d = u / s_amd, u = -G x').
The motor pushes the moving mass with f = -q_d - m_d (w_c^2 s + 2 zeta_c w_c s') (the second
term is the AMD controller's own stroke-centering loop, slow compared to 2 Hz), limited by the
device (1.5 kN, 1.5 m/s, limit sensor at +-395 mm, stoppers at +-408 mm).
"""

from __future__ import annotations

import math

from plant_emulators.amd import ActiveMassDamper, ActiveMassDamperParams
from plant_emulators.shaking_table import ShakingTable, ShakingTableParams
from protocol.messages import (
    FLAG_LIMIT_SWITCH,
    FLAG_SAFE,
    FLAG_SATURATED,
    FLAG_STOPPER,
    FLAG_STROKE,
    FLAG_VEL_LIMIT,
)
from rths.config import TableSlaveConfig
from rths.numerics.control import Pid, Tsc


def make_table(cfg: TableSlaveConfig, dt_s: float, seed: int) -> ShakingTable:
    p = cfg.plant
    return ShakingTable(ShakingTableParams(
        natural_freq_hz=p.natural_freq_hz, damping_ratio=p.damping_ratio,
        dead_time_s=p.dead_time_s, gain=p.gain, stroke_m=p.stroke_m,
        noise_std_mps2=p.noise_std_mps2, seed=seed), dt_s)


def make_amd(cfg: TableSlaveConfig, dt_s: float) -> ActiveMassDamper:
    a = cfg.amd
    return ActiveMassDamper(ActiveMassDamperParams(
        moving_mass_kg=a.moving_mass_kg, stopper_m=a.stopper_m, limit_sensor_m=a.limit_sensor_m,
        max_force_n=a.max_force_n, max_velocity_mps=a.max_velocity_mps,
        drive_n_per_v=a.drive_n_per_v, coulomb_friction_n=a.friction_coulomb_n,
        viscous_friction_n_s_per_m=a.friction_viscous_n_s_per_m), dt_s)


class AmdDrive:
    """The AMD's controller: torque command for a desired floor reaction, plus centering."""

    __slots__ = ("amd", "_kc", "_cc")

    def __init__(self, cfg: TableSlaveConfig, dt_s: float) -> None:
        self.amd = make_amd(cfg, dt_s)
        wc = 2.0 * math.pi * cfg.amd.centering_freq_hz
        m = cfg.amd.moving_mass_kg
        self._kc = m * wc * wc
        self._cc = 2.0 * m * wc * cfg.amd.centering_damping_ratio

    def step(self, q_desired_n: float, table_accel_mps2: float) -> float:
        """Advance one dt; returns the measured reaction on the floor [N]."""
        amd = self.amd
        f = -q_desired_n - self._kc * amd.stroke_m - self._cc * amd.vel_mps
        return amd.step(f, table_accel_mps2)


class TableLoop:
    """Implements ``rths.slave_runtime.SlaveLoop``."""

    def __init__(self, cfg: TableSlaveConfig, dt_s: float, seed: int = 0) -> None:
        c = cfg.controller
        self.cfg = cfg
        self.dt = dt_s
        self.tsc = Tsc(c.tsc_order, c.tsc_tau_s, dt_s)
        self.pid = Pid(c.p_gain, c.ti_s, c.td_s, c.derivative_filter_s, dt_s,
                       c.output_limit_m, enabled=c.enabled)
        self.table = make_table(cfg, dt_s, seed)
        self.drive = AmdDrive(cfg, dt_s)
        self.amd = self.drive.amd
        self.y_m = 0.0
        self._stroke = cfg.plant.stroke_m
        self.out: list = [0.0] * 11 + [0]

    def limits(self) -> dict:
        a = self.cfg.amd
        return {"stroke_m": self._stroke, "amd_stroke_m": a.limit_sensor_m,
                "amd_force_n": a.max_force_n, "amd_velocity_mps": a.max_velocity_mps}

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        r_hat = self.tsc.step(disp_m)
        pid = self.pid
        u = pid.step(r_hat - self.y_m) if pid.enabled else pid.step(0.0, r_hat)
        table = self.table
        table.step(u)
        y = table.disp_m
        self.y_m = y
        q = self.drive.step(force_n, table.accel_mps2)
        amd = self.amd
        out = self.out
        out[0] = y
        out[1] = table.vel_mps
        out[2] = table.measured_accel_mps2
        out[3] = q
        out[4] = u
        out[5] = pid.p
        out[6] = pid.i
        out[7] = pid.d
        out[8] = r_hat
        out[9] = amd.stroke_m
        out[10] = amd.vel_mps
        af = amd.flags
        flags = 0
        if af & 1:
            flags |= FLAG_SATURATED
        if af & 2:
            flags |= FLAG_VEL_LIMIT
        if af & 4:
            flags |= FLAG_LIMIT_SWITCH
        if af & 8:
            flags |= FLAG_STOPPER
        if y >= self._stroke or y <= -self._stroke:
            flags |= FLAG_STROKE
        out[11] = flags

    def safe_step(self) -> bool:
        """Ramp the table command to zero at <= 20 mm/s; the AMD only centres itself."""
        u = self.out[4]
        du = 0.02 * self.dt
        u = 0.0 if abs(u) <= du else (u - du if u > 0 else u + du)
        self.out[4] = u
        self.table.step(u)
        self.out[0] = self.table.disp_m
        self.out[3] = self.drive.step(0.0, self.table.accel_mps2)
        self.out[11] = FLAG_SAFE
        return u == 0.0 and abs(self.table.vel_mps) < 1e-4
