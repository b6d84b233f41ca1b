"""Setups: the pure kinematics between the model's DOFs and each site (OpenFresco's *Setup*).

A site's setup turns the model's predicted state into the site's four target values
(``protocol.messages.Target``: disp_m, vel_mps, accel_mps2, force_n) and the site's measured
force back into forces on the model. No network, no clock: the step core calls these.

Actuator site on story s (drift d_s = x_s - x_{s-1}, x_0 = 0; Fig. 4 of the paper):
    delta_d = s_d d_s,  delta'_d = s_d d'_s,  delta''_d = s_d d''_s,  force 0
    story restoring force on the model  R_s = s_f f~_m,  f~_m = correction(f_m)
    (added to DOF s, subtracted from DOF s-1)
Table site on floor f (carrying the AMD):
    y_d = x_f + z,  y'_d = x'_f,  y''_d = x''_f + z'',  q_d = u / s_amd,  u = -G x'_f
    AMD force on the model  F_f = s_amd q_m  (q_m: measured reaction on the floor)
"""

from __future__ import annotations

from rths_core.config import ActuatorSite, AmdControlConfig, ForceCorrectionConfig, TableSite
from rths_core.numerics.filters import Passthrough, make_force_correction
from rths_core.site_kinds import spec as site_kind_spec


class ActuatorSetup:
    """Specimen of story ``story`` (1-based): DOF ``above`` = story - 1, ``below`` = story - 2
    (-1 = the ground)."""

    __slots__ = ("name", "kind", "above", "below", "s_d", "s_f", "corr", "stroke_m", "f_corr",
                 "u")

    def __init__(self, name: str, site: ActuatorSite, fc: ForceCorrectionConfig, dt_s: float,
                 *, force_correction: bool = True) -> None:
        self.name = name
        self.kind = "actuator"
        self.above, self.below = site_kind_spec(site.kind).dofs(site)
        self.s_d = site.disp_scale
        self.s_f = site.force_scale
        self.corr = make_force_correction(fc, dt_s) if force_correction else Passthrough()
        self.stroke_m = site.plant.stroke_m
        self.f_corr = 0.0
        self.u = 0.0  # no control force (the record's ``u``)

    def reset(self) -> None:
        self.corr.reset()
        self.f_corr = 0.0

    def drift(self, x) -> float:
        """Story drift d_s = x_s - x_{s-1} [m] of a per-DOF vector."""
        b = self.below
        return float(x[self.above] - x[b]) if b >= 0 else float(x[self.above])

    def targets(self, x, v, a, z_m: float, ag_mps2: float, out: list) -> None:
        s_d = self.s_d
        out[0] = s_d * self.drift(x)
        out[1] = s_d * self.drift(v)
        out[2] = s_d * self.drift(a)
        out[3] = 0.0

    def apply(self, force_n: float, restoring, control) -> float:
        """Add the story force s_f f~_m to the restoring vector; returns f~_m."""
        fc = self.corr.step(force_n)
        self.f_corr = fc
        r = self.s_f * fc
        restoring[self.above] += r
        if self.below >= 0:
            restoring[self.below] -= r
        return fc


class TableSetup:
    """Table reproducing floor ``floor`` (1-based; DOF ``dof`` = floor - 1), AMD on it."""

    __slots__ = ("name", "kind", "dof", "s_amd", "g", "amd_on", "u", "f_corr", "stroke_m")

    def __init__(self, name: str, site: TableSite, amd: AmdControlConfig) -> None:
        self.name = name
        self.kind = "table"
        self.dof = site_kind_spec(site.kind).dofs(site)[0]
        self.s_amd = site.amd_force_scale
        self.g = amd.gain_n_s_per_m
        self.amd_on = amd.enabled
        self.u = 0.0
        self.f_corr = 0.0
        self.stroke_m = site.plant.stroke_m

    def reset(self) -> None:
        self.u = 0.0
        self.f_corr = 0.0

    def targets(self, x, v, a, z_m: float, ag_mps2: float, out: list) -> None:
        i = self.dof
        vi = float(v[i])
        out[0] = float(x[i]) + z_m
        out[1] = vi
        out[2] = float(a[i]) + ag_mps2
        u = -self.g * vi if self.amd_on else 0.0
        self.u = u
        out[3] = u / self.s_amd

    def apply(self, force_n: float, restoring, control) -> float:
        """Add the AMD force s_amd q_m on floor f to the control vector; returns q_m."""
        if self.amd_on:
            control[self.dof] += self.s_amd * force_n
        self.f_corr = force_n
        return force_n

