"""Hydraulic-actuator slave: PID + TSC displacement loop driving the actuator that deforms the
RC column specimen; measures specimen deformation and force (load cell).

Per target (one dt), in N = plant.substeps inner steps of dt/N (N = 1: one step per target):
    r_j = r_prev + (r - r_prev) j / N      (linear interpolation between targets)
    u_j = Tracker(r_j, y_m)                (PID + TSC, or ATS [+ PID]; rths_core.numerics.control)
    y_m = plant(u_j)                       (any TF + dead time at dt/N, noise, ADC)
then f_m = column(y). The plant is chosen by ``plant.kind``: ``emulator`` steps the
``plant_emulators`` actuator and column here; ``udp`` sends u_j to the lab controller and reads
back y_m and f_m every inner step (``protocol.udp_plant``, docs/udp_frame.md); a missing answer
holds the last measurement (FLAG_HELD) and ``plant.max_consecutive_misses`` in a row set
``fault`` (the slave runtime then goes safe).
"""

from __future__ import annotations

import random

from plant_emulators.hydraulic_actuator import HydraulicActuator, HydraulicActuatorParams
from plant_emulators.rc_column import RCColumn, RCColumnParams
from plant_emulators.transfer_function import TransferFunctionParams
from protocol.messages import (
    FLAG_FORCE,
    FLAG_HELD,
    FLAG_JUMP,
    FLAG_REFUSED,
    FLAG_SAFE,
    FLAG_SATURATED,
    FLAG_STROKE,
    FLAG_VELOCITY,
)
from protocol.udp_frame import CMD_SAFE, ST_FEEDBACK_BITS, ST_GO_SAFE
from protocol.udp_plant import RampEnd, open_udp_plant
from rths_core.config import ActuatorSlaveConfig
from rths_core.numerics.control import Tracker, ramp_to_zero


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


class ActuatorLoop:
    """Implements ``rths_slave.runtime.SlaveLoop``."""

    def __init__(self, cfg: ActuatorSlaveConfig, dt_s: float, seed: int = 0) -> None:
        self.cfg = cfg
        self.dt = dt_s
        self.substeps = cfg.plant.substeps
        self._inv_n = 1.0 / self.substeps
        dti = dt_s / self.substeps
        self.ctrl = Tracker(cfg.controller, dti)
        self.pid = self.ctrl.pid
        self.io = open_udp_plant(cfg.plant, "actuator", dt_s)  # None: the emulator, here
        self._ramp_end = RampEnd(cfg.plant.safe_tolerance_m, cfg.plant.safe_settle_s, dt_s)
        self.safe_note = ""  # how the last safe ramp ended (logged by the runtime)
        self.fault = ""  # set when the plant link fails; the runtime then goes safe
        self.plant = make_actuator(cfg, dti, seed) if self.io is None else None
        self._r_prev = 0.0
        self.specimen = make_specimen(cfg, dt_s) if self.io is None else None
        self.force_noise = cfg.specimen.force_noise_std_n
        self._rng = random.Random(seed + 1)
        self.y_m = 0.0
        self._stroke = cfg.plant.stroke_m
        self._vmax = cfg.plant.max_velocity_mps
        self._jump = cfg.plant.max_step_m
        self._fmax = cfg.plant.max_force_n
        # disp, vel, accel, force, cmd, p, i, d, ff, amd_stroke, amd_vel, flags
        self.out: list = [0.0] * 11 + [0]
        self._y_prev = 0.0

    def limits(self) -> dict:
        return {"stroke_m": self._stroke, "output_limit_m": self.pid.limit,
                "max_velocity_mps": self._vmax, "max_step_m": self._jump,
                "max_force_n": self._fmax}

    def refuse(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> int:
        """0 if the target may be executed, else FLAG_REFUSED | the limits it breaks:
        |delta| <= stroke, |delta'| <= max velocity, |delta - delta_prev| <= max step."""
        f = 0
        if disp_m > self._stroke or disp_m < -self._stroke:
            f |= FLAG_STROKE
        if vel_mps > self._vmax or vel_mps < -self._vmax:
            f |= FLAG_VELOCITY
        d = disp_m - self._r_prev
        if d > self._jump or d < -self._jump:
            f |= FLAG_JUMP
        return f | FLAG_REFUSED if f else 0

    def hold(self, flags: int) -> None:
        """One dt with the previous target held (a refused target); ``flags`` are reported."""
        r = self._r_prev
        self.step(r, 0.0, 0.0, 0.0)
        self.out[11] |= flags

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        if self.io is not None:
            self._step_udp(disp_m)
            return
        ctrl = self.ctrl
        plant = self.plant
        n = self.substeps
        r0 = self._r_prev
        dr = (disp_m - r0) * self._inv_n
        y = self.y_m
        u = 0.0
        for j in range(1, n + 1):
            u = ctrl.step(r0 + dr * j if j < n else disp_m, y)
            y = plant.step(u)
        self._r_prev = disp_m
        self.y_m = y
        f = self.specimen.force(self.plant.true_disp_m)
        if self.force_noise > 0.0:
            f += self._rng.gauss(0.0, self.force_noise)
        vel = (y - self._y_prev) / self.dt
        self._y_prev = y
        self._report(y, vel, f, u, 0)

    def _report(self, y: float, vel: float, f: float, u: float, flags: int) -> None:
        """``out`` after a step, whichever the plant: the measurements, the controller's terms
        and the limits reached (saturated command, stroke, force beyond the capacity)."""
        ctrl = self.ctrl
        out = self.out
        out[0] = y
        out[1] = vel
        out[3] = f
        out[4] = u
        out[5] = ctrl.p
        out[6] = ctrl.i
        out[7] = ctrl.d
        out[8] = ctrl.ff
        lim = self.pid.limit
        if u >= lim or u <= -lim:
            flags |= FLAG_SATURATED
        if y >= self._stroke or y <= -self._stroke:
            flags |= FLAG_STROKE
        if f > self._fmax or f < -self._fmax:
            flags |= FLAG_FORCE
        out[11] = flags

    def _step_udp(self, disp_m: float) -> None:
        """The same inner loop with the lab controller as the plant: y_m, f_m from its frames."""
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
            if not io.exchange(u, 0.0, 0):
                flags = FLAG_HELD
            y = io.disp_m
        self._r_prev = disp_m
        self.y_m = y
        st = io.status
        self._report(y, io.vel_mps, io.force_n, u, flags | (st & ST_FEEDBACK_BITS))
        if io.failed or st & ST_GO_SAFE:
            self.fault = io.fault_text()

    def reset(self) -> None:
        """Ready for a new test after the safe state (re-armed): controller cleared, the next
        target's jump measured from where the plant is (the plant itself is never reset)."""
        self.ctrl.reset()
        self._r_prev = self.y_m

    def safe_step(self) -> bool:
        """Ramp the command to zero at <= 10 mm/s, then hold; force stays measured."""
        if self.io is not None:
            return self._safe_step_udp()
        u = ramp_to_zero(self.out[4], 0.01 * self.dt)
        self.out[4] = u
        for _ in range(self.substeps):
            y = self.plant.step(u)
        self.y_m = y
        self.out[0] = y
        self.out[3] = self.specimen.force(self.plant.true_disp_m)
        self.out[11] = FLAG_SAFE
        return u == 0.0 and abs(y) < 1e-6

    def _safe_step_udp(self) -> bool:
        """The same ramp through the lab controller (commands flagged SAFE); a lost controller
        is told to abort (it must reach its own safe state) and the ramp ends."""
        io = self.io
        if io.failed:
            io.send_abort()
            return True
        u = ramp_to_zero(self.out[4], 0.01 * self.dt)
        self.out[4] = u
        for _ in range(self.substeps):
            io.exchange(u, 0.0, CMD_SAFE)
        self.y_m = io.disp_m
        self.out[0] = io.disp_m
        self.out[3] = io.force_n
        self.out[11] = FLAG_SAFE
        if io.failed:
            return True
        if self._ramp_end.done(u, io.disp_m):  # on the command, not on |noisy reading| < 1 um
            self.safe_note = self._ramp_end.note
            return True
        return False

