"""Ground kinematics: mutually consistent acceleration (m/s²), velocity (m/s) and displacement
(m) on one time base (``GroundKinematics``), and the trapezoidal integration they satisfy;
pure numerics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rths_core.ground.record import _readonly_1d

__all__ = ["GroundKinematics", "cumulative_trapezoid"]


def cumulative_trapezoid(y: np.ndarray, dx: float, initial: float = 0.0) -> np.ndarray:
    """Running trapezoidal integral of ``y`` sampled every ``dx``, starting at ``initial``
    (0 only): ``out[0] = 0``, ``out[k] = sum_{i<k} dx (y[i] + y[i+1]) / 2``; the bits of
    ``scipy.integrate.cumulative_trapezoid(y, dx=dx, initial=0)``, without importing
    scipy.integrate at the master's start-up."""
    if initial != 0:
        raise ValueError("initial must be 0")
    y = np.asarray(y)
    if y.size == 0:
        raise ValueError("At least one point is required")
    res = np.cumsum(dx * (y[1:] + y[:-1]) / 2.0)
    return np.concatenate((np.full(1, initial, dtype=res.dtype), res))


@dataclass(frozen=True, eq=False)
class GroundKinematics:
    """Mutually consistent ground acceleration, velocity and displacement.

    Sample ``k`` is at time ``start_s + k * dt_s`` on the record's time base
    (``start_s = -pad`` < 0: the leading zero pad comes first). The three arrays
    satisfy the trapezoidal (Newmark average-acceleration) relations exactly::

        v[k+1] = v[k] + dt/2 (a[k] + a[k+1])
        d[k+1] = d[k] + dt/2 (v[k] + v[k+1])
               = d[k] + dt v[k] + dt²/4 (a[k] + a[k+1])

    and d[0] = v[0] = 0, d[-1] = v[-1] = 0 (to rounding).

    Attributes
    ----------
    dt_s : float
        Time step (s).
    accel_mps2, vel_mps, disp_m : numpy.ndarray
        Ground acceleration (m/s²), velocity (m/s), displacement (m); read-only, same length.
    start_s : float
        Time of sample 0 relative to the record's first sample (s).
    """

    dt_s: float
    accel_mps2: np.ndarray
    vel_mps: np.ndarray
    disp_m: np.ndarray
    start_s: float = 0.0
    source: str = field(default="")

    def __post_init__(self) -> None:
        arrays = {}
        for nm in ("accel_mps2", "vel_mps", "disp_m"):
            arrays[nm] = _readonly_1d(getattr(self, nm), f"GroundKinematics.{nm}")
            object.__setattr__(self, nm, arrays[nm])
        if len({a.size for a in arrays.values()}) != 1:
            raise ValueError("GroundKinematics: accel, vel and disp must have the same length")
        if not self.dt_s > 0.0:
            raise ValueError(f"GroundKinematics: dt_s must be > 0, got {self.dt_s!r}")

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.accel_mps2.size)

    @property
    def time_s(self) -> np.ndarray:
        """Sample times (s), ``start_s + k * dt_s``."""
        return self.start_s + np.arange(self.n) * self.dt_s


def _integrate(accel: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    vel = cumulative_trapezoid(accel, dx=dt_s, initial=0.0)
    disp = cumulative_trapezoid(vel, dx=dt_s, initial=0.0)
    return vel, disp


def _return_to_rest(accel: np.ndarray, basis: np.ndarray, dt_s: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """z'' + c . basis with the two coefficients c solved so that the trapezoidal velocity and
    displacement end at zero; returns (z'', z', z) of the result."""
    vel, disp = _integrate(accel, dt_s)
    ends = np.array([_integrate(b, dt_s) for b in basis])  # (2 shapes, vel/disp, n)
    c = np.linalg.solve(ends[:, :, -1].T, -np.array([vel[-1], disp[-1]]))  # rows v, d
    accel = accel + c @ basis
    vel, disp = _integrate(accel, dt_s)
    return accel, vel, disp


def _check_length(value: float, what: str, positive: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"{what} must be a finite number {bound} s, got {value!r}")
    return value
