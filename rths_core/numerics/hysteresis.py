"""Numerical story springs for the stories that are not tested: f = f(drift history).

Each spring has ``k0`` (initial stiffness [N/m]), ``reset()`` and ``force(drift_m) -> float``
[N], called once per step at the target (predicted) drift. ``force`` is path dependent: it
commits the state, so call it exactly once per step. Plain float arithmetic, no allocation.

* :class:`LinearSpring`  f = k d
* :class:`Bilinear`      kinematic hardening: an elastic-perfectly-plastic element
  ((1 - r) k0, (1 - r) fy) in parallel with a linear one (r k0); yields at fy, post-yield
  slope r k0, unloads at k0, elastic range 2 fy that translates with the loop.
* :class:`BoucWen`       f = r k0 d + (1 - r) fy z with the normalised Bouc-Wen law
  dz/dd = (1 / dy) [1 - |z|^n (beta sgn(dd z) + gamma)],  dy = fy / k0.
  With beta + gamma = 1, |z| <= 1: the force stays inside the bilinear envelope.
"""

from __future__ import annotations

import math


class LinearSpring:
    """f = k d [N] for drift d [m]."""

    __slots__ = ("k0",)

    def __init__(self, k_n_per_m: float) -> None:
        if not (k_n_per_m > 0 and math.isfinite(k_n_per_m)):
            raise ValueError("k_n_per_m must be finite and > 0")
        self.k0 = float(k_n_per_m)

    def reset(self) -> None:
        pass

    def force(self, drift_m: float) -> float:
        return self.k0 * drift_m


def _check(k0: float, fy: float, r: float) -> None:
    if not (k0 > 0 and fy > 0 and math.isfinite(k0) and math.isfinite(fy)):
        raise ValueError("k0_n_per_m and fy_n must be finite and > 0")
    if not 0.0 <= r < 1.0:
        raise ValueError("post_yield_ratio must be in [0, 1)")


class Bilinear:
    """Bilinear spring with kinematic hardening.

    k0 [N/m], fy [N] yield force, r = post_yield_ratio (post-yield stiffness r k0).
    f = r k0 d + fe,  fe = (1 - r) k0 (d - d_p) clipped to |fe| <= (1 - r) fy
    (return mapping of the plastic drift d_p, exact for any drift increment).
    """

    __slots__ = ("k0", "fy", "r", "_ke", "_fye", "_dp")

    def __init__(self, k0_n_per_m: float, fy_n: float, post_yield_ratio: float = 0.0) -> None:
        _check(k0_n_per_m, fy_n, post_yield_ratio)
        self.k0 = float(k0_n_per_m)
        self.fy = float(fy_n)
        self.r = float(post_yield_ratio)
        self._ke = (1.0 - self.r) * self.k0
        self._fye = (1.0 - self.r) * self.fy
        self._dp = 0.0

    def reset(self) -> None:
        self._dp = 0.0

    def force(self, drift_m: float) -> float:
        fe = self._ke * (drift_m - self._dp)
        if fe > self._fye:
            fe = self._fye
            self._dp = drift_m - self._fye / self._ke
        elif fe < -self._fye:
            fe = -self._fye
            self._dp = drift_m + self._fye / self._ke
        return self.r * self.k0 * drift_m + fe


class BoucWen:
    """Bouc-Wen spring: f = r k0 d + (1 - r) fy z [N].

    dz/dd = (1 / dy) [1 - |z|^n (beta sgn(dd z) + gamma)],  dy = fy / k0 [m].

    Integration: the drift is taken linear within a step, so z obeys an ODE in d; it is
    integrated with classical RK4 on ceil(|dd| / h) equal sub-steps, h = dy / ``substeps_per_dy``
    (default 50, at most ``max_substeps`` per call). Tests measure the loop against a 10x finer
    integration.
    """

    __slots__ = ("k0", "fy", "r", "n", "beta", "gamma", "_dy", "_h", "_max", "_z", "_d")

    def __init__(
        self,
        k0_n_per_m: float,
        fy_n: float,
        post_yield_ratio: float = 0.0,
        n: float = 2.0,
        beta: float = 0.5,
        gamma: float = 0.5,
        substeps_per_dy: int = 50,
        max_substeps: int = 2000,
    ) -> None:
        _check(k0_n_per_m, fy_n, post_yield_ratio)
        if not (n > 0 and math.isfinite(n)):
            raise ValueError("n must be finite and > 0")
        if not (math.isfinite(beta) and math.isfinite(gamma) and beta + gamma > 0
                and beta - gamma >= -1.0):
            raise ValueError("need beta + gamma > 0 and gamma - beta <= 1 (bounded loop)")
        if substeps_per_dy < 1 or max_substeps < 1:
            raise ValueError("substeps_per_dy and max_substeps must be >= 1")
        self.k0 = float(k0_n_per_m)
        self.fy = float(fy_n)
        self.r = float(post_yield_ratio)
        self.n = float(n)
        self.beta = float(beta)
        self.gamma = float(gamma)
        self._dy = self.fy / self.k0
        self._h = self._dy / substeps_per_dy
        self._max = int(max_substeps)
        self._z = 0.0
        self._d = 0.0

    @property
    def z(self) -> float:
        """Hysteretic variable z [-] after the last call."""
        return self._z

    def reset(self) -> None:
        self._z = 0.0
        self._d = 0.0

    def _rate(self, z: float, s: float) -> float:
        """dz/dd for drift direction s = +-1."""
        az = abs(z)
        sgn = 1.0 if s * z > 0.0 else -1.0
        return (1.0 - az**self.n * (self.beta * sgn + self.gamma)) / self._dy

    def force(self, drift_m: float) -> float:
        dd = drift_m - self._d
        if dd != 0.0:
            m = min(self._max, max(1, math.ceil(abs(dd) / self._h)))
            h = dd / m
            s = 1.0 if dd > 0.0 else -1.0
            z = self._z
            rate = self._rate
            for _ in range(m):
                k1 = rate(z, s)
                k2 = rate(z + 0.5 * h * k1, s)
                k3 = rate(z + 0.5 * h * k2, s)
                k4 = rate(z + h * k3, s)
                z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self._z = z
            self._d = drift_m
        return self.r * self.k0 * drift_m + (1.0 - self.r) * self.fy * self._z


Spring = LinearSpring | Bilinear | BoucWen
