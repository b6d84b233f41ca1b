"""RC column specimen emulator: trilinear backbone with a modified-Takeda hysteresis.

Backbone (symmetric, force F in N against deformation δ in m), for a = |δ|:

    B(a) = k0 a                               a <= δc = Fc / k0     (uncracked)
         = Fc + k1 (a − δc)                   δc < a <= δy          (cracked)
         = Fy + k2 (a − δy)                   δy < a <= δp          (post-yield hardening)
         = max(Fr, Fp + k3 (a − δp))          a > δp                (softening, k3 <= 0)

Hysteresis rules (Takeda 1970 as simplified by Otani; reloading as in Clough):

1. Below cracking the column is linear elastic (k0), without dissipation.
2. Unloading from a reversal point (δr, Fr) follows the stiffness
   ku = kcy for δc < δm <= δy, ku = kcy (δy / δm)^β beyond, with
   kcy = (Fc + Fy)/(δc + δy) (Takeda's line from the cracking point on one side to the yield
   point on the other) and δm the largest deformation reached in either direction; ku = k0
   before cracking. ku is kept between the secant Fr/δr and k0, so the residual deformation
   keeps the sign of δr.
3. Past zero force, reloading aims straight at the previous peak on the other side (initially
   the cracking point), then continues on the backbone.
4. A reversal while reloading starts a new unloading branch from that point; a reversal while
   unloading retraces the unloading line, and past its origin reloads toward the peak of that
   side (the same line as before for an inner loop).

The model is rate independent (no viscosity) and path dependent through the branch state only.
One ``force`` call per time step; a large step is walked through every branch change it
crosses, so the result does not depend on how a monotonic path is subdivided.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RCColumn", "RCColumnParams"]

_BACKBONE = 0
_UNLOAD = 1
_RELOAD = 2


@dataclass(frozen=True, slots=True)
class RCColumnParams:
    """Backbone and hysteresis parameters (defaults: docs/rc_column_calibration.md)."""

    k0_n_per_m: float = 12.5e6  # initial (uncracked) stiffness k, N/m; story K = 2k = 25e6
    crack_force_n: float = 25.0e3  # cracking force Fc, N (δc = Fc / k0 = 2.0 mm)
    yield_disp_m: float = 0.0065  # yield deformation δy, m
    yield_force_n: float = 65.0e3  # yield force Fy, N
    peak_disp_m: float = 0.016  # deformation at maximum strength δp, m
    peak_force_n: float = 80.0e3  # maximum strength Fp, N
    softening_n_per_m: float = -1.0e6  # post-peak slope k3, N/m (<= 0; 0 = no softening)
    residual_force_n: float = 16.0e3  # strength floor after softening Fr, N (0 < Fr <= Fp)
    unloading_exponent: float = 0.4  # Takeda unloading-stiffness exponent β, - (0 <= β < 1)

    def __post_init__(self) -> None:
        for name in ("k0_n_per_m", "crack_force_n", "yield_disp_m", "yield_force_n",
                     "peak_disp_m", "peak_force_n", "residual_force_n"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        dc = self.crack_force_n / self.k0_n_per_m
        if not self.crack_force_n < self.yield_force_n <= self.peak_force_n:
            raise ValueError("need crack_force_n < yield_force_n <= peak_force_n")
        if not dc < self.yield_disp_m < self.peak_disp_m:
            raise ValueError(
                "need crack_force_n/k0_n_per_m < yield_disp_m < peak_disp_m, got "
                f"{dc:.4g} m, {self.yield_disp_m:.4g} m, {self.peak_disp_m:.4g} m"
            )
        k1 = (self.yield_force_n - self.crack_force_n) / (self.yield_disp_m - dc)
        k2 = (self.peak_force_n - self.yield_force_n) / (self.peak_disp_m - self.yield_disp_m)
        if not k1 < self.k0_n_per_m:
            raise ValueError("yield point lies above the initial stiffness line (k1 >= k0)")
        if not k2 <= k1:
            raise ValueError("post-yield stiffness exceeds the cracked stiffness (k2 > k1)")
        if not (math.isfinite(self.softening_n_per_m) and self.softening_n_per_m <= 0.0):
            raise ValueError(f"softening_n_per_m must be finite and <= 0, got "
                             f"{self.softening_n_per_m}")
        if self.residual_force_n > self.peak_force_n:
            raise ValueError("residual_force_n must not exceed peak_force_n")
        if not (math.isfinite(self.unloading_exponent) and 0.0 <= self.unloading_exponent < 1.0):
            raise ValueError(f"unloading_exponent must be in [0, 1), got "
                             f"{self.unloading_exponent}")

    @property
    def crack_disp_m(self) -> float:
        """δc = Fc / k0, m."""
        return self.crack_force_n / self.k0_n_per_m

    @property
    def cracked_stiffness_n_per_m(self) -> float:
        """k1 = (Fy − Fc)/(δy − δc), N/m."""
        return (self.yield_force_n - self.crack_force_n) / (self.yield_disp_m - self.crack_disp_m)

    @property
    def hardening_stiffness_n_per_m(self) -> float:
        """k2 = (Fp − Fy)/(δp − δy), N/m."""
        return (self.peak_force_n - self.yield_force_n) / (self.peak_disp_m - self.yield_disp_m)

    def backbone(self, delta_m: float) -> float:
        """Monotonic (skeleton) force B(δ), N; odd in δ."""
        a = abs(delta_m)
        if a <= self.crack_disp_m:
            f = self.k0_n_per_m * a
        elif a <= self.yield_disp_m:
            f = self.crack_force_n + self.cracked_stiffness_n_per_m * (a - self.crack_disp_m)
        elif a <= self.peak_disp_m:
            f = self.yield_force_n + self.hardening_stiffness_n_per_m * (a - self.yield_disp_m)
        else:
            f = max(self.residual_force_n,
                    self.peak_force_n + self.softening_n_per_m * (a - self.peak_disp_m))
        return f if delta_m >= 0.0 else -f


class RCColumn:
    """Path-dependent restoring force of the RC column specimen.

    Parameters
    ----------
    params : RCColumnParams
    """

    __slots__ = (
        "params", "_k0", "_fc", "_dc", "_k1", "_dy", "_fy", "_k2", "_dp", "_fp", "_k3", "_fr",
        "_ky", "_beta",
        "_d", "_f", "_dir", "_branch", "_bdir",
        "_ppd", "_ppf", "_pnd", "_pnf", "_dmax_abs",
        "_ur_d", "_ur_f", "_ku", "_u0",
        "_rs_d", "_rs_f", "_rt_d", "_rt_f", "_kr", "_rdir",
        "_kt",
    )

    def __init__(self, params: RCColumnParams) -> None:
        p = params
        self.params = p
        self._k0 = p.k0_n_per_m
        self._fc = p.crack_force_n
        self._dc = p.crack_disp_m
        self._k1 = p.cracked_stiffness_n_per_m
        self._dy = p.yield_disp_m
        self._fy = p.yield_force_n
        self._k2 = p.hardening_stiffness_n_per_m
        self._dp = p.peak_disp_m
        self._fp = p.peak_force_n
        self._k3 = p.softening_n_per_m
        self._fr = p.residual_force_n
        self._ky = (p.crack_force_n + p.yield_force_n) / (p.crack_disp_m + p.yield_disp_m)
        self._beta = p.unloading_exponent
        self.reset()

    def reset(self) -> None:
        """Virgin, undeformed state."""
        self._d = 0.0
        self._f = 0.0
        self._dir = 0  # sign of the last motion
        self._branch = _BACKBONE
        self._bdir = 0  # side of the backbone being followed
        self._ppd = self._dc  # positive peak (deformation, force); starts at cracking
        self._ppf = self._fc
        self._pnd = -self._dc
        self._pnf = -self._fc
        self._dmax_abs = 0.0
        self._ur_d = self._ur_f = self._ku = self._u0 = 0.0
        self._rs_d = self._rs_f = self._rt_d = self._rt_f = self._kr = 0.0
        self._rdir = 0
        self._kt = self._k0

    # -- backbone -----------------------------------------------------------------------------
    def _bb(self, a: float) -> float:
        """B(a) for a >= 0, N."""
        if a <= self._dc:
            return self._k0 * a
        if a <= self._dy:
            return self._fc + self._k1 * (a - self._dc)
        if a <= self._dp:
            return self._fy + self._k2 * (a - self._dy)
        f = self._fp + self._k3 * (a - self._dp)
        return f if f > self._fr else self._fr

    def _bb_slope(self, a: float) -> float:
        """Outward tangent of B at a >= 0, N/m."""
        if a < self._dc:
            return self._k0
        if a < self._dy:
            return self._k1
        if a < self._dp:
            return self._k2
        return self._k3 if self._fp + self._k3 * (a - self._dp) > self._fr else 0.0

    # -- branch set-up ------------------------------------------------------------------------
    def _start_unload(self, d: float, f: float) -> None:
        dm = self._ppd if self._ppd > -self._pnd else -self._pnd
        if dm <= self._dc:
            ku = self._k0
        elif dm <= self._dy:
            ku = self._ky
        else:
            ku = self._ky * (self._dy / dm) ** self._beta
        if d != 0.0:
            ks = 1.001 * f / d  # keep the residual deformation on the side of d
            if ku < ks:
                ku = ks if ks < self._k0 else self._k0
        self._branch = _UNLOAD
        self._ur_d = d
        self._ur_f = f
        self._ku = ku
        self._u0 = d - f / ku
        self._kt = ku

    def _start_reload(self, d: float, f: float, direction: int) -> None:
        if direction > 0:
            td, tf = self._ppd, self._ppf
        else:
            td, tf = self._pnd, self._pnf
        span = (td - d) * direction
        if span <= 1e-12 or (tf - f) * direction <= 0.0:
            self._branch = _BACKBONE
            self._bdir = direction
            return
        self._branch = _RELOAD
        self._rdir = direction
        self._rs_d = d
        self._rs_f = f
        self._rt_d = td
        self._rt_f = tf
        self._kr = (tf - f) / (td - d)
        self._kt = self._kr

    # -- public -------------------------------------------------------------------------------
    def force(self, delta_m: float) -> float:
        """Advance to deformation ``delta_m`` (m) along a monotonic path; return the force (N).

        Raises
        ------
        ValueError
            If ``delta_m`` is not finite.
        """
        d = float(delta_m)
        if not math.isfinite(d):
            raise ValueError(f"delta_m must be finite, got {delta_m}")
        d_old = self._d
        if d == d_old:
            return self._f
        s = 1 if d > d_old else -1
        if self._dir != 0 and s != self._dir:
            # reversal at the previous point
            fo = self._f
            if self._branch != _UNLOAD:
                if fo * s < 0.0:
                    self._start_unload(d_old, fo)
                else:
                    self._start_reload(d_old, fo, s)
        elif self._dir == 0 and self._branch == _BACKBONE:
            self._bdir = s
        self._dir = s
        f = 0.0
        for _ in range(8):
            br = self._branch
            if br == _BACKBONE:
                a = d if d >= 0.0 else -d
                fb = self._bb(a)
                f = fb if d >= 0.0 else -fb
                self._kt = self._bb_slope(a)
                if d > self._ppd:
                    self._ppd = d
                    self._ppf = f
                elif d < self._pnd:
                    self._pnd = d
                    self._pnf = f
                break
            if br == _UNLOAD:
                sr = 1 if self._ur_f > 0.0 else -1
                if (d - self._ur_d) * sr > 0.0:
                    self._start_reload(self._ur_d, self._ur_f, sr)
                    continue
                if (d - self._u0) * sr < 0.0:
                    self._start_reload(self._u0, 0.0, -sr)
                    continue
                f = self._ur_f + self._ku * (d - self._ur_d)
                self._kt = self._ku
                break
            # reload
            rdir = self._rdir
            if (d - self._rt_d) * rdir >= 0.0:
                self._branch = _BACKBONE
                self._bdir = rdir
                continue
            f = self._rs_f + self._kr * (d - self._rs_d)
            self._kt = self._kr
            break
        else:  # unreachable on a consistent state; fall back to the backbone
            self._branch = _BACKBONE
            self._bdir = s
            fb = self._bb(d if d >= 0.0 else -d)
            f = fb if d >= 0.0 else -fb
        self._d = d
        self._f = f
        a = d if d >= 0.0 else -d
        if a > self._dmax_abs:
            self._dmax_abs = a
        return f

    @property
    def deformation_m(self) -> float:
        """Current deformation δ, m."""
        return self._d

    @property
    def force_n(self) -> float:
        """Current restoring force, N."""
        return self._f

    @property
    def tangent_n_per_m(self) -> float:
        """Tangent stiffness of the current branch in the current direction of motion, N/m."""
        return self._kt

    @property
    def peak_deformation_m(self) -> float:
        """Largest |δ| reached so far, m."""
        return self._dmax_abs
