"""The one servo loop of every slave kind: PID + TSC (or ATS) against a ``Plant``.

Per target (one dt), in N = plant.substeps inner steps of dt/N (N = 1: one step per target):
    r_j = r_prev + (r - r_prev) j / N      (linear interpolation between targets)
    u_j = Tracker(r_j, y_m)                (PID + TSC, or ATS [+ PID]; rths_core.numerics.control)
    y_m = plant.exchange(u_j, q_d)         (q_d: the target's force for a kind that drives one)
then ``plant.end_step()`` and ``out`` holds the measurements, the controller's terms and the
flags (``protocol.slave_out`` names the positions). The plant is chosen by ``plant.kind``:
``emulator``, the kind's emulated plant (``rths_slave.kinds``); ``udp``, the lab controller
(``protocol.udp_plant``, docs/udp_frame.md): a missing answer holds the last measurement
(FLAG_HELD), and ``plant.max_consecutive_misses`` in a row set ``fault`` (the slave runtime
then goes safe). A target beyond a limit is refused (``refuse``) and the previous one held.
The safe ramp drives the command to zero at the kind's ``safe_ramp_mps``.
"""

from __future__ import annotations

from protocol.messages import (
    FLAG_ACCEL,
    FLAG_FORCE,
    FLAG_HELD,
    FLAG_JUMP,
    FLAG_REFUSED,
    FLAG_SAFE,
    FLAG_SATURATED,
    FLAG_STROKE,
    FLAG_VELOCITY,
)
from protocol.slave_out import (
    ACCEL,
    AMD_STROKE,
    AMD_VEL,
    CMD,
    CTRL_D,
    CTRL_FF,
    CTRL_I,
    CTRL_P,
    DISP,
    FLAGS,
    FORCE,
    VEL,
    new_out,
)
from protocol.udp_frame import ST_FEEDBACK_BITS, ST_GO_SAFE
from protocol.udp_plant import open_udp_plant
from rths_core.numerics.control import Tracker, ramp_to_zero
from rths_slave.kinds import kind_of
from rths_slave.plant import Plant

_INF = float("inf")


class ServoLoop:
    """Implements ``rths_slave.slave_loop.SlaveLoop`` for a site config of any registered kind;
    ``seed``: the emulated plant's noise seed (``rths_slave.kinds.site_seed``)."""

    def __init__(self, site, dt_s: float, seed: int = 0) -> None:
        kind = kind_of(site)
        p = site.plant
        self.cfg = site
        self.kind = kind
        self.dt = dt_s
        self.substeps = p.substeps
        self._inv_n = 1.0 / self.substeps
        dti = dt_s / self.substeps
        self.ctrl = Tracker(site.controller, dti)
        self.pid = self.ctrl.pid
        self.io = open_udp_plant(p, kind.name, dt_s)  # None: the kind's emulated plant
        self.plant: Plant = (self.io if self.io is not None
                             else kind.emulator(site, dti, dt_s, seed))
        self.safe_note = ""  # how the last safe ramp ended (logged by the runtime)
        self.fault = ""  # set when the plant fails; the runtime then goes safe
        self._r_prev = 0.0
        self.y_m = 0.0
        self._stroke = p.stroke_m
        self._vmax = p.max_velocity_mps
        self._amax = p.max_accel_mps2 if kind.refuse_accel else _INF
        self._jump = p.max_step_m
        self._fmax = p.max_force_n if kind.flag_force else _INF
        self._ulim = self.pid.limit if kind.flag_saturated_command else _INF
        self._force_cmd = kind.force_command
        self._safe_rate = kind.safe_ramp_mps
        self.out: list = new_out()

    def limits(self) -> dict:
        return self.kind.limits(self.cfg, self.pid.limit)

    def refuse(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> int:
        """0 if the target may be executed, else FLAG_REFUSED | the limits it breaks:
        |r| <= stroke, |r'| <= max velocity, |r''| <= max acceleration (a kind that checks
        it), |r - r_prev| <= max step. A table's AMD limits do not refuse its target: the
        device cuts its own motor and the feedback reports it (FLAG_LIMIT_SWITCH /
        FLAG_STOPPER); the master stops or goes on per ``amd_control.abort_on_limit_sensor``."""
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
        """One dt with the previous target held and no force asked (a refused or late
        target); ``flags`` are reported."""
        self.step(self._r_prev, 0.0, 0.0, 0.0)
        self.out[FLAGS] |= flags

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        ctrl = self.ctrl
        plant = self.plant
        exchange = plant.exchange
        q = force_n if self._force_cmd else 0.0
        n = self.substeps
        r0 = self._r_prev
        dr = (disp_m - r0) * self._inv_n
        y = self.y_m
        u = 0.0
        flags = 0
        for j in range(1, n + 1):
            u = ctrl.step(r0 + dr * j if j < n else disp_m, y)
            if not exchange(u, q, 0):
                flags = FLAG_HELD
            y = plant.disp_m
        self._r_prev = disp_m
        self.y_m = y
        plant.end_step()
        st = plant.status
        self._report(y, u, flags | (st & ST_FEEDBACK_BITS))
        if plant.failed or st & ST_GO_SAFE:
            self.fault = plant.fault_text()

    def _report(self, y: float, u: float, flags: int) -> None:
        """``out`` after a step: the plant's measurements, the controller's terms and the
        limits reached (stroke; for the kinds that flag them, a saturated command and a force
        beyond the capacity)."""
        ctrl = self.ctrl
        plant = self.plant
        out = self.out
        f = plant.force_n
        out[DISP] = y
        out[VEL] = plant.vel_mps
        out[ACCEL] = plant.accel_mps2
        out[FORCE] = f
        out[CMD] = u
        out[CTRL_P] = ctrl.p
        out[CTRL_I] = ctrl.i
        out[CTRL_D] = ctrl.d
        out[CTRL_FF] = ctrl.ff
        out[AMD_STROKE] = plant.amd_stroke_m
        out[AMD_VEL] = plant.amd_vel_mps
        lim = self._ulim
        if u >= lim or u <= -lim:
            flags |= FLAG_SATURATED
        if y >= self._stroke or y <= -self._stroke:
            flags |= FLAG_STROKE
        if f > self._fmax or f < -self._fmax:
            flags |= FLAG_FORCE
        out[FLAGS] = flags

    def reset(self) -> None:
        """Ready for a new test after the safe state (re-armed): controller cleared, the next
        target's jump measured from where the plant is (the plant itself is never reset)."""
        self.ctrl.reset()
        self._r_prev = self.y_m = self.plant.disp_m

    def safe_step(self) -> bool:
        """One dt of the ramp of the command to zero at the kind's rate (a lab controller's
        commands flagged SAFE, no force asked); True once it ended. A lost lab controller is
        told to abort (it must reach its own safe state) and the ramp ends."""
        plant = self.plant
        if plant.failed:
            plant.send_abort()
            return True
        out = self.out
        u = ramp_to_zero(out[CMD], self._safe_rate * self.dt)
        out[CMD] = u
        done = plant.safe_step(u, self.substeps)
        self.y_m = plant.disp_m
        out[DISP] = plant.disp_m
        out[FORCE] = plant.force_n
        out[FLAGS] = FLAG_SAFE
        if done and plant.safe_note:
            self.safe_note = plant.safe_note
        return done
