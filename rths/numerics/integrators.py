"""Explicit integrators for real-time hybrid simulation.

Chen & Ricles (2008) algorithm for  M a + C v + R(x) = P:

    alpha = 4 M / (4 M + 2 dt C + dt^2 K)
    v_{k+1} = v_k + dt alpha a_k
    x_{k+1} = x_k + dt v_k + dt^2 alpha a_k
    a_{k+1} = (P_{k+1} - C v_{k+1} - R_{k+1}) / M

Displacement and velocity are explicit (known before the specimen is loaded), so the
targets of step k+1 can be sent at once; the scheme is unconditionally stable for linear
and softening systems and equivalent to the trapezoidal rule for linear ones.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SdofParams:
    mass_kg: float
    damping_n_s_per_m: float
    stiffness_n_per_m: float  # initial stiffness used to build alpha

    def __post_init__(self) -> None:
        if self.mass_kg <= 0 or self.stiffness_n_per_m <= 0 or self.damping_n_s_per_m < 0:
            raise ValueError("mass and stiffness must be > 0, damping >= 0")


class ChenRicles:
    """SDOF Chen-Ricles integrator; state x [m], v [m/s], a [m/s^2]."""

    __slots__ = ("m", "c", "alpha", "dt", "x", "v", "a", "_dt2a", "_dta")

    def __init__(self, params: SdofParams, dt_s: float) -> None:
        if dt_s <= 0:
            raise ValueError("dt_s must be > 0")
        m, c, k = params.mass_kg, params.damping_n_s_per_m, params.stiffness_n_per_m
        self.m = m
        self.c = c
        self.dt = dt_s
        self.alpha = 4.0 * m / (4.0 * m + 2.0 * dt_s * c + dt_s * dt_s * k)
        self._dta = dt_s * self.alpha
        self._dt2a = dt_s * dt_s * self.alpha
        self.x = 0.0
        self.v = 0.0
        self.a = 0.0

    def reset(self, x0: float = 0.0, v0: float = 0.0, a0: float = 0.0) -> None:
        self.x, self.v, self.a = x0, v0, a0

    def predict(self) -> None:
        """Advance x and v to step k+1 from (x_k, v_k, a_k)."""
        a = self.a
        self.x = self.x + self.dt * self.v + self._dt2a * a
        self.v = self.v + self._dta * a

    def correct(self, load_n: float, restoring_n: float) -> float:
        """Solve equilibrium at k+1 for the acceleration, given P_{k+1} and R_{k+1}."""
        self.a = (load_n - self.c * self.v - restoring_n) / self.m
        return self.a
