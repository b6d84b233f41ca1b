"""The master's numerical substructure and its coupling to the two slaves (pure numerics).

Equation of motion of the story (relative drift x, ground z):

    M x'' + C x' + R = -M z'' + F_amd

Coupling (Fig. 4 of the paper, both factors in config):
    specimen deformation    delta = s_d x            (s_d = 1/2)
    story restoring force   R     = s_f f~_m         (s_f = 4), f~_m = HPF(f_m), a DC-
                                                     preserving lead-lag, or f_m
    table target            y     = x + z
    AMD law                 u     = -G x'            (desired force on the model)
    AMD command             q_d   = u / s_amd        (desired reaction on the floor, physical)
    AMD force on the model  F_amd = s_amd q_m        (q_m: measured reaction)

Step k -> k+1: ``predict()`` (explicit x, v; fills the targets), the slaves answer,
``correct(f_m, q_m)`` (force correction, equilibrium for a_{k+1}).
"""

from __future__ import annotations

import numpy as np

from rths.config import Config
from rths.numerics.filters import Passthrough, make_force_correction
from rths.numerics.integrators import ChenRicles, SdofParams


class MasterModel:
    __slots__ = ("cfg", "integ", "corr", "ag", "zg", "n_steps", "k", "s_d", "s_f", "s_amd", "g",
                 "amd_on", "mass", "act_target", "tab_target", "u", "f_m", "f_corr", "restoring",
                 "f_amd")

    def __init__(self, cfg: Config, ground_accel_mps2: np.ndarray, ground_disp_m: np.ndarray,
                 *, force_correction: bool = True) -> None:
        s = cfg.structure
        dt = cfg.run.dt_s
        self.cfg = cfg
        self.integ = ChenRicles(SdofParams(s.mass_kg, s.damping_n_s_per_m, s.stiffness_n_per_m),
                                dt)
        self.corr = (make_force_correction(cfg.force_correction, dt) if force_correction
                     else Passthrough())
        if len(ground_accel_mps2) != len(ground_disp_m):
            raise ValueError("ground acceleration and displacement differ in length")
        # plain Python lists: indexing them on the hot path allocates nothing new
        self.ag: list[float] = [float(v) for v in ground_accel_mps2]
        self.zg: list[float] = [float(v) for v in ground_disp_m]
        self.n_steps = len(self.ag) - 1
        c = cfg.coupling
        self.s_d, self.s_f, self.s_amd = c.disp_scale, c.force_scale, c.amd_force_scale
        self.amd_on = cfg.amd_control.enabled
        self.g = cfg.amd_control.gain_n_s_per_m
        self.mass = s.mass_kg
        # targets of the current step: [disp, vel, accel, force]
        self.act_target = [0.0, 0.0, 0.0, 0.0]
        self.tab_target = [0.0, 0.0, 0.0, 0.0]
        self.reset()

    def reset(self) -> None:
        self.k = 0
        # at rest: a_0 from equilibrium with R = 0, F = 0
        self.integ.reset(0.0, 0.0, -self.ag[0])
        self.corr.reset()
        self.u = self.f_m = self.f_corr = self.restoring = self.f_amd = 0.0

    def predict(self) -> int:
        """Advance to step k+1 and fill the targets; returns k+1 (the seq)."""
        integ = self.integ
        integ.predict()
        k1 = self.k + 1
        self.k = k1
        x, v = integ.x, integ.v
        a_pred = integ.a  # best estimate of x'' for the targets (previous step's)
        t = self.act_target
        t[0] = self.s_d * x
        t[1] = self.s_d * v
        t[2] = self.s_d * a_pred
        u = -self.g * v if self.amd_on else 0.0
        self.u = u
        tt = self.tab_target
        tt[0] = x + self.zg[k1]
        tt[1] = v
        tt[2] = a_pred + self.ag[k1]
        tt[3] = u / self.s_amd
        return k1

    def correct(self, f_m: float, q_m: float) -> float:
        """Close step k+1 with the measured specimen force f_m and AMD reaction q_m [N]."""
        self.f_m = f_m
        fc = self.corr.step(f_m)
        self.f_corr = fc
        r = self.s_f * fc
        self.restoring = r
        f_amd = self.s_amd * q_m if self.amd_on else 0.0
        self.f_amd = f_amd
        return self.integ.correct(-self.mass * self.ag[self.k] + f_amd, r)

    @property
    def abs_accel_mps2(self) -> float:
        return self.integ.a + self.ag[self.k]
