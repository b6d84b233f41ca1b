"""Evaluation criteria J1..J9 of the vRTHS benchmark (Silva et al., MSSP 2020), computed the way
the benchmark's evaluation code computes them (pure numerics).

y_n: the numerical substructure's floor displacements (n, 3) (the target is y_n[:, 0]);
x_m: the measured displacement (n,); x_r: the reference structure's response alone (n, 3).

    NRMS(a, b) = 100 std(a - b) / std(b)        peak(a, b) = 100 max|a - b| / max|b|   [%]
    J1 = the lag k dt (k = 0..49) maximising corr(x_m[k:], y_n1[:n-k])                  [ms]
    J2 = NRMS(x_m, y_n1)  J3 = peak(x_m, y_n1)  J4 = NRMS(x_m, x_r1)  J5 = peak(x_m, x_r1)
    J6 = NRMS(y_n2, x_r2) J7 = NRMS(y_n3, x_r3) J8 = peak(y_n2, x_r2) J9 = peak(y_n3, x_r3)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CRITERIA", "Criteria", "criteria", "nrms_pct", "peak_pct", "tracking_delay_s"]

CRITERIA = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "J8", "J9")
MAX_LAG_SAMPLES = 50  # J1 searches k = 0 .. 49


def nrms_pct(a: np.ndarray, b: np.ndarray) -> float:
    """100 std(a - b) / std(b) [%]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(100.0 * np.std(a - b) / np.std(b))


def peak_pct(a: np.ndarray, b: np.ndarray) -> float:
    """100 max|a - b| / max|b| [%]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(100.0 * np.max(np.abs(a - b)) / np.max(np.abs(b)))


def tracking_delay_s(x_m: np.ndarray, target: np.ndarray, dt_s: float,
                     max_lag: int = MAX_LAG_SAMPLES) -> float:
    """J1 [s]: the lag k dt, k in 0..max_lag-1, that maximises the Pearson correlation of
    x_m[k:] with target[:n-k] (x_m late by k samples)."""
    x, r = np.asarray(x_m, float), np.asarray(target, float)
    n = x.size
    if r.size != n or n <= max_lag:
        raise ValueError(f"x_m and target need the same length > {max_lag}")
    best_k, best_c = 0, -np.inf
    for k in range(max_lag):
        c = np.corrcoef(x[k:], r[:n - k])[0, 1]
        if c > best_c:
            best_k, best_c = k, c
    return best_k * dt_s


@dataclass(frozen=True)
class Criteria:
    """J1 [ms], J2..J9 [%]; ``peak_force_n``: max |actuator force|, ``force_limit_hit``: it
    reached the benchmark's 8900 N."""

    values: tuple[float, ...]
    peak_force_n: float = float("nan")
    force_limit_hit: bool = False

    def __getitem__(self, name: str) -> float:
        return self.values[CRITERIA.index(name)]

    def as_dict(self) -> dict[str, float]:
        return dict(zip(CRITERIA, self.values, strict=True))


def criteria(x_m: np.ndarray, y_n: np.ndarray, x_r: np.ndarray, dt_s: float,
             force_n: np.ndarray | None = None, max_force_n: float = 8900.0) -> Criteria:
    """J1..J9 of one run; ``force_n`` (optional): the actuator force for the force flag."""
    x_m = np.asarray(x_m, float)
    y_n, x_r = np.asarray(y_n, float), np.asarray(x_r, float)
    if y_n.ndim != 2 or y_n.shape[1] < 3 or x_r.shape != y_n.shape or x_m.shape[0] != len(y_n):
        raise ValueError("criteria: y_n and x_r must be (n, 3) and x_m (n,)")
    vals = (
        1e3 * tracking_delay_s(x_m, y_n[:, 0], dt_s),
        nrms_pct(x_m, y_n[:, 0]), peak_pct(x_m, y_n[:, 0]),
        nrms_pct(x_m, x_r[:, 0]), peak_pct(x_m, x_r[:, 0]),
        nrms_pct(y_n[:, 1], x_r[:, 1]), nrms_pct(y_n[:, 2], x_r[:, 2]),
        peak_pct(y_n[:, 1], x_r[:, 1]), peak_pct(y_n[:, 2], x_r[:, 2]),
    )
    peak = float(np.max(np.abs(force_n))) if force_n is not None else float("nan")
    return Criteria(tuple(float(v) for v in vals), peak, bool(peak >= max_force_n))
