"""What is specific to a shaking-table + AMD site: the emulated plant, its ideal counterpart
for ``rths simulate``, and the kind's safe-ramp rate. The table reproduces the floor's absolute
displacement y = x + z (the servo loop, ``rths_slave.servo.ServoLoop``, tracks it); the AMD
riding on it is driven in torque (force) mode to produce the desired reaction on the floor;
the plant returns the measured table acceleration and the AMD reaction measured by the load
table.

AMD drive: the master asks for a reaction q_d on the floor (q_d = u / s_amd, u = -G x').
The motor pushes the moving mass with f = -q_d - m_d (w_c^2 s + 2 zeta_c w_c s') (the second
term is the AMD controller's own stroke-centering loop, slow compared to 2 Hz), limited by the
device (1.5 kN, 1.5 m/s, limit sensor at +-395 mm, stoppers at +-408 mm).
"""

from __future__ import annotations

import math

from plant_emulators import amd as amd_bits
from plant_emulators.amd import ActiveMassDamper, ActiveMassDamperParams
from plant_emulators.emulated_plant import EmulatedPlant
from plant_emulators.sensor import Sensor
from plant_emulators.shaking_table import ShakingTable, ShakingTableParams
from plant_emulators.transfer_function import TransferFunctionParams
from protocol import udp_frame as uf
from protocol.slave_out import (
    ACCEL,
    AMD_STROKE,
    AMD_VEL,
    CMD,
    CTRL_FF,
    DISP,
    FLAGS,
    FORCE,
    VEL,
    new_out,
)
from rths_core.config import TableSlaveConfig

SAFE_RAMP_MPS = 0.02  # the safe ramp drives the table command to zero at this rate [m/s]
REST_VEL_MPS = 1e-4  # the emulated ramp ends once the command is 0 and |y'| is below this [m/s]

# the emulated AMD's status bits -> the status bits of a measurement frame (ST_*, which are the
# feedback's FLAG_* bits of the same names)
AMD_STATUS = ((amd_bits.FLAG_FORCE_SATURATED, uf.ST_SATURATED),
              (amd_bits.FLAG_VELOCITY_LIMITED, uf.ST_VEL_LIMIT),
              (amd_bits.FLAG_LIMIT_TRIPPED, uf.ST_LIMIT_SWITCH),
              (amd_bits.FLAG_ON_STOPPER, uf.ST_STOPPER))


def amd_status(af: int) -> int:
    """The emulated AMD's flags (``plant_emulators.amd.FLAG_*``) as ST_* (= FLAG_*) bits."""
    st = 0
    for bit, status in AMD_STATUS:
        if af & bit:
            st |= status
    return st


def make_table(cfg: TableSlaveConfig, dt_s: float, seed: int) -> ShakingTable:
    """The emulated table at the step ``dt_s`` (the inner step when sub-stepping)."""
    p = cfg.plant
    tf = (TransferFunctionParams(num=tuple(p.tf_num), den=tuple(p.tf_den),
                                 dead_time_s=p.dead_time_s) if p.tf_den else None)
    return ShakingTable(ShakingTableParams(
        natural_freq_hz=p.natural_freq_hz, damping_ratio=p.damping_ratio,
        dead_time_s=p.dead_time_s, gain=p.gain, stroke_m=p.stroke_m,
        noise_std_mps2=p.noise_std_mps2, seed=seed, tf=tf), dt_s)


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


class TableEmulator(EmulatedPlant):
    """The emulated table, its displacement sensor (seed + 2) and the AMD with its drive as a
    ``rths_slave.plant.Plant``: ``exchange`` advances all three one inner step of
    ``inner_dt_s`` with the table command and the desired AMD reaction; ``end_step`` takes the
    table's velocity and measured acceleration, the AMD's state and the status bits."""

    def __init__(self, cfg: TableSlaveConfig, inner_dt_s: float, step_dt_s: float,
                 seed: int) -> None:
        super().__init__()
        self.table = make_table(cfg, inner_dt_s, seed)
        self.sensor = Sensor(cfg.plant.disp_noise_std_m, cfg.plant.quantization_m, seed + 2)
        self.drive = AmdDrive(cfg, inner_dt_s)
        self.amd = self.drive.amd
        self._stroke = cfg.plant.stroke_m

    def exchange(self, disp_cmd_m: float, force_cmd_n: float, flags: int) -> bool:
        table = self.table
        table.step(disp_cmd_m)
        self.disp_m = self.sensor.read(table.disp_m)
        self.force_n = self.drive.step(force_cmd_n, table.accel_mps2)
        return True

    def end_step(self) -> None:
        table = self.table
        amd = self.amd
        y = self.disp_m
        self.vel_mps = table.vel_mps
        self.accel_mps2 = table.measured_accel_mps2
        self.amd_stroke_m = amd.stroke_m
        self.amd_vel_mps = amd.vel_mps
        self.status = amd_status(amd.flags) | (
            uf.ST_STROKE if (y >= self._stroke or y <= -self._stroke) else 0)

    def safe_step(self, u_m: float, substeps: int) -> bool:
        """``substeps`` inner steps at the table command ``u_m``, no AMD force asked (it only
        centres itself); ``disp_m`` is then the table's true position. True once the command
        is 0 and the table at rest."""
        table = self.table
        drive = self.drive
        for _ in range(substeps):
            table.step(u_m)
            self.force_n = drive.step(0.0, table.accel_mps2)
        self.disp_m = table.disp_m
        return u_m == 0.0 and abs(table.vel_mps) < REST_VEL_MPS


class IdealTable:
    """For ``rths simulate``: the table reproduces the target exactly; the emulated AMD (with
    its limits) still gives the reaction."""

    def __init__(self, site: TableSlaveConfig, dt_s: float) -> None:
        self.drive = AmdDrive(site, dt_s)
        self.amd = self.drive.amd
        self.out: list = new_out()

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        out = self.out
        amd = self.amd
        out[DISP] = disp_m
        out[VEL] = vel_mps
        out[ACCEL] = accel_mps2
        out[FORCE] = self.drive.step(force_n, accel_mps2)
        out[CMD] = out[CTRL_FF] = disp_m
        out[AMD_STROKE] = amd.stroke_m
        out[AMD_VEL] = amd.vel_mps
        out[FLAGS] = amd_status(amd.flags)


def table_limits(cfg: TableSlaveConfig, output_limit_m: float) -> dict:
    """The limits a slave reports in its Hello."""
    p = cfg.plant
    a = cfg.amd
    return {"stroke_m": p.stroke_m, "amd_stroke_m": a.limit_sensor_m,
            "amd_force_n": a.max_force_n, "amd_velocity_mps": a.max_velocity_mps,
            "max_velocity_mps": p.max_velocity_mps, "max_accel_mps2": p.max_accel_mps2,
            "max_step_m": p.max_step_m}
