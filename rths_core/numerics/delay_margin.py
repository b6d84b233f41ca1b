"""The delay margin of the coupled loop over a link: an SDOF model whose stiffness k is split
into a numerical part k_n and a tested specimen k_e = r k (r: the specimen's share), the
specimen's force coming back through a link of n_f steps forward and n_r steps back.

Discrete model (central differences, dt; velocity backward):
    m (x_{k+1} - 2 x_k + x_{k-1}) / dt^2 + c (x_k - x_{k-1}) / dt + k_n x_k + F_k = 0
    none:       F_k = k_e x_{k - n_f - n_r}                        (held: the round trip old)
    stiffness:  xh_j = E[x](j - n_f, n_f)    the slave's Newton extrapolation (order 2) of
                                             the newest target it has over its playout
                F_k = k_e xh_{k-n_r} + K (x_k - xh_{k-n_r}),  K = (1 + eps) k_e
    stiffness_hold: as stiffness, the slave without extrapolation (xh_j = x_{j - n_f})

The loop is linear in the history of x: stable iff the spectral radius of its companion
matrix is below 1. ``delay_margin_ms`` scans the one-way delay (n_f = n_r) for the first
unstable one. Pure numerics (numpy), design-time: nothing here runs per step.
"""

from __future__ import annotations

import math

import numpy as np

VARIANTS = ("none", "stiffness", "stiffness_hold")


def _xh(n_f: int, order: int, extrapolate: bool) -> dict[int, float]:
    """xh_j as {lag relative to j: coefficient}: Newton backward extrapolation over h = n_f
    steps from x_{j-n_f} (order 0, 1, 2), or the plain delay."""
    h = n_f
    if not extrapolate or h == 0:
        return {n_f: 1.0}
    c = {n_f: 1.0}
    if order >= 1:  # + h (x0 - x1)
        c[n_f] += h
        c[n_f + 1] = c.get(n_f + 1, 0.0) - h
    if order >= 2:  # + h (h + 1) / 2 (x0 - 2 x1 + x2)
        q = h * (h + 1) / 2
        c[n_f] += q
        c[n_f + 1] = c.get(n_f + 1, 0.0) - 2 * q
        c[n_f + 2] = c.get(n_f + 2, 0.0) + q
    return c


def spectral_radius(variant: str, n_f: int, n_r: int, *, share: float, f_hz: float,
                    zeta: float = 0.05, dt_s: float = 0.002, eps: float = 0.0,
                    order: int = 2) -> float:
    """Spectral radius of the loop's companion matrix (< 1: stable)."""
    if not 0 < share <= 1 or f_hz <= 0 or dt_s <= 0 or n_f < 0 or n_r < 0:
        raise ValueError("0 < share <= 1, f_hz > 0, dt_s > 0, n_f, n_r >= 0")
    m = 1.0
    w = 2 * math.pi * f_hz
    k = m * w * w
    c = 2 * zeta * m * w
    ke = share * k
    kn = k - ke
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r}: one of {', '.join(VARIANTS)}")
    f: dict[int, float] = {}  # F_k as {lag: coefficient of x_{k-lag}}
    if variant == "none":
        f[n_f + n_r] = ke
    else:
        kk = (1 + eps) * ke
        f[0] = f.get(0, 0.0) + kk
        xh = _xh(n_f, order, variant == "stiffness")
        for lag, v in xh.items():  # (k_e - K) xh_{k - n_r}
            f[n_r + lag] = f.get(n_r + lag, 0.0) + (ke - kk) * v
    n = max([1, *f]) + 1  # state: x_k .. x_{k-n+1}
    a = np.zeros((n, n))
    dt2 = dt_s * dt_s / m
    # x_{k+1} = 2 x_k - x_{k-1} - dt^2/m (c (x_k - x_{k-1}) / dt + k_n x_k + F_k)
    a[0, 0] += 2.0 - dt2 * (c / dt_s + kn)
    a[0, 1] += -1.0 + dt2 * c / dt_s
    for lag, v in f.items():
        a[0, lag] -= dt2 * v
    for i in range(1, n):
        a[i, i - 1] = 1.0
    return float(np.abs(np.linalg.eigvals(a)).max())


def delay_margin_ms(variant: str, *, share: float, f_hz: float, zeta: float = 0.05,
                    dt_s: float = 0.002, eps: float = 0.0, max_ms: float = 200.0,
                    order: int = 2) -> float:
    """The smallest one-way delay [ms] (n_f = n_r = D / dt) at which the loop is unstable;
    ``max_ms`` (as inf) when stable up to it. Scanned step by step (a delay system can regain
    stability beyond its first crossing; the first one is what counts)."""
    n_max = int(round(max_ms * 1e-3 / dt_s))
    for n in range(0, n_max + 1):
        if spectral_radius(variant, n, n, share=share, f_hz=f_hz, zeta=zeta, dt_s=dt_s,
                           eps=eps, order=order) >= 1.0:
            return n * dt_s * 1e3
    return math.inf
