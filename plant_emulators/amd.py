"""Active mass damper (AMD) emulator riding on the shaking table (the paper's Table 1 device).

Relative coordinate s of the moving mass with respect to the table (floor):

    m (s̈ + ÿ_table) = f_motor + f_friction + f_stopper
    q = −(f_motor + f_friction + f_stopper) = −m (s̈ + ÿ_table)

q is the reaction the AMD puts on the floor. Motor limits, in order: the limit sensor latch
(motor off once |s| >= limit_sensor_m until ``reset``), force saturation (± max_force_n), and
the speed limiter (the motor never pushes the mass beyond ± max_velocity_mps relative to the
table; it does not brake actively). Friction: viscous plus Coulomb, the Coulomb part treated
implicitly (it can stop the mass exactly, no chatter). Stoppers: a stiff, non-adhesive
spring-damper beyond ± stopper_m.

Integration: velocity Verlet (kick-drift-kick leapfrog, symplectic) at h = dt_s / n_sub.
It is exact for a constant force and stable for the stopper contact when h·√(k/m) < 2; we
require h·√(k/m) <= 0.2 and h·c/m <= 0.5 (default: 10 sub-steps of 0.2 ms at dt = 2 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "FLAG_FORCE_SATURATED",
    "FLAG_LIMIT_TRIPPED",
    "FLAG_ON_STOPPER",
    "FLAG_VELOCITY_LIMITED",
    "ActiveMassDamper",
    "ActiveMassDamperParams",
    "volts_to_newtons",
]

FLAG_FORCE_SATURATED = 1  # bit 0: the motor force command exceeded ± max_force_n
FLAG_VELOCITY_LIMITED = 2  # bit 1: the speed limiter reduced the motor force
FLAG_LIMIT_TRIPPED = 4  # bit 2: the limit sensor has latched the motor off
FLAG_ON_STOPPER = 8  # bit 3: the mass touched a stopper during the step

# Sub-step bounds for the stopper contact: >= ~30 sub-steps per contact period 2π/√(k/m)
# (leapfrog is stable up to 2; 0.2 keeps the rebound energy error small), explicit damping.
_MAX_OMEGA_H = 0.2
_MAX_DAMP_H = 0.5


def volts_to_newtons(volts: float, drive_n_per_v: float = 260.0) -> float:
    """Motor force command from the drive voltage, N: f = 260 N/V · V (Table 1)."""
    return volts * drive_n_per_v


@dataclass(frozen=True, slots=True)
class ActiveMassDamperParams:
    """AMD parameters; defaults from the paper's Table 1 except friction and the stoppers."""

    moving_mass_kg: float = 52.1  # moving mass m, kg (> 0)
    total_mass_kg: float = 130.0  # total AMD mass, kg (informational: the frame rides the floor)
    stopper_m: float = 0.408  # ± stroke between the stoppers, m
    limit_sensor_m: float = 0.395  # ± limit-sensor position that latches the motor off, m
    stopper_stiffness_n_per_m: float = 5.0e6  # stopper contact stiffness, N/m (> 0)
    stopper_damping_n_s_per_m: float = 2.0e4  # stopper contact damping, N·s/m (>= 0)
    max_force_n: float = 1500.0  # motor force saturation, N (> 0)
    max_velocity_mps: float = 1.5  # speed-limiter threshold relative to the table, m/s (> 0)
    drive_n_per_v: float = 260.0  # drive constant, N/V (> 0)
    coulomb_friction_n: float = 10.0  # Coulomb friction of the linear guide, N (>= 0)
    viscous_friction_n_s_per_m: float = 20.0  # viscous friction of the guide, N·s/m (>= 0)
    n_sub: int = 10  # integration sub-steps per control step (>= 1)

    def __post_init__(self) -> None:
        for name in ("moving_mass_kg", "total_mass_kg", "stopper_m", "limit_sensor_m",
                     "stopper_stiffness_n_per_m", "max_force_n", "max_velocity_mps",
                     "drive_n_per_v"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("stopper_damping_n_s_per_m", "coulomb_friction_n",
                     "viscous_friction_n_s_per_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if self.limit_sensor_m > self.stopper_m:
            raise ValueError("limit_sensor_m must not exceed stopper_m")
        if self.total_mass_kg < self.moving_mass_kg:
            raise ValueError("total_mass_kg must be >= moving_mass_kg")
        if not (isinstance(self.n_sub, int) and self.n_sub >= 1):
            raise ValueError(f"n_sub must be an int >= 1, got {self.n_sub}")


class ActiveMassDamper:
    """AMD moving mass on a moving table, advanced one control step per call.

    Parameters
    ----------
    params : ActiveMassDamperParams
    dt_s : float
        Control step, s; the sub-step dt_s / n_sub must resolve the stopper contact.
    """

    __slots__ = (
        "params", "dt_s", "_h", "_hk", "_m", "_n", "_stop", "_lim", "_ks", "_cs", "_fmax",
        "_vmax", "_fc", "_cv", "_s", "_v", "_fm", "_q", "_tripped", "_flags", "_sat",
    )

    def __init__(self, params: ActiveMassDamperParams, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        h = dt_s / params.n_sub
        m = params.moving_mass_kg
        wh = h * math.sqrt(params.stopper_stiffness_n_per_m / m)
        if wh > _MAX_OMEGA_H:
            raise ValueError(
                f"n_sub too small for the stopper contact: need dt_s/n_sub·sqrt(k/m) <= "
                f"{_MAX_OMEGA_H}, got {wh:.3g}"
            )
        if h * params.stopper_damping_n_s_per_m / m > _MAX_DAMP_H:
            raise ValueError(
                f"n_sub too small for the stopper damping: need dt_s/n_sub·c/m <= {_MAX_DAMP_H}"
            )
        self.params = params
        self.dt_s = float(dt_s)
        self._h = h
        self._hk = 0.5 * h  # one kick of the leapfrog
        self._m = m
        self._n = params.n_sub
        self._stop = params.stopper_m
        self._lim = params.limit_sensor_m
        self._ks = params.stopper_stiffness_n_per_m
        self._cs = params.stopper_damping_n_s_per_m
        self._fmax = params.max_force_n
        self._vmax = params.max_velocity_mps
        self._fc = params.coulomb_friction_n
        self._cv = params.viscous_friction_n_s_per_m
        self._s = 0.0
        self._v = 0.0
        self._fm = 0.0
        self._q = 0.0
        self._tripped = False
        self._sat = False
        self._flags = 0

    def reset(self) -> None:
        """Mass at rest at mid-stroke; clears the limit-sensor latch."""
        self._s = self._v = self._fm = self._q = 0.0
        self._tripped = False
        self._sat = False
        self._flags = 0

    def volts_to_newtons(self, volts: float) -> float:
        """Force command from a drive voltage, N (drive_n_per_v · volts)."""
        return volts * self.params.drive_n_per_v

    def step(self, force_cmd_n: float, table_accel_mps2: float) -> float:
        """Advance one dt; return the floor reaction q averaged over the step, N.

        Parameters
        ----------
        force_cmd_n : float
            Motor force command, N (use ``volts_to_newtons`` for a voltage command).
        table_accel_mps2 : float
            Absolute table (floor) acceleration ÿ, held over the step, m/s².

        Returns
        -------
        float
            q = −(1/dt)∫(f_motor + f_friction + f_stopper) dt = −m (Δṡ/dt + ÿ).

        Per sub-step: kick (half-step velocity update, below), drift ``s += h v`` (the limit
        sensor checked), kick. A kick: the stopper's spring-damper (non-adhesive), then the
        speed limiter (no motor force that would push |v| beyond vmax), then the implicit
        Coulomb friction (it stops the mass exactly if it can); its total force on the mass
        (excl. −m ÿ) goes into the step's impulse. The state is kept in locals over the
        ``2 n_sub`` kicks (the same operations, in the same order, as one method per kick:
        20 calls per step were most of the table node's emulator time).
        """
        flags = 0
        f = force_cmd_n
        fmax = self._fmax
        sat = False
        if f > fmax:
            f = fmax
            sat = True
        elif f < -fmax:
            f = -fmax
            sat = True
        tripped = self._tripped
        if tripped:
            f = 0.0
        h, lim, hk, m = self._h, self._lim, self._hk, self._m
        stop, ks, cs, cv = self._stop, self._ks, self._cs, self._cv
        vmax, fc = self._vmax, self._fc
        ma = m * table_accel_mps2
        s, v, f_m = self._s, self._v, self._fm
        impulse = 0.0
        for i in range(2 * self._n):
            # kick: stopper, speed limiter, implicit Coulomb friction
            f_st = 0.0
            if s > stop:
                f_st = -ks * (s - stop) - cs * v
                if f_st > 0.0:
                    f_st = 0.0
                flags |= FLAG_ON_STOPPER
            elif s < -stop:
                f_st = ks * (-stop - s) - cs * v
                if f_st < 0.0:
                    f_st = 0.0
                flags |= FLAG_ON_STOPPER
            f_other = f_st - cv * v - ma
            f_m = f
            if f_m > 0.0:
                f_lim = m * (vmax - v) / hk - f_other
                if f_m > f_lim:
                    f_m = f_lim if f_lim > 0.0 else 0.0
                    flags |= FLAG_VELOCITY_LIMITED
            elif f_m < 0.0:
                f_lim = m * (-vmax - v) / hk - f_other
                if f_m < f_lim:
                    f_m = f_lim if f_lim < 0.0 else 0.0
                    flags |= FLAG_VELOCITY_LIMITED
            f_free = f_m + f_other
            v_free = v + hk * f_free / m
            if fc > 0.0:
                if abs(v_free) * m <= fc * hk:
                    f_c = -m * v_free / hk
                else:
                    f_c = -fc if v_free > 0.0 else fc
            else:
                f_c = 0.0
            v = v_free + hk * f_c / m
            impulse += f_free + ma + f_c
            if not i & 1:  # between the sub-step's two kicks: drift, the limit sensor
                s += h * v
                if not tripped and (s >= lim or s <= -lim):
                    tripped = True
                    f = 0.0
        if sat:
            flags |= FLAG_FORCE_SATURATED
        if tripped:
            flags |= FLAG_LIMIT_TRIPPED
        self._s, self._v, self._fm = s, v, f_m
        self._tripped, self._sat, self._flags = tripped, sat, flags
        q = -impulse / (2 * self._n)
        self._q = q
        return q

    @property
    def stroke_m(self) -> float:
        """Relative position s of the moving mass, m (0 = mid-stroke)."""
        return self._s

    @property
    def vel_mps(self) -> float:
        """Relative velocity ṡ of the moving mass, m/s."""
        return self._v

    @property
    def motor_force_n(self) -> float:
        """Motor force after latch, saturation and speed limiter (last sub-step), N."""
        return self._fm

    @property
    def reaction_n(self) -> float:
        """Last value returned by ``step``, N."""
        return self._q

    @property
    def limit_tripped(self) -> bool:
        """True once the limit sensor has cut the motor (latched until ``reset``)."""
        return self._tripped

    @property
    def saturated(self) -> bool:
        """True if the last force command exceeded ± max_force_n."""
        return self._sat

    @property
    def flags(self) -> int:
        """Status bits of the last step (FLAG_* constants)."""
        return self._flags
