"""A ground-acceleration record (``GroundMotion``: uniformly sampled, m/s², s) and the errors
of records; pure data, no file reading.

All accelerations are in m/s² (1 g = 9.80665 m/s², 1 gal = 0.01 m/s²), times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["G_MPS2", "GAL_MPS2", "GroundMotion", "RecordError", "RecordNotFoundError"]


G_MPS2 = 9.80665
"""Standard gravity (m/s²) used to convert records in g."""
GAL_MPS2 = 0.01
"""One gal (cm/s²) in m/s²."""


class RecordError(ValueError):
    """A record file is missing, malformed or inconsistent.

    The message names the file and, where it applies, the line or field,
    e.g. ``"kobe.AT2: line 4: cannot find NPTS/DT in header"``.
    """


class RecordNotFoundError(RecordError):
    """:func:`load_record` could not find a record; the message lists where it looked."""


def _readonly_1d(values: np.ndarray, what: str) -> np.ndarray:
    arr = np.array(values, dtype=np.float64, copy=True)
    if arr.ndim != 1:
        raise ValueError(f"{what} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} contains NaN or inf")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GroundMotion:
    """A uniformly sampled ground-acceleration record.

    Sample ``k`` is at time ``t_k = k * dt_s`` (s); the record starts at t = 0.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"elcentro"`` or the file stem.
    dt_s : float
        Time step (s), > 0.
    accel_mps2 : numpy.ndarray
        Ground acceleration (m/s²), 1-D float64, read-only (copied on construction).
    source : str
        Provenance: file path, header text and any operations applied.
    """

    name: str
    dt_s: float
    accel_mps2: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        dt_s = float(self.dt_s)
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"GroundMotion {self.name!r}: dt_s must be > 0, got {self.dt_s!r}")
        accel = _readonly_1d(self.accel_mps2, f"GroundMotion {self.name!r}: accel_mps2")
        if accel.size == 0:
            raise ValueError(f"GroundMotion {self.name!r}: accel_mps2 is empty")
        object.__setattr__(self, "dt_s", dt_s)
        object.__setattr__(self, "accel_mps2", accel)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.accel_mps2.size)

    @property
    def duration_s(self) -> float:
        """Duration (s), ``(n - 1) * dt_s``."""
        return (self.n - 1) * self.dt_s

    @property
    def pga_mps2(self) -> float:
        """Peak ground acceleration (m/s²), ``max |a|``."""
        return float(np.max(np.abs(self.accel_mps2)))

    @property
    def time_s(self) -> np.ndarray:
        """Sample times (s), ``k * dt_s`` for k = 0..n-1."""
        return np.arange(self.n) * self.dt_s

    def scaled(self, factor: float) -> GroundMotion:
        """Return a new record with acceleration ``factor * a`` (e.g. 0.2 for 20 %)."""
        factor = float(factor)
        if not math.isfinite(factor):
            raise ValueError(f"scale factor must be finite, got {factor!r}")
        return GroundMotion(
            self.name, self.dt_s, self.accel_mps2 * factor, f"{self.source}; scaled x{factor:g}"
        )

    def resampled(self, dt_s: float) -> GroundMotion:
        """Return a new record linearly interpolated onto ``t_k = k * dt_s``.

        k = 0..floor(duration_s / dt_s) (a relative tolerance of 1e-9 keeps the last
        sample when the duration is an integer multiple of ``dt_s``).
        """
        dt_s = float(dt_s)
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        n_new = math.floor(self.duration_s / dt_s * (1.0 + 1e-9) + 1e-9) + 1
        t_new = np.arange(n_new) * dt_s
        accel = np.interp(t_new, self.time_s, self.accel_mps2)
        return GroundMotion(self.name, dt_s, accel, f"{self.source}; resampled dt={dt_s:g} s")

    def trimmed(self, start_s: float = 0.0, end_s: float | None = None) -> GroundMotion:
        """Return the samples with ``start_s <= t <= end_s`` as a new record starting at t = 0.

        ``end_s = None`` keeps the record to its end. No interpolation: the window is
        rounded to whole samples (tolerance 1e-9·dt).
        """
        end = self.duration_s if end_s is None else float(end_s)
        start = float(start_s)
        if not end >= start:
            raise ValueError(f"trimmed: need end_s >= start_s, got {start} > {end}")
        eps = 1e-9
        k0 = max(0, math.ceil(start / self.dt_s - eps))
        k1 = min(self.n - 1, math.floor(end / self.dt_s + eps))
        if k1 < k0:
            raise ValueError(
                f"trimmed: window [{start}, {end}] s holds no sample of {self.name!r} "
                f"(duration {self.duration_s} s)"
            )
        return GroundMotion(
            self.name,
            self.dt_s,
            self.accel_mps2[k0 : k1 + 1],
            f"{self.source}; trimmed [{k0 * self.dt_s:g}, {k1 * self.dt_s:g}] s",
        )
