"""Shaking-table + AMD slave: the table reproduces the floor's absolute displacement
y = x + z with a PID + TSC loop; the AMD riding on it is driven in torque (force) mode to
produce the desired reaction on the floor; returns the measured table acceleration and the
AMD reaction force measured by the load table.

AMD drive: the master asks for a reaction q_d on the floor (q_d = u / s_amd, u = -G x').
The motor pushes the moving mass with f = -q_d - m_d (w_c^2 s + 2 zeta_c w_c s') (the second
term is the AMD controller's own stroke-centering loop, slow compared to 2 Hz), limited by the
device (1.5 kN, 1.5 m/s, limit sensor at +-395 mm, stoppers at +-408 mm).

Inner loop: N = plant.substeps steps of dt/N per target (reference interpolated linearly
between targets; table, displacement sensor and AMD all advance at dt/N); the controller is a
``rths_core.numerics.control.Tracker`` (PID + TSC, or ATS [+ PID]).

``plant.kind = "udp"``: the table, its sensors and the AMD with its drive are the lab
controller's; each inner step sends (u_j, q_d) and reads back y_m, the table velocity and
acceleration, the AMD reaction, stroke and velocity and the status bits (``protocol.udp_plant``,
docs/udp_frame.md); a miss holds the last measurement (FLAG_HELD), and
``plant.max_consecutive_misses`` in a row set ``fault`` (the slave runtime then goes safe).
"""

from __future__ import annotations

import math

from plant_emulators.amd import ActiveMassDamper, ActiveMassDamperParams
from plant_emulators.sensor import Sensor
from plant_emulators.shaking_table import ShakingTable, ShakingTableParams
from plant_emulators.transfer_function import TransferFunctionParams
from protocol.messages import (
    FLAG_ACCEL,
    FLAG_HELD,
    FLAG_JUMP,
    FLAG_LIMIT_SWITCH,
    FLAG_REFUSED,
    FLAG_SAFE,
    FLAG_SATURATED,
    FLAG_STOPPER,
    FLAG_STROKE,
    FLAG_VEL_LIMIT,
    FLAG_VELOCITY,
)
from protocol.udp_frame import CMD_SAFE, ST_FEEDBACK_BITS, ST_GO_SAFE
from protocol.udp_plant import RampEnd, open_udp_plant
from rths_core.config import TableSlaveConfig
from rths_core.numerics.control import Tracker, ramp_to_zero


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


def amd_flags(af: int) -> int:
    """The emulated AMD's status bits as protocol flags (FLAG_*)."""
    flags = 0
    if af & 1:
        flags |= FLAG_SATURATED
    if af & 2:
        flags |= FLAG_VEL_LIMIT
    if af & 4:
        flags |= FLAG_LIMIT_SWITCH
    if af & 8:
        flags |= FLAG_STOPPER
    return flags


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
    """Implements ``rths_slave.runtime.SlaveLoop``."""

    def __init__(self, cfg: TableSlaveConfig, dt_s: float, seed: int = 0) -> None:
        self.cfg = cfg
        self.dt = dt_s
        self.substeps = cfg.plant.substeps
        self._inv_n = 1.0 / self.substeps
        dti = dt_s / self.substeps
        self.ctrl = Tracker(cfg.controller, dti)
        self.pid = self.ctrl.pid
        self.io = open_udp_plant(cfg.plant, "table", dt_s)  # None: the emulators, here
        self._ramp_end = RampEnd(cfg.plant.safe_tolerance_m, cfg.plant.safe_settle_s, dt_s)
        self.safe_note = ""  # how the last safe ramp ended (logged by the runtime)
        self.fault = ""  # set when the plant link fails; the runtime then goes safe
        if self.io is None:
            self.table = make_table(cfg, dti, seed)
            self.sensor = Sensor(cfg.plant.disp_noise_std_m, cfg.plant.quantization_m, seed + 2)
            self.drive = AmdDrive(cfg, dti)
            self.amd = self.drive.amd
        self._r_prev = 0.0
        self.y_m = 0.0
        self._stroke = cfg.plant.stroke_m
        self._vmax = cfg.plant.max_velocity_mps
        self._amax = cfg.plant.max_accel_mps2
        self._jump = cfg.plant.max_step_m
        self.out: list = [0.0] * 11 + [0]

    def limits(self) -> dict:
        a = self.cfg.amd
        return {"stroke_m": self._stroke, "amd_stroke_m": a.limit_sensor_m,
                "amd_force_n": a.max_force_n, "amd_velocity_mps": a.max_velocity_mps,
                "max_velocity_mps": self._vmax, "max_accel_mps2": self._amax,
                "max_step_m": self._jump}

    def refuse(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> int:
        """0 if the target may be executed, else FLAG_REFUSED | the limits it breaks: table
        |y| <= stroke, |y'| <= max velocity, |y''| <= max acceleration, |y - y_prev| <= max
        step. The AMD's limit sensor and stoppers do not refuse the table's target: the device
        cuts its own motor and the feedback reports it (FLAG_LIMIT_SWITCH / FLAG_STOPPER); the
        master stops the test or goes on per ``amd_control.abort_on_limit_sensor``."""
        f = 0
        if disp_m > self._stroke or disp_m < -self._stroke:
            f |= FLAG_STROKE
        if vel_mps > self._vmax or vel_mps < -self._vmax:
            f |= FLAG_VELOCITY
        if accel_mps2 > self._amax or accel_mps2 < -self._amax:
            f |= FLAG_ACCEL
        d = disp_m - self._r_prev
        if d > self._jump or d < -self._jump:
            f |= FLAG_JUMP
        return f | FLAG_REFUSED if f else 0

    def hold(self, flags: int) -> None:
        """One dt with the previous table target held and no AMD force asked (a refused
        target); ``flags`` are reported."""
        self.step(self._r_prev, 0.0, 0.0, 0.0)
        self.out[11] |= flags

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        if self.io is not None:
            self._step_udp(disp_m, force_n)
            return
        ctrl = self.ctrl
        table = self.table
        drive = self.drive
        read = self.sensor.read
        n = self.substeps
        r0 = self._r_prev
        dr = (disp_m - r0) * self._inv_n
        y = self.y_m
        u = q = 0.0
        for j in range(1, n + 1):
            u = ctrl.step(r0 + dr * j if j < n else disp_m, y)
            table.step(u)
            y = read(table.disp_m)
            q = drive.step(force_n, table.accel_mps2)
        self._r_prev = disp_m
        self.y_m = y
        amd = self.amd
        self._report(y, table.vel_mps, table.measured_accel_mps2, q, u, amd.stroke_m,
                     amd.vel_mps, amd_flags(amd.flags))

    def _report(self, y: float, vel: float, accel: float, q: float, u: float,
                stroke: float, amd_vel: float, flags: int) -> None:
        """``out`` after a step, whichever the plant: the table's and the AMD's measurements,
        the controller's terms, and the table's stroke limit on top of ``flags``."""
        ctrl = self.ctrl
        out = self.out
        out[0] = y
        out[1] = vel
        out[2] = accel
        out[3] = q
        out[4] = u
        out[5] = ctrl.p
        out[6] = ctrl.i
        out[7] = ctrl.d
        out[8] = ctrl.ff
        out[9] = stroke
        out[10] = amd_vel
        if y >= self._stroke or y <= -self._stroke:
            flags |= FLAG_STROKE
        out[11] = flags

    def _step_udp(self, disp_m: float, force_n: float) -> None:
        """The same inner loop with the lab controller as table + AMD: all from its frames."""
        ctrl = self.ctrl
        io = self.io
        n = self.substeps
        r0 = self._r_prev
        dr = (disp_m - r0) * self._inv_n
        y = self.y_m
        u = 0.0
        flags = 0
        for j in range(1, n + 1):
            u = ctrl.step(r0 + dr * j if j < n else disp_m, y)
            if not io.exchange(u, force_n, 0):
                flags = FLAG_HELD
            y = io.disp_m
        self._r_prev = disp_m
        self.y_m = y
        st = io.status
        self._report(y, io.vel_mps, io.accel_mps2, io.force_n, u, io.amd_stroke_m,
                     io.amd_vel_mps, flags | (st & ST_FEEDBACK_BITS))
        if io.failed or st & ST_GO_SAFE:
            self.fault = io.fault_text()

    def reset(self) -> None:
        """Ready for a new test after the safe state (re-armed): controller cleared, the next
        target's jump measured from where the plant is (the plant itself is never reset)."""
        self.ctrl.reset()
        # where the table is: the emulator's, or the lab controller's last measurement
        self._r_prev = self.y_m = self.table.disp_m if self.io is None else self.io.disp_m

    def safe_step(self) -> bool:
        """Ramp the table command to zero at <= 20 mm/s; the AMD only centres itself."""
        if self.io is not None:
            return self._safe_step_udp()
        u = ramp_to_zero(self.out[4], 0.02 * self.dt)
        self.out[4] = u
        for _ in range(self.substeps):
            self.table.step(u)
            self.out[3] = self.drive.step(0.0, self.table.accel_mps2)
        self.out[0] = self.table.disp_m
        self.out[11] = FLAG_SAFE
        return u == 0.0 and abs(self.table.vel_mps) < 1e-4

    def _safe_step_udp(self) -> bool:
        """The same ramp through the lab controller (commands flagged SAFE, no AMD force); a
        lost controller is told to abort (it must reach its own safe state) and the ramp ends."""
        io = self.io
        if io.failed:
            io.send_abort()
            return True
        u = ramp_to_zero(self.out[4], 0.02 * self.dt)
        self.out[4] = u
        for _ in range(self.substeps):
            io.exchange(u, 0.0, CMD_SAFE)
        self.out[0] = io.disp_m
        self.out[3] = io.force_n
        self.out[11] = FLAG_SAFE
        if io.failed:
            return True
        if self._ramp_end.done(u, io.disp_m):  # on the command, not on a noisy velocity
            self.safe_note = self._ramp_end.note
            return True
        return False
